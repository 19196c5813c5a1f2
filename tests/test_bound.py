"""The per-task bound (orv_gym/yardsticks/bound.py): replay, parameterization, optimizer, bad inputs."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from helpers import cross_machine_rel_tolerance

from orv_gym.evaluation.conditions import Condition
from orv_gym.yardsticks import bound as B

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "docs" / "results" / "yardsticks"
REF = Condition(20.0, 2.2)


@pytest.mark.machine_sensitive
def test_recorded_bound_replays_to_its_recorded_return():
    """Each recorded reference-case bound (both valves, both classes), replayed through gym.make, gives its return.

    Tolerance: the stated cross-CPU bound of the env's own numerics (benchmarks/results/reproducibility.json,
    "baseline": a replay is open-loop, so no torch in it, only the compiled plant the baseline rows measure).
    """
    summary = json.loads((RESULTS / "bound_n2.json").read_text())
    tol = cross_machine_rel_tolerance("baseline")
    checked = 0
    for rec in summary["records"]:
        if (rec["dtheta_deg"], rec["mass_kg"]) != (REF.dtheta_deg, REF.mass_kg):
            continue
        with np.load(RESULTS / f"bound_n2_{rec['valve']}.npz") as npz:
            seq = npz[rec["sequence_key"]]
        got = B.replay(rec["valve"], rec["units"], REF, rec["class"], seq, rec["reward_energy"])
        assert got.episode_return == pytest.approx(rec["return"], rel=tol, abs=0), rec["sequence_key"]
        assert got.iae == pytest.approx(rec["iae"], rel=tol, abs=0)
        assert got.status == "ok"
        # and the bound is what its record says it is: at least the best candidate it was compared with
        assert rec["return"] >= rec["best_candidate_return"] - tol * abs(rec["best_candidate_return"])
        checked += 1
    assert checked == 4  # orv, mvs x kth, valve


def test_default_objective_is_the_envs():
    env = gym.make("orv_gym/ORVArm-v1")
    assert env.unwrapped.reward_weights.energy_per_j == B.DEFAULT_REWARD_ENERGY
    assert env.unwrapped.control_dt == B.CONTROL_DT_S
    env.close()


@pytest.mark.parametrize("shift", [0.0, 0.5])
def test_zero_residual_reproduces_the_warm_start_exactly(shift):
    rng = np.random.default_rng(3)
    lo, hi = -10.0, 30.0
    warm = rng.uniform(lo, hi, size=(500, 2))
    warm[:20] = lo  # on the range's edges too
    warm[20:40] = hi
    p = B.KnotResidual(warm, lo, hi, knots=16, knot_shift=shift)
    assert p.dim == 32
    assert np.array_equal(p.sequence(np.zeros(p.dim)), warm)


def test_residual_is_piecewise_linear_between_knots_and_clipped():
    warm = np.full((500, 1), 0.7)
    p = B.KnotResidual(warm, 0.4, 1.0, knots=5)
    z = np.array([0.0, 2.0, -2.0, 0.5, 0.0])
    knots = p.knot_times
    assert knots[0] == 0.0 and knots[-1] == 499.0
    r = p.residual(z)[:, 0]
    assert r[0] == 0.0 and r[-1] == 0.0
    for s in range(500):  # the straight line between the two knots around each step, by hand
        i = min(int(s // (knots[1] - knots[0])), 3)
        t0, t1 = knots[i], knots[i + 1]
        assert r[s] == pytest.approx(z[i] + (s - t0) / (t1 - t0) * (z[i + 1] - z[i]), abs=1e-12)
    seq = p.sequence(z)
    assert seq.max() == 1.0 and seq.min() == 0.4  # 0.7 + 0.3 x (+-2) clipped to the k_th range
    assert seq[0, 0] == 0.7


def test_kth_schedule_candidate_replays_bit_for_bit():
    """The baseline at a constant k_th (the evaluation's residual mode) is its own k_th schedule in threshold mode."""
    cand = B.baseline_sweep("orv", 2, REF, [0.92])[0]
    assert cand.kth is not None and np.all(cand.kth == 0.92)
    env = gym.make("orv_gym/ORVArm-v1", action_mode="residual", kth=0.92, dtheta_deg=20.0, mass_kg=2.2)
    env.reset(seed=0)
    total, done = 0.0, False
    while not done:
        _o, r, term, trunc, _i = env.step(np.zeros(1, dtype=np.float32))
        total += r
        done = term or trunc
    assert cand.episode_return == total
    got = B.replay("orv", 2, REF, "kth", cand.kth)
    assert got.episode_return == cand.episode_return
    assert got.iae == pytest.approx(cand.iae, rel=1e-12)
    # the optimizer's fast path gives the very same return
    ev = B.SequenceEvaluator(B.BoundProblem("orv", 2, REF, "kth"))
    assert ev.episode_return(cand.kth) == got.episode_return
    ev.close()


def test_valve_actions_invert_the_kernels_map():
    problem = B.BoundProblem("orv", 2, REF, "valve")
    lo, hi = problem.limits
    x = np.linspace(lo, hi, 1001).reshape(-1, 1)
    a = problem.actions(x)
    assert np.all(np.abs(a) <= 1.0)
    back = lo + 0.5 * (a + 1.0) * (hi - lo)
    assert np.max(np.abs(back - x)) < 1e-13 * (hi - lo)


def test_optimizer_never_ends_below_its_warm_start():
    cands = B.baseline_sweep("mvs", 2, REF, [0.85, 0.9])
    problem = B.BoundProblem("mvs", 2, REF, "kth")
    config = B.OptimizerConfig(evaluations=24, restarts=(B.Restart("best", 0.05, 0.0, 1.0),
                                                         B.Restart("incumbent", 0.02, 0.5, 1.0)), popsize=6)
    res = B.optimize(problem, cands, config)
    best = max(cands, key=lambda c: c.episode_return)
    assert res.warm_start == best.label
    assert res.warm_start_return == best.episode_return  # a k_th schedule replays exactly (test above)
    assert res.episode_return >= res.warm_start_return
    assert res.evaluations <= 24
    assert np.all(np.diff(res.history) >= 0) and res.history[-1] == res.episode_return
    assert res.best_at(0.5) <= res.best_at(1.0) == res.episode_return
    assert B.replay("mvs", 2, REF, "kth", res.sequence).episode_return == res.episode_return


def test_bad_inputs_get_clear_errors():
    seq = np.full((500, 1), 0.9)
    with pytest.raises(B.BoundError, match="unknown sequence class 'spool'"):
        B.replay("orv", 2, REF, "spool", seq)
    with pytest.raises(B.BoundError, match="unknown valve 'xyz'"):
        B.replay("xyz", 2, REF, "kth", seq)
    with pytest.raises(B.BoundError, match=r"must have shape \(500, 1\).*got \(499, 1\)"):
        B.replay("orv", 2, REF, "kth", seq[:-1])
    with pytest.raises(B.BoundError, match=r"must have shape \(500, 2\)"):
        B.replay("mvs", 2, REF, "valve", np.zeros((500, 1)))
    bad = seq.copy()
    bad[17, 0] = np.nan
    with pytest.raises(B.BoundError, match="non-finite.*step 17"):
        B.replay("orv", 2, REF, "kth", bad)
    with pytest.raises(B.BoundError, match=r"0\.2 k_th at step 0.*outside.*\[0\.4, 1\.0\]"):
        B.replay("orv", 2, REF, "kth", np.full(500, 0.2))
    with pytest.raises(B.BoundError, match="array of numbers"):
        B.replay("orv", 2, REF, "kth", "fast")
    with pytest.raises(B.BoundError, match="condition mass_kg"):
        B.replay("orv", 2, (20.0, -1.0), "kth", seq)
    with pytest.raises(B.BoundError, match="units"):
        B.BoundProblem("orv", 1, REF, "kth")
    with pytest.raises(B.BoundError, match="no candidate has a 'kth' sequence"):
        B.optimize(B.BoundProblem("orv", 2, REF, "kth"), [])
    with pytest.raises(B.BoundError, match="restart start"):
        B.Restart("worst")
    with pytest.raises(B.BoundError, match="knots"):
        B.KnotResidual(np.zeros((10, 1)), 0.0, 1.0, knots=1)


def test_held_action_rollout_reproduces_the_policys_own():
    """A 5 ms policy recorded at 1 ms (its action held for 5 steps) runs the same episode as in its own env."""
    from orv_gym.evaluation.policies import parse_policies

    spec = parse_policies(str(REPO / "agents" / "models" / "orv_threshold"))[0]
    cand = B.record_policy(spec, "orv", REF)
    assert cand.info["agent_dt_steps"] == 5
    assert cand.native_iae is not None and cand.iae == pytest.approx(cand.native_iae, rel=1e-12)
    assert cand.kth is not None and cand.kth.shape == (500, 1)
    assert np.all(cand.kth[0:5] == cand.kth[0])  # held for its agent period
    # its k_th schedule replays bit for bit in threshold mode
    assert B.replay("orv", 2, REF, "kth", cand.kth).episode_return == cand.episode_return
