"""The baseline's k_th frontier: interpolation (inside, at and beyond the ends), dominance, statistics, the CLI."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from helpers import fake_seed_root

from orv_gym import evaluation
from orv_gym.cli import evaluate
from orv_gym.evaluation.frontier import (
    FRONTIER_KTH_SWEEP,
    Frontier,
    FrontierError,
    FrontierPoint,
    baseline_points,
    parse_kth_sweep,
)
from orv_gym.evaluation.over_seeds import seed_groups
from orv_gym.sweeps.stats import iqm, stratified_bootstrap_ci

# A hand-made frontier: between its Pareto points the IAE rises by a factor 4 per 0.1 of efficiency.
# 0.5 is dominated by 0.6 (higher IAE, lower efficiency); 0.4 repeats 0.6's point (priming from the start).
POINTS = [
    FrontierPoint(1.0, 4e-3, 0.6), FrontierPoint(0.8, 1e-3, 0.5), FrontierPoint(0.6, 2.5e-4, 0.4),
    FrontierPoint(0.5, 3e-4, 0.39), FrontierPoint(0.4, 2.5e-4, 0.4),
]


@pytest.fixture()
def frontier() -> Frontier:
    return Frontier(POINTS)


def test_pareto_points_drop_the_dominated_and_the_repeated(frontier):
    assert [p.kth for p in frontier.pareto] == [0.6, 0.8, 1.0]  # least efficient first
    assert frontier.efficiency_range == (0.4, 0.6)
    assert frontier.iae_range == pytest.approx((2.5e-4, 4e-3))
    assert len(frontier.points) == 5  # every measured point still counts for dominance


@pytest.mark.parametrize(("efficiency", "iae"), [
    (0.45, 5e-4), (0.55, 2e-3), (0.425, 2.5e-4 * 4 ** 0.25),  # inside: geometric between the neighbours
    (0.4, 2.5e-4), (0.5, 1e-3), (0.6, 4e-3),  # at the points and the ends
    (0.3, 2.5e-4), (0.7, 4e-3), (-1.0, 2.5e-4), (2.0, 4e-3),  # beyond the ends: the nearer end
    (math.nan, 2.5e-4),  # undefined efficiency: the lowest IAE (the largest ratio)
])
def test_iae_at_matched_efficiency(frontier, efficiency, iae):
    assert frontier.iae_at(efficiency) == pytest.approx(iae, rel=1e-12)


@pytest.mark.parametrize(("iae", "efficiency"), [
    (5e-4, 0.45), (2e-3, 0.55), (2.5e-4, 0.4), (1e-3, 0.5), (4e-3, 0.6),
    (1e-4, 0.4), (1e-2, 0.6),  # beyond the ends: the nearer end
])
def test_efficiency_at_matched_iae(frontier, iae, efficiency):
    assert frontier.efficiency_at(iae) == pytest.approx(efficiency, rel=1e-12)
    if 2.5e-4 <= iae <= 4e-3:  # inside, the two interpolations are each other's inverse
        assert frontier.iae_at(frontier.efficiency_at(iae)) == pytest.approx(iae, rel=1e-12)


def test_outside_the_range_a_policy_is_never_flattered(frontier):
    # more efficient than any baseline: compared with the most efficient one's IAE (the lowest it could be there)
    out = frontier.compare(5e-3, 0.7)
    assert out["iae_ratio_matched_efficiency"] == pytest.approx(5e-3 / 4e-3)
    assert out["efficiency_gain_matched_iae"] == pytest.approx(0.1)  # IAE beyond the range too: 0.7 - 0.6
    assert not out["efficiency_inside"] and not out["iae_inside"] and not out["dominated"]
    # a continued frontier slope would give a larger IAE at 0.7, so a smaller ratio: the end's ratio is the larger
    assert out["iae_ratio_matched_efficiency"] > 5e-3 / (4e-3 * 4)
    # tracking better than every baseline: its gain is taken against the least efficient end
    out = frontier.compare(1e-4, 0.45)
    assert out["efficiency_gain_matched_iae"] == pytest.approx(0.05) and out["efficiency_inside"]
    assert not out["iae_inside"]
    assert out["iae_ratio_matched_efficiency"] == pytest.approx(1e-4 / 5e-4)


def test_ratio_gain_and_dominance(frontier):
    out = frontier.compare(2.5e-4, 0.55)
    assert out["iae_ratio_matched_efficiency"] == pytest.approx(0.125)
    assert out["efficiency_gain_matched_iae"] == pytest.approx(0.15)
    assert not out["dominated"] and out["dominated_by_kth"] == []
    out = frontier.compare(1.2e-3, 0.45)  # worse than k_th = 0.8 in both
    assert out["dominated"] and out["dominated_by_kth"] == [0.8]
    assert out["iae_ratio_matched_efficiency"] == pytest.approx(2.4)
    out = frontier.compare(3.5e-4, 0.38)  # worse than 0.6, 0.4 (and 0.5): best IAE first, duplicates both listed
    assert out["dominated_by_kth"] == [0.6, 0.4, 0.5]
    # exactly a baseline's point: not dominated (nothing strictly better), ratio 1, gain 0
    out = frontier.compare(1e-3, 0.5)
    assert not out["dominated"]
    assert out["iae_ratio_matched_efficiency"] == pytest.approx(1.0)
    assert out["efficiency_gain_matched_iae"] == pytest.approx(0.0, abs=1e-12)
    # an undefined efficiency is dominated by any lower IAE
    assert frontier.compare(3e-4, math.nan)["dominated_by_kth"] == [0.6, 0.4]


def test_matched_baseline_weights_and_conditions():
    a = FrontierPoint(0.6, 2.5e-4, 0.4, {(20.0, 1.5): 1e-4, (40.0, 2.1): 4e-4})
    b = FrontierPoint(0.8, 1e-3, 0.5, {(20.0, 1.5): 1e-3, (40.0, 2.1): 1e-3})
    f = Frontier([a, b])
    (pa, wa), (pb, wb) = f.matched(0.475)
    assert (pa.kth, pb.kth) == (0.6, 0.8) and (wa, wb) == pytest.approx((0.25, 0.75))
    # the same log-IAE weights per condition
    assert f.matched_condition_iae(0.475, (20.0, 1.5)) == pytest.approx(1e-4 ** 0.25 * 1e-3 ** 0.75)
    assert f.matched_condition_iae(0.475, (40.0, 2.1)) == pytest.approx(4e-4 ** 0.25 * 1e-3 ** 0.75)
    assert math.exp(sum(w * math.log(p.iae) for p, w in f.matched(0.475))) == pytest.approx(f.iae_at(0.475))
    assert [(p.kth, w) for p, w in f.matched(0.3)] == [(0.6, 1.0)]
    assert [(p.kth, w) for p, w in f.matched(0.9)] == [(0.8, 1.0)]
    assert math.isnan(f.matched_condition_iae(0.45, (30.0, 1.5)))  # a condition the baselines did not run


def test_a_single_point_frontier_matches_that_point():
    f = Frontier([FrontierPoint(1.0, 2e-3, 0.55), FrontierPoint(0.9, 3e-3, 0.5)])  # 0.9 dominated
    assert [p.kth for p in f.pareto] == [1.0]
    for eff in (0.4, 0.55, 0.7):
        assert f.iae_at(eff) == pytest.approx(2e-3)
    assert f.efficiency_at(1e-3) == pytest.approx(0.55)


def test_bad_points_are_clear_errors():
    with pytest.raises(FrontierError, match="at least one"):
        Frontier([])
    with pytest.raises(FrontierError, match="k_th = 0.7"):
        Frontier([FrontierPoint(0.7, 0.0, 0.5)])
    with pytest.raises(FrontierError, match="efficiency"):
        Frontier([FrontierPoint(0.7, 1e-3, math.nan)])


def test_kth_sweep_parsing():
    assert parse_kth_sweep("0.4:1:0.1") == [1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4]
    assert parse_kth_sweep("0.5:1:0.25, 0.98 1") == [1.0, 0.98, 0.75, 0.5]
    assert len(FRONTIER_KTH_SWEEP) == 65 and FRONTIER_KTH_SWEEP[0] == 1.0 and FRONTIER_KTH_SWEEP[-1] == 0.2
    for bad, message in (("0.4:1", "START:STOP:STEP"), ("1:0.4:0.1", "START <= STOP"), ("0.4:1:0", "STEP > 0"),
                         ("x", "'x'"), ("0,1", "(0, 1]"), ("1.5", "1.5"), ("", "no value")):
        with pytest.raises(ValueError, match=message.replace("(", r"\(").replace("]", r"\]")):
            parse_kth_sweep(bad)


# ---------------------------------------------------------------------------- statistics over seeds

def _row(policy, kth, rise, mass, iae, eff, experiment="grid"):
    return {"policy": policy, "valve": "mvs", "kind": "learned" if "/seed_" in policy else "baseline",
            "controller": "corrected", "kth": kth, "dtheta_deg": rise, "mass_kg": mass, "iae": iae,
            "efficiency": eff, "status": "ok", "experiment": experiment}


def test_seed_groups_against_the_frontier_iqm_ci_and_matched_conditions():
    conds = [(20.0, 1.5), (40.0, 2.1)]
    # the baseline: k_th 0.6 and 0.8 on both conditions (means 2.5e-4 / 0.4 and 1e-3 / 0.5), k_th = 1 the reference
    base = {0.6: ([1e-4, 4e-4], 0.4), 0.8: ([1e-3, 1e-3], 0.5), 1.0: ([4e-3, 4e-3], 0.6)}
    rows = [_row("baseline", 1.0, r, m, base[1.0][0][i], 0.6) for i, (r, m) in enumerate(conds)]
    sweep = [_row(f"baseline:kth={k}", k, r, m, iaes[i], eff, "frontier")
             for k, (iaes, eff) in base.items() if k != 1.0 for i, (r, m) in enumerate(conds)]
    seeds = {0: (3e-4, 0.45), 1: (3e-4, 0.47), 2: (1.5e-3, 0.42), 3: (2e-4, 0.55)}  # mean IAE, efficiency
    for seed, (iae, eff) in seeds.items():
        rows += [_row(f"g/seed_{seed}", 1.0, r, m, iae * f, eff) for (r, m), f in zip(conds, (0.5, 1.5))]
    frontier_rows = evaluation.frontier_rows(rows, sweep)
    (g,) = seed_groups(rows, {"mvs": "baseline"}, frontier_rows)
    f = Frontier(baseline_points(frontier_rows, "mvs", conds))
    per = {s["seed"]: s["frontier"] for s in g["per_seed"]}
    for seed, (iae, eff) in seeds.items():
        assert per[seed]["iae_ratio_matched_efficiency"] == pytest.approx(iae / f.iae_at(eff))
        assert per[seed]["efficiency_gain_matched_iae"] == pytest.approx(eff - f.efficiency_at(iae))
    assert per[0]["iae_ratio_matched_efficiency"] == pytest.approx(3e-4 / 5e-4)
    assert per[2]["dominated"] and per[2]["dominated_by_kth"] == [0.8]  # 1.5e-3 at 0.42: 0.8 is better in both
    assert [s for s in per if per[s]["dominated"]] == [2]
    # seed 0 at efficiency 0.45: halfway, so the matched baseline is sqrt(IAE_0.6 * IAE_0.8) on each condition
    assert per[0]["matched_condition_ratios"]["20/1.5"] == pytest.approx(1.5e-4 / math.sqrt(1e-4 * 1e-3))
    assert per[0]["matched_condition_ratios"]["40/2.1"] == pytest.approx(4.5e-4 / math.sqrt(4e-4 * 1e-3))
    # IQM and CI over the seeds: the same functions as every other statistic
    s = g["frontier"]
    ratios = [per[k]["iae_ratio_matched_efficiency"] for k in sorted(per)]
    assert s["iae_ratio_matched_efficiency_iqm"] == pytest.approx(iqm(np.array(ratios)))
    assert s["iae_ratio_matched_efficiency_ci95"] == pytest.approx(
        list(stratified_bootstrap_ci(np.array(ratios)[:, None], reps=2000, seed=0)))
    gains = [per[k]["efficiency_gain_matched_iae"] for k in sorted(per)]
    assert s["efficiency_gain_matched_iae_iqm"] == pytest.approx(iqm(np.array(gains)))
    assert s["mean_iae_iqm"] == pytest.approx(iqm(np.array([v[0] for v in seeds.values()])))
    assert s["dominated_seeds"] == [2] and s["efficiency_outside_seeds"] == [] and s["iae_outside_seeds"] == [3]
    worst = {k: max(per[k]["matched_condition_ratios"].values()) for k in per}
    assert s["worst_seed_matched_condition_ratio"] == pytest.approx(max(worst.values()))
    # the reference yardstick is kept beside the frontier's
    assert g["iae_ratio_iqm"] == pytest.approx(iqm(np.array([v[0] / 4e-3 for v in seeds.values()])))
    # without the frontier rows, no frontier metrics
    (plain,) = seed_groups(rows, {"mvs": "baseline"})
    assert "frontier" not in plain and "frontier" not in plain["per_seed"][0]


# ---------------------------------------------------------------------------- the command line, end to end

def _csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_evaluate_frontier_end_to_end(tmp_path, tiny_threshold_model):
    root = tmp_path / "orv_thr"
    fake_seed_root(root, [0, 1], tiny_threshold_model)
    out = tmp_path / "out"
    code = evaluate.main(["--policies", f"baseline:kth=0.9,{root}", "--valves", "orv", "--dtheta", "25",
                          "--mass", "1.9", "--frontier-kth", "0.6:1:0.2,0.9", "--out", str(out), "--no-progress",
                          "--workers", "1"])
    assert code == 0
    rows = _csv(out / "results.csv")
    assert {r["units"] for r in rows} == {"2"}
    # the sweep's rows: only the k_th not already in the table (0.9 and 1 are), on the policies' env version
    sweep = [r for r in rows if r["experiment"] == "frontier"]
    assert sorted(float(r["kth"]) for r in sweep) == [0.6, 0.8]
    assert all(r["policy"].startswith("baseline") for r in sweep)
    data = json.loads((out / "frontier.json").read_text())
    assert data["env_version"] == "v0" and data["units"] == 2 and data["sweep_kth"] == [1.0, 0.9, 0.8, 0.6]
    points = {p["kth"]: p for p in data["valves"]["orv"]["points"]}
    assert sorted(points) == [0.6, 0.8, 0.9, 1.0]
    for r in rows:
        if r["kind"] == "baseline":
            assert points[float(r["kth"])]["mean_iae"] == pytest.approx(float(r["iae"]))
    # every seed's numbers follow from results.csv by the documented rule
    f = Frontier(FrontierPoint(k, p["mean_iae"], p["mean_efficiency"]) for k, p in points.items())
    seeds = json.loads((out / "over_seeds.json").read_text())
    (g,) = seeds["groups"]
    assert seeds["frontiers"]["orv"]["pareto_kth"] == data["valves"]["orv"]["pareto_kth"]
    for s in g["per_seed"]:
        (r,) = [r for r in rows if r["policy"] == s["policy"]]
        iae, eff = float(r["iae"]), float(r["efficiency"])
        assert s["frontier"]["iae_ratio_matched_efficiency"] == pytest.approx(iae / f.iae_at(eff))
        assert s["frontier"]["efficiency_gain_matched_iae"] == pytest.approx(eff - f.efficiency_at(iae))
        assert s["frontier"]["dominated"] == bool(f.dominating(iae, eff))
    assert "iae_ratio_matched_efficiency_ci95" in g["frontier"] and "iae_ratio_ci95" in g  # both yardsticks
    summary = (out / "summary.md").read_text()
    for heading in ("## The baseline's k_th frontier", "### Every learned policy against the frontier",
                    "## Learned policies over seeds against the baseline's frontier", "## Learned policies over seeds"):
        assert heading in summary
    assert "![frontier_orv](frontier_orv.png)" in summary
    assert (out / "frontier_orv.png").stat().st_size > 10_000


def test_evaluate_frontier_bad_sweep_is_a_clear_error(tmp_path, capsys):
    for bad in ("0.4:1", "1.5", "0.2:0.1:0.05"):
        with pytest.raises(SystemExit) as exc:
            evaluate.main(["--frontier-kth", bad, "--dtheta", "20", "--mass", "2.2", "--out", str(tmp_path / "o")])
        assert exc.value.code == 2
        assert "--frontier-kth" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
