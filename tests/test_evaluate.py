"""orv-evaluate and orv_gym.evaluation: outputs, agreement with the simulator, policy loading and errors.

Runs :func:`orv_gym.cli.evaluate.main` in-process on tiny grids; one subprocess call of
``python -m orv_gym.cli.simulate --json`` proves the numbers match the simulator's
command line.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import ORV

from orv_gym import ENV_IDS, evaluation
from orv_gym.cli import evaluate
from orv_gym.params import ControllerParams, preset
from orv_gym.simulation import simulate_arm
from orv_gym.tasks import DEFAULT_RISE_PLACEMENT, ArmTask, placed_task

REPO = Path(__file__).resolve().parents[1]

REQUIRED_COLUMNS = {"policy", "valve", "kth", "dtheta_deg", "mass_kg", "iae", "efficiency", "dip_deg",
                    "recruit_angle_deg", "max_abs_error_deg"}


def read_rows(path: Path) -> tuple[list[str], list[dict]]:
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        return list(reader.fieldnames or []), list(reader)


def num(text: str) -> float | None:
    return None if text == "" else float(text)


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "out"
    code = evaluate.main(["--dtheta", "20", "--mass", "2.2", "--out", str(out), "--no-progress"])
    assert code == 0
    return out


def test_reference_case_outputs(reference_run):
    columns, rows = read_rows(reference_run / "results.csv")
    assert REQUIRED_COLUMNS <= set(columns)
    assert [(r["policy"], r["valve"]) for r in rows] == [("baseline", "orv"), ("baseline", "mvs")]
    summary = (reference_run / "summary.md").read_text()
    assert "## Averaged over the conditions" in summary and "## Per condition" in summary
    assert "| policy | valve | k_th | conditions | failures | mean IAE (rad s) | mean efficiency |" in summary
    assert "| dtheta (deg) | mass (kg) | baseline ORV IAE | baseline ORV eff |" in summary
    assert "| 20 | 2.2 |" in summary
    assert not list(reference_run.glob("*.png"))  # plots only with --plots
    assert not [p for p in reference_run.iterdir() if p.name.startswith(".")]  # no temporary files left


def test_baseline_numbers_equal_simulate_arm(reference_run):
    _, rows = read_rows(reference_run / "results.csv")
    for r in rows:
        m = simulate_arm(preset("default", valve_type=r["valve"]), ArmTask(20.0, 2.2)).metrics
        assert float(r["iae"]) == pytest.approx(m["iae"], rel=1e-6)
        assert float(r["efficiency"]) == pytest.approx(m["efficiency"], rel=1e-6)
        assert num(r["dip_deg"]) == pytest.approx(m["dip_deg"], rel=1e-5, abs=1e-5)
        assert num(r["recruit_angle_deg"]) == pytest.approx(m["recruit_angles_deg"][0], rel=1e-5, abs=1e-5)
        assert float(r["max_abs_error_deg"]) == pytest.approx(m["max_abs_error_deg"], rel=1e-5, abs=1e-5)
        assert r["status"] == "ok"


def test_baseline_numbers_equal_the_simulate_command_line(reference_run):
    proc = subprocess.run([sys.executable, "-m", "orv_gym.cli.simulate", "--json"], cwd=REPO, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    sim = json.loads(proc.stdout)
    _, rows = read_rows(reference_run / "results.csv")
    orv = next(r for r in rows if r["valve"] == sim["valve"])
    assert float(orv["iae"]) == pytest.approx(sim["iae"], rel=1e-6)
    assert float(orv["efficiency"]) == pytest.approx(sim["efficiency"], rel=1e-6)
    assert num(orv["dip_deg"]) == pytest.approx(sim["dip_deg"], rel=1e-5, abs=1e-5)
    assert num(orv["recruit_angle_deg"]) == pytest.approx(sim["recruit_angles_deg"][0], rel=1e-5, abs=1e-5)


def _episode(valve: str, mode: str, condition: evaluation.Condition, kth: float = 1.0) -> dict:
    env = evaluation.make_env(ENV_IDS[valve], {"action_mode": mode, "kth": kth}, [condition])
    if mode == "direct":
        act = evaluation.make_actor(evaluation.baseline_spec(1.0), env)
    else:
        zero = np.zeros(env.action_space.shape, dtype=np.float32)
        act = lambda obs, first: zero  # noqa: E731 - the baseline runs inside the env
    return evaluation.episode_metrics(evaluation.rollout(env, act, condition, seed=0))


@pytest.mark.parametrize("valve", ["orv", "mvs"])
@pytest.mark.parametrize("condition", [evaluation.Condition(20.0, 2.2), evaluation.Condition(45.0, 1.8)])
def test_direct_baseline_policy_equals_residual_zero_actions(valve, condition):
    """k_th = 1: BaselinePolicy (direct mode) and the env's own baseline (residual, zero action) agree.

    Not bit for bit: the policy reads the float32 observation, the env's baseline float64 sensors.
    """
    direct = _episode(valve, "direct", condition)
    residual = _episode(valve, "residual", condition)
    assert direct["iae"] == pytest.approx(residual["iae"], rel=1e-5)
    assert direct["efficiency"] == pytest.approx(residual["efficiency"], rel=1e-5)
    assert len(direct["recruit_angles_deg"]) == len(residual["recruit_angles_deg"])
    assert direct["recruit_angles_deg"] == pytest.approx(residual["recruit_angles_deg"], abs=1e-5)
    if residual["dip_deg"] is None:
        assert direct["dip_deg"] is None
    else:
        assert direct["dip_deg"] == pytest.approx(residual["dip_deg"], abs=1e-5)
    # the residual path runs the simulator's controller on the same sensors: equal to rounding
    task = placed_task(condition.dtheta_deg, condition.mass_kg, DEFAULT_RISE_PLACEMENT)
    m = simulate_arm(preset("default", valve_type=valve), task).metrics
    assert residual["iae"] == pytest.approx(m["iae"], rel=1e-9)
    assert residual["recruit_angles_deg"] == pytest.approx(m["recruit_angles_deg"], abs=1e-9)


def test_priming_baseline_equals_simulate_arm():
    c = evaluation.Condition(20.0, 2.2)
    for valve in ("orv", "mvs"):
        got = _episode(valve, "residual", c, kth=0.95)
        m = simulate_arm(preset("default", valve_type=valve), ArmTask(20.0, 2.2), ControllerParams(kth=0.95)).metrics
        assert got["iae"] == pytest.approx(m["iae"], rel=1e-9)
        assert got["efficiency"] == pytest.approx(m["efficiency"], rel=1e-9)
        assert got["dip_deg"] == pytest.approx(m["dip_deg"], abs=1e-9)


def test_two_by_one_grid_with_kth_list_and_plots(tmp_path):
    out = tmp_path / "out"
    code = evaluate.main(["--dtheta", "20,25", "--mass", "2.2", "--kth", "1", "0.9", "--plots", "--out", str(out),
                          "--no-progress"])
    assert code == 0
    columns, rows = read_rows(out / "results.csv")
    assert REQUIRED_COLUMNS <= set(columns)
    assert len(rows) == 2 * 2 * 2  # k_th x valves x conditions
    assert {(r["policy"], float(r["kth"])) for r in rows} == {("baseline", 1.0), ("baseline:kth=0.9", 0.9)}
    assert {(float(r["dtheta_deg"]), float(r["mass_kg"])) for r in rows} == {(20.0, 2.2), (25.0, 2.2)}
    summary = (out / "summary.md").read_text()
    for heading in ("## Averaged over the conditions", "## Baseline by k_th", "## Per condition"):
        assert heading in summary
    assert "| 25 | 2.2 |" in summary and "| 0.9 |" in summary
    ratios = {a["policy"] + a["valve"]: a["iae_ratio"] for a in evaluation.averaged(
        [{**r, "iae": float(r["iae"]), "kth": float(r["kth"]), "dtheta_deg": float(r["dtheta_deg"]),
          "mass_kg": float(r["mass_kg"]), "efficiency": num(r["efficiency"])} for r in rows])}
    assert ratios["baselineorv"] == pytest.approx(1.0) and ratios["baselinemvs"] == pytest.approx(1.0)
    assert ratios["baseline:kth=0.9mvs"] < 1.0  # priming helps the MVS
    for name in ("trajectories.png", "iae_heatmaps.png", "iae_efficiency_vs_kth.png", "efficiency_vs_iae.png"):
        assert (out / name).stat().st_size > 1000


def _write_config(folder: Path, **extra) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    config = {"algo": "sac", "env_id": ORV,
              "env_kwargs": {"action_mode": "residual", "agent_dt": 0.005}, **extra}
    (folder / "config.json").write_text(json.dumps(config))


def _expect_error(capsys, out: Path, *argv: str) -> str:
    with pytest.raises(SystemExit) as info:
        evaluate.main([*argv, "--dtheta", "20", "--mass", "2.2", "--out", str(out), "--no-progress"])
    assert info.value.code == 2
    assert not out.exists()  # nothing written, not even the folder
    return capsys.readouterr().err


def test_missing_policy_path_is_a_clear_error(tmp_path, capsys):
    missing = tmp_path / "no_such_run"
    err = _expect_error(capsys, tmp_path / "out", "--policies", f"baseline,{missing}")
    assert str(missing) in err and "does not exist" in err


def test_corrupt_model_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad"
    _write_config(bad)
    (bad / "model.zip").write_bytes(b"this is not a zip file \x00\x01\x02" * 10)
    err = _expect_error(capsys, tmp_path / "out", "--policies", str(bad / "model.zip"))
    assert str(bad / "model.zip") in err and "cannot load" in err
    err = _expect_error(capsys, tmp_path / "out", "--policies", str(bad))  # the folder form
    assert str(bad / "model.zip") in err


def test_run_folder_problems_are_clear_errors(tmp_path, capsys):
    empty = tmp_path / "empty"
    _write_config(empty)
    err = _expect_error(capsys, tmp_path / "out", "--policies", str(empty))
    assert str(empty) in err and "best_model.zip" in err
    noconfig = tmp_path / "noconfig"
    noconfig.mkdir()
    (noconfig / "model.zip").write_bytes(b"x")
    err = _expect_error(capsys, tmp_path / "out", "--policies", str(noconfig / "model.zip"))
    assert "config.json" in err
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "config.json").write_text("{not json")
    (broken / "model.zip").write_bytes(b"x")
    err = _expect_error(capsys, tmp_path / "out", "--policies", str(broken))
    assert "config.json" in err
    err = _expect_error(capsys, tmp_path / "out", "--policies", "baseline:kth=1.5")
    assert "k_th" in err


def test_learned_model_is_evaluated_with_the_same_rollout(tmp_path):
    gym = pytest.importorskip("gymnasium")
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    env_kwargs = {"action_mode": "residual", "agent_dt": 0.005}
    env = gym.make(ORV, **env_kwargs)
    model = sb3.SAC("MlpPolicy", env, learning_starts=10, batch_size=16, policy_kwargs={"net_arch": [16, 16]},
                    seed=0, device="cpu")
    model.learn(50)
    run = tmp_path / "run"
    _write_config(run)
    model.save(run / "best_model.zip")
    venv = VecNormalize(DummyVecEnv([lambda: gym.make(ORV, **env_kwargs)]))
    venv.reset()
    venv.save(run / "vecnormalize.pkl")

    out = tmp_path / "out"
    code = evaluate.main(["--policies", f"baseline,{run}", "--dtheta", "20", "--mass", "2.2", "--out", str(out),
                          "--no-progress"])
    assert code == 0
    _, rows = read_rows(out / "results.csv")
    assert [(r["policy"], r["valve"], r["kind"]) for r in rows] == [
        ("baseline", "orv", "baseline"), ("baseline", "mvs", "baseline"), ("run", "orv", "learned")]
    learned = rows[2]
    assert learned["source"] == str(run / "best_model.zip")
    assert learned["action_mode"] == "residual" and learned["status"] == "ok"
    assert np.isfinite(float(learned["iae"])) and float(learned["iae"]) > 0
    summary = (out / "summary.md").read_text()
    assert "| run | ORV |" in summary and "skipped MVS" in summary

    # the same numbers from an in-process roll-out with the normalized observations
    spec = evaluation.parse_policy(str(run))
    assert spec.vecnormalize_path == str(run / "vecnormalize.pkl")
    job = evaluation.Job(spec, "orv", (evaluation.Condition(20.0, 2.2),))
    again = evaluation.run_job(job).rows[0]
    assert again["iae"] == pytest.approx(float(learned["iae"]), rel=1e-12)


def test_study_paper_on_a_tiny_grid(tmp_path):
    out, docs = tmp_path / "out", tmp_path / "docs"
    code = evaluate.main(["--study", "paper", "--dtheta", "20", "--mass", "2.2", "--out", str(out), "--docs", str(docs),
                          "--no-progress"])
    assert code == 0
    text = (docs / "reproduction.md").read_text()
    for heading in ("## 1. Reference case", "## 2. Priming threshold k_th", "## 3. Efficiency",
                    "## 4. Nominal flow Q_N", "## 5. Bench validation experiment", "## 6. Recruitment fidelity",
                    "## 7. Discussion"):
        assert heading in text
    assert "about -13 deg" in text and "The ORV dips 2.00 deg" in text
    assert "### Every k_th of the study's sweep" in text and "corrected re-slack" in text
    for fig in ("repro_reference_trajectories.png", "repro_kth_sweep.png", "repro_qn_sweep.png", "repro_bench.png"):
        assert (docs / "figures" / fig).stat().st_size > 1000
        assert f"figures/{fig}" in text
    _, rows = read_rows(out / "results.csv")
    assert sum(r["experiment"] == "qn_sweep" for r in rows) == 2 * 2 * 5  # laws x valves x Q_N
    assert {float(r["kth"]) for r in rows if r["experiment"] == "grid"} == {1.0, 0.95, 0.9, 0.85, 0.8, 0.6, 0.4}
    assert {r["controller"] for r in rows} == {"corrected", "study"}


def test_spec_kinds_are_the_one_dispatch_point_of_the_spec_syntax(monkeypatch):
    """A kind added to SPEC_KINDS is parsed by parse_policy and keeps its options in a --policies list."""
    from orv_gym.evaluation import spec_parsing

    built = []

    def build(text, values):
        built.append(values)
        return evaluation.baseline_spec(values.get("kth", 1.0))

    kind = spec_parsing.SpecKind("probe", {"kth": spec_parsing._kth_value, "mode": lambda text, v: v}, build,
                                 "expected probe[:kth=K,mode=M]")
    monkeypatch.setitem(spec_parsing.SPEC_KINDS, "probe", kind)
    assert evaluation.split_policy_list("probe:mode=a,kth=0.5,baseline:kth=0.9,controller=study,x") == [
        "probe:mode=a,kth=0.5", "baseline:kth=0.9,controller=study", "x"]
    assert evaluation.parse_policy("probe:mode=a,kth=0.5,kth=0.6").kth == 0.6  # the last value of an option
    assert built[-1] == {"mode": "a", "kth": 0.6}
    with pytest.raises(evaluation.EvaluationError, match=r"policy spec 'probe:nope=1': expected probe"):
        evaluation.parse_policy("probe:nope=1")
    with pytest.raises(evaluation.EvaluationError, match=r"policy spec 'probe:kth=x': k_th 'x' is not a number"):
        evaluation.parse_policy("probe:kth=x")
    # anything that is no kind's name is a path
    assert spec_parsing.spec_kind("probes:kth=1") is None and spec_parsing.spec_kind("baseline").name == "baseline"
    with pytest.raises(evaluation.EvaluationError, match="policy path 'probes' does not exist"):
        evaluation.parse_policy("probes")


def test_the_report_helpers_format_one_way():
    from orv_gym.evaluation.formatting import iqm_ci_text, markdown_table
    from orv_gym.evaluation.row_values import condition_key, number, row_conditions_float

    assert markdown_table(("a", "b"), [(1, "x"), (2.5, None)]) == "| a | b |\n|---|---|\n| 1 | x |\n| 2.5 | None |"
    stats = {"ratio_iqm": 0.5, "ratio_ci95": [0.25, float("nan")]}
    assert iqm_ci_text(stats, "ratio", ".3f") == "0.500 [0.250, n/a]"
    assert iqm_ci_text({"d_iqm": 0.0, "d_ci95": [-0.01, 0.02]}, "d", "+.4f") == "+0.0000 [-0.0100, +0.0200]"
    rows = [{"dtheta_deg": "20.0", "mass_kg": "2.2"}, {"dtheta_deg": 20, "mass_kg": 2.2}, {"dtheta_deg": 5.0,
                                                                                         "mass_kg": 1}]
    assert condition_key(rows[0]) == condition_key(rows[1]) == (20.0, 2.2)
    assert row_conditions_float(rows) == [(5.0, 1.0), (20.0, 2.2)]
    assert number("0.25") == 0.25 and all(np.isnan(number(v)) for v in (None, "", "n/a"))


def test_a_conditions_file_is_read_in_order_and_bad_ones_are_named(tmp_path):
    from orv_gym.evaluation import EvaluationError, read_conditions_file

    good = tmp_path / "set.json"
    good.write_text(json.dumps({"conditions": [[30.5, 1.2], [22.0, 2.3], [30.5, 1.2]]}))
    got = read_conditions_file(good)
    assert [(c.dtheta_deg, c.mass_kg) for c in got] == [(30.5, 1.2), (22.0, 2.3)]  # the repeat dropped
    shipped = read_conditions_file(REPO / "docs/results/yardsticks/conditions_generalization_n2.json")
    assert len(shipped) == 48
    with pytest.raises(EvaluationError, match="no such conditions file"):
        read_conditions_file(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps([[30.0, -1.0]]))
    with pytest.raises(EvaluationError, match=r"each condition must be \[dtheta_deg, mass_kg\].*-1.0"):
        read_conditions_file(bad)
