"""Recruitment fidelity (issue 9): the corrected baseline, the study's printed law, the calibration facts.

Reference case: 20 deg rise in 0.5 s, 2.2 kg, k_th = 1. The acceptance
numbers are in docs/model.md (section 7) and docs/reproduction.md.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import cross_machine_rel_tolerance

from orv_gym import metrics as M
from orv_gym.params import ControllerParams, ParameterError, SolverParams, preset
from orv_gym.simulation import ArmTask, simulate_arm

REFERENCE = ArmTask()
VALVES = ("orv", "mvs")


def run(valve, law="corrected", kth=1.0, solver="fast", name="default", method=None, substeps=None, **overrides):
    params = preset(name, valve_type=valve, **overrides)
    solver_params = None
    if method is not None:
        solver_params = SolverParams(method=method, substeps=SolverParams.substeps if substeps is None else substeps)
    return simulate_arm(params, REFERENCE, ControllerParams(kth=kth, law=law), solver=solver,
                        solver_params=solver_params).metrics


@pytest.fixture(scope="module")
def corrected():
    return {(v, s): run(v, solver=s) for v in VALVES for s in ("fast", "reference")}


# --- the study's printed law is kept exactly -----------------------------------


# The study's law on "g761", the previous default plant (dp_N = 3.5 MPa), before the corrected law existed:
# iae_rad_s of the "is_default" rows of benchmarks/results/calibration.json at commit e153317 (the parent of
# 9cba155, which replaced those rows; `git show e153317:benchmarks/results/calibration.json`), with the solver
# of that time (ros2 at 4 substeps, the -v0 envs' loop). Recorded by another run (and machine), so compared
# within the measured cross-CPU bound of the baseline (benchmarks/reproducibility.py ->
# benchmarks/results/reproducibility.json, bounds["baseline"]); on one machine the run is bit-identical.
STUDY_LAW_G761_IAE = {"orv": 0.00752766681250405, "mvs": 0.007374253722667527}


@pytest.mark.machine_sensitive
@pytest.mark.parametrize("valve", VALVES)
def test_study_law_reproduces_the_previous_reference_case_iae(valve):
    iae = run(valve, law="study", name="g761", method="ros2", substeps=4)["iae"]
    assert iae == pytest.approx(STUDY_LAW_G761_IAE[valve], rel=cross_machine_rel_tolerance("baseline"), abs=0.0)


def test_unknown_controller_law_is_refused_by_name():
    with pytest.raises(ParameterError, match="'pid'"):
        ControllerParams(law="pid").validate()


# --- acceptance on the reference case, both solvers -----------------------------


@pytest.mark.parametrize("valve", VALVES)
@pytest.mark.parametrize("solver", ["fast", "reference"])
def test_recruited_muscle_does_not_go_slack_again(corrected, valve, solver):
    assert corrected[valve, solver]["reslack_count"] == 0


@pytest.mark.parametrize("solver", ["fast", "reference"])
def test_orv_late_error_within_one_degree(corrected, solver):
    assert corrected["orv", solver]["late_error_deg"] <= 1.0


@pytest.mark.parametrize("solver", ["fast", "reference"])
def test_mvs_recovers_monotonically_after_its_longer_dwell(corrected, solver):
    # The MVS's muscle 2 turns taut 0.12 s after recruitment at a ~3.5 deg lag;
    # 0.15 s after recruitment it is still recovering (docs/model.md, section 7:
    # the 1 deg target is not met there). What the corrected law guarantees: no
    # re-slack, and the error falls from the dip without overshooting past 1 deg.
    params = preset("default", valve_type="mvs")
    traj = simulate_arm(params, REFERENCE, ControllerParams(), solver=solver).trajectory
    m = corrected["mvs", solver]
    err = np.degrees(traj.reference - traj.angle)
    taut = np.nonzero(traj.muscle_pressures[:, 1] > M.TAUT_PRESSURE_PA)[0][0]
    peak = taut + int(np.argmax(err[taut:]))
    assert err[peak] == pytest.approx(m["dip_deg"], abs=0.05)
    assert err[peak:].min() > -1.0
    assert np.all(np.diff(err[peak + 10:]) < 0.02)


@pytest.mark.parametrize("valve", VALVES)
def test_solvers_agree_on_the_recruitment_metrics(corrected, valve):
    fast, ref = corrected[valve, "fast"], corrected[valve, "reference"]
    assert fast["dip_deg"] == pytest.approx(ref["dip_deg"], abs=0.01)
    assert fast["late_error_deg"] == pytest.approx(ref["late_error_deg"], abs=0.01)
    assert fast["dwell_s"] == pytest.approx(ref["dwell_s"], abs=1.5e-3)
    assert fast["iae"] == pytest.approx(ref["iae"], rel=5e-3)


# --- the recalibrated facts ------------------------------------------------------


@pytest.mark.parametrize("valve", VALVES)
def test_recruitment_at_about_minus_13_degrees(corrected, valve):
    # the study's fact (benchmarks/results/calibration.json, "study_facts"), within docs/model.md section 7's bound
    (angle,) = corrected[valve, "fast"]["recruit_angles_deg"]
    assert abs(angle - (-13.0)) <= 0.5


def test_the_orv_dips_about_two_degrees(corrected):
    # the study's fact (benchmarks/results/calibration.json, "study_facts"), within docs/model.md section 7's bound
    assert abs(corrected["orv", "fast"]["dip_deg"] - 2.0) <= 0.5


def test_the_mvs_dwell_is_longer_than_the_orvs(corrected):
    assert corrected["mvs", "fast"]["dwell_s"] > corrected["orv", "fast"]["dwell_s"]


def test_priming_helps_the_mvs_and_not_the_orv():
    assert run("mvs", kth=0.8)["iae"] < run("mvs", kth=1.0)["iae"]
    assert run("orv", kth=0.8)["iae"] >= run("orv", kth=1.0)["iae"]


def test_corrected_law_equals_the_study_law_until_recruitment():
    params = preset("default", valve_type="orv")
    a = simulate_arm(params, REFERENCE, ControllerParams(law="study")).trajectory
    b = simulate_arm(params, REFERENCE, ControllerParams(law="corrected")).trajectory
    first = int(np.argmax(a.recruitment >= 2))
    assert first > 0
    np.testing.assert_array_equal(a.angle[: first + 1], b.angle[: first + 1])
    np.testing.assert_array_equal(a.command[:first], b.command[:first])


# --- the metrics themselves --------------------------------------------------------


def _series(pressure_kpa, rec_at=2):
    t = np.arange(len(pressure_kpa)) * 0.1
    rec = np.where(np.arange(len(t)) >= rec_at, 2, 1)
    p = np.zeros((len(t), 2))
    p[:, 0] = 700e3
    p[:, 1] = np.asarray(pressure_kpa) * 1e3
    return t, rec, p


def test_reslack_count_counts_taut_to_slack_after_first_taut():
    t, rec, p = _series([0, 0, 0, 0, 50, 60, 0, 0, 40, 0, 30, 30])
    assert M.reslack_count(t, rec, p, t_end=t[-1]) == 2
    # transitions after t_end are not counted
    assert M.reslack_count(t, rec, p, t_end=t[7]) == 1
    # never taut: 0; nothing recruited: None
    assert M.reslack_count(*_series([0] * 8), t_end=0.7) == 0
    assert M.reslack_count(t, np.ones_like(rec), p, t_end=t[-1]) is None


def test_late_error_window_starts_after_the_dip_window():
    t = np.arange(0, 0.5001, 0.001)
    rec = np.where(t >= 0.2, 2, 1)
    ref = np.zeros_like(t)
    angle = np.where((t > 0.2) & (t < 0.34), -math.radians(3.0), 0.0)  # inside the dip window
    angle[t > 0.4] = -math.radians(0.5)
    assert M.late_error_deg(t, ref, angle, rec, t_end=0.5) == pytest.approx(0.5)
    assert M.late_error_deg(t, ref, angle, np.ones_like(rec), t_end=0.5) is None


# --- the evaluation reports both laws -----------------------------------------------


def test_policy_specs_name_the_controller_law():
    from orv_gym.evaluation import EvaluationError, parse_policy

    spec = parse_policy("baseline:controller=study,kth=0.8")
    assert (spec.kind, spec.controller, spec.kth, spec.label) == ("baseline", "study", 0.8,
                                                                   "baseline:controller=study,kth=0.8")
    assert parse_policy("baseline").controller == "corrected"
    assert parse_policy("baseline:kth=0.9").label == "baseline:kth=0.9"
    with pytest.raises(EvaluationError, match="'pid'"):
        parse_policy("baseline:controller=pid")
    with pytest.raises(EvaluationError, match="expected baseline"):
        parse_policy("baseline:gain=2")


def test_evaluate_writes_the_recruitment_columns(tmp_path):
    import csv

    from orv_gym.cli.evaluate import main

    out = tmp_path / "eval"
    assert main(["--policies", "baseline,baseline:controller=study", "--grid", "reference", "--workers", "1",
                 "--out", str(out), "--no-progress"]) == 0
    rows = list(csv.DictReader((out / "results.csv").open()))
    by = {(r["policy"], r["valve"]): r for r in rows}
    assert set(by) == {(p, v) for p in ("baseline", "baseline:controller=study") for v in VALVES}
    for (policy, valve), r in by.items():
        assert r["controller"] == ("study" if "study" in policy else "corrected")
        expected = run(valve, law=r["controller"])
        assert float(r["reslack_count"]) == expected["reslack_count"]
        assert float(r["late_error_deg"]) == pytest.approx(expected["late_error_deg"], abs=1e-9)
        assert float(r["dwell_s"]) == pytest.approx(expected["dwell_s"], abs=1e-9)


def test_env_controller_kwarg_is_checked_and_reaches_the_baseline_policy():
    import gymnasium as gym

    import orv_gym
    from orv_gym.baseline_policy import BaselinePolicy

    gym.register_envs(orv_gym)
    with pytest.raises(ValueError, match="'pid'"):
        gym.make("orv_gym/ORVArm-v1", controller="pid")
    env = gym.make("orv_gym/MVSArm-v1", controller="study")
    assert BaselinePolicy.from_env(env).controller == "study"
    from orv_gym.versions import LATEST_VERSION, VERSIONS

    assert env.unwrapped.mass_range == VERSIONS[LATEST_VERSION].mass_range_kg  # the benchmark task by default
