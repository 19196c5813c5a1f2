"""The yardsticks' report (orv_gym.yardsticks.normalized, .report) on hand-made rows, and the README's block."""

from __future__ import annotations

import pytest

from orv_gym.yardsticks import report
from orv_gym.yardsticks.normalized import bound_returns, global_kth_returns, group_yardstick_scores

CONDITIONS = [(22.0, 1.5), (27.0, 1.9)]


def row(policy, kind, kth, condition, ret, iae, eff, experiment="grid"):
    # the return is the default env's: -(100 IAE + 1e-3 E_supply); E_supply 0 puts it all in the IAE
    return {"policy": policy, "kind": kind, "valve": "orv", "kth": kth, "controller": "corrected",
            "experiment": experiment, "dtheta_deg": condition[0], "mass_kg": condition[1], "status": "ok",
            "episode_return": ret, "iae": -ret / 100, "energy_supply_j": 0.0, "efficiency": eff}


def hand_rows():
    rows = []
    # the baseline's sweep: k 0.9 is best on the first condition, 0.8 on the second; 0.9 has the best mean
    # return (-0.20 against 0.8's -0.225)
    for k, returns in ((0.9, (-0.10, -0.30)), (0.8, (-0.20, -0.25))):
        for c, r in zip(CONDITIONS, returns):
            rows.append(row(f"baseline:kth={k}", "baseline", k, c, r, -r / 100, 0.5, "frontier"))
    for c, r in zip(CONDITIONS, (-0.10, -0.25)):  # the table finds each condition's best
        rows.append(row("baseline:kth=table", "table", 0.85, c, r, -r / 100, 0.55))
    # two seeds of one group: seed 0 halfway from the table to the bound on both, seed 1 at the table
    for seed, returns in ((0, (-0.075, -0.15)), (1, (-0.10, -0.25))):
        for c, r in zip(CONDITIONS, returns):
            rows.append(row(f"runs/orv_x/seed_{seed}", "learned", 1.0, c, r, -r / 100, 0.56))
    return rows


BOUND = [{"valve": "orv", "units": 2, "class": "valve", "reward_energy": 1e-3, "dtheta_deg": c[0],
          "mass_kg": c[1], "return": r, "iae": -r / 100, "efficiency": 0.6} for c, r in zip(CONDITIONS, (-0.05, -0.05))]


def test_global_kth_is_the_best_mean_return_among_the_sweep():
    k, returns = global_kth_returns(hand_rows(), "orv", CONDITIONS)
    assert k == 0.9
    assert returns == {(22.0, 1.5): -0.10, (27.0, 1.9): -0.30}


def test_normalized_scores_by_hand():
    bound = {"valve": bound_returns(BOUND, "orv", 2, "valve")}
    out = group_yardstick_scores(hand_rows(), {"orv_x": {0: "runs/orv_x/seed_0", 1: "runs/orv_x/seed_1"}}, "orv",
                                 bound, reps=200)
    table = out["references"]["table"]
    # seed 0 closes (-0.075 + 0.10) / (-0.05 + 0.10) = 0.5 and (-0.15 + 0.25) / 0.2 = 0.5; seed 1 closes 0
    assert table["per_seed"]["orv_x"]["0"] == {"22/1.5": pytest.approx(0.5), "27/1.9": pytest.approx(0.5)}
    assert table["per_seed"]["orv_x"]["1"] == {"22/1.5": pytest.approx(0.0), "27/1.9": pytest.approx(0.0)}
    # against the table itself (scores 0) the seeds win on half the pairs and tie on the other half: 0.75
    assert table["probability_of_improvement"]["orv_x > table"]["point"] == pytest.approx(0.75)
    glob = out["references"]["global_kth"]
    assert out["global_kth"] == 0.9
    # from the global k_th (-0.10, -0.30): seed 0 closes 0.025 / 0.05 and 0.15 / 0.25
    assert glob["per_seed"]["orv_x"]["0"]["22/1.5"] == pytest.approx(0.5)
    assert glob["per_seed"]["orv_x"]["0"]["27/1.9"] == pytest.approx(0.6)
    assert glob["gap"] == {"22/1.5": pytest.approx(0.05), "27/1.9": pytest.approx(0.25)}


def test_rungs_by_hand():
    rungs = report.rungs(hand_rows(), BOUND, "orv", 2, 0.9, CONDITIONS)
    assert rungs["study's global k_th"]["mean_return"] == pytest.approx(-0.2)
    assert rungs["best global k_th on these conditions"]["kth"] == 0.9
    assert rungs["per-task table"]["mean_return"] == pytest.approx(-0.175)
    assert rungs["per-condition best k_th"]["mean_return"] == pytest.approx(-0.175)
    assert rungs["best learned group"]["group"] == "orv_x"
    assert rungs["bound: valve commands"]["mean_return"] == pytest.approx(-0.05)
    assert "bound: k_th schedule" not in rungs  # no record of that class


def test_readme_block_is_current():
    """The README's yardsticks block is what the result files give (rerun python -m orv_gym.yardsticks.report)."""
    if not all(report.BOUNDS[u].is_file() for u in (2,)):
        pytest.fail("docs/results/yardsticks/bound_n2.json is missing")
    assert report.main(["--check"]) == 0


def test_evaluate_bound_scores_a_seed_group_end_to_end(tmp_path, tiny_model):
    """evaluate.py --frontier --bound: over_seeds.json gets the group's normalized scores from both references."""
    import json

    from helpers import fake_seed_root

    from orv_gym.cli.evaluate import main

    model = tiny_model("orv_gym/ORVArm-v1", action_mode="threshold", agent_dt=0.005)
    root = tmp_path / "orv_tiny"
    fake_seed_root(root, [0, 1], model, env_id="orv_gym/ORVArm-v1")
    conditions = [(r, m) for r in (27.0, 38.0) for m in (1.7, 1.9)]
    # a bound far above anything: every score lies in (0, 1) or below 0, never above the bound
    bound = {"records": [{"valve": "orv", "units": 2, "class": c, "reward_energy": 1e-3, "dtheta_deg": r,
                          "mass_kg": m, "return": -1e-6} for r, m in conditions for c in ("valve", "kth")]}
    (tmp_path / "bound.json").write_text(json.dumps(bound))
    out = tmp_path / "eval"
    assert main(["--policies", f"baseline:kth=table,{root}", "--valves", "orv", "--dtheta", "27", "38",
                 "--mass", "1.9", "1.7", "--frontier-kth", "0.9,0.95", "--bound", str(tmp_path / "bound.json"),
                 "--no-progress", "--workers", "1", "--out", str(out)]) == 0
    data = json.loads((out / "over_seeds.json").read_text())
    entry = data["yardsticks"]["orv"]
    assert "error" not in entry, entry
    assert set(entry["references"]) == {"global_kth", "table"}
    scores = entry["references"]["table"]["per_seed"]["orv_tiny"]
    assert set(scores) == {"0", "1"} and all(v < 1 for seed in scores.values() for v in seed.values())
    assert "Normalized scores against the per-task bound" in (out / "summary.md").read_text()
    # a bound file that misses a grid condition is named in the entry, not scored
    (tmp_path / "bound.json").write_text(json.dumps({"records": bound["records"][2:]}))
    assert main(["--policies", str(root), "--valves", "orv", "--dtheta", "27", "38", "--mass", "1.9", "1.7",
                 "--frontier-kth", "0.9", "--bound", str(tmp_path / "bound.json"), "--no-progress", "--workers", "1",
                 "--out", str(out)]) == 0
    entry = json.loads((out / "over_seeds.json").read_text())["yardsticks"]["orv"]
    assert "no valve-command bound for 1 of the grid's conditions (27/1.7" in entry["error"]


@pytest.mark.parametrize("extra, message", [
    (["--bound", "/no/such/bound.json", "--frontier"], "--bound: no file '/no/such/bound.json'"),
    (["--bound", "/no/such/bound.json"], "--bound scores the seed groups against the best global k_th"),
])
def test_bad_bound_arguments_are_named(extra, message, capsys):
    from orv_gym.cli.evaluate import main

    with pytest.raises(SystemExit) as exit_info:
        main(["--valves", "orv", "--dtheta", "27", "--mass", "1.9", "--no-progress",
              "--out", "/tmp/orv_gym_never_written", *extra])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
