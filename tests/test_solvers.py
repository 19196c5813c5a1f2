"""The fast path against the tight-tolerance reference path, and its own convergence.

Issue contract: on the reference case and the 45 deg / 2.2 kg case, for both
valve types, the fast path's IAE is within 0.5 % of the reference path's and
the arm angle within 0.01 deg at every control instant; halving the fast
path's substep changes IAE by < 0.2 %; halving the orifice transition pressure
changes IAE by < 1 %.

Under random exploration (issue 12): direct-mode uniform random actions
replayed open loop through both paths, the fast path's arm angle stays within
1 deg of the reference's (the issue's limit on an episode's largest error;
benchmarks/agreement.py measures whole episodes, the median and the yardstick).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import random_direct_episode

from orv_gym.params import SolverParams, preset
from orv_gym.simulation import ArmTask, simulate_arm

CASES = [
    ("orv", ArmTask(rise_deg=20.0, tip_mass_kg=2.2)),
    ("orv", ArmTask(rise_deg=45.0, tip_mass_kg=2.2)),
    ("mvs", ArmTask(rise_deg=20.0, tip_mass_kg=2.2)),
    ("mvs", ArmTask(rise_deg=45.0, tip_mass_kg=2.2)),
]
IDS = [f"{valve}-{task.rise_deg:.0f}deg" for valve, task in CASES]


@pytest.fixture(scope="module", params=CASES, ids=IDS)
def pair(request):
    valve, task = request.param
    params = preset("default", valve_type=valve)
    fast = simulate_arm(params, task, solver="fast")
    reference = simulate_arm(params, task, solver="reference")
    return params, task, fast, reference


def test_both_solvers_finish_the_trajectory(pair):
    _, task, fast, reference = pair
    assert fast.status == reference.status == "ok"
    assert fast.trajectory.time[-1] == pytest.approx(task.period_s)
    assert np.array_equal(fast.trajectory.time, reference.trajectory.time)


def test_iae_agrees_within_half_a_percent(pair):
    _, _, fast, reference = pair
    assert fast.metrics["iae"] == pytest.approx(reference.metrics["iae"], rel=5e-3)


def test_angle_agrees_within_a_hundredth_of_a_degree_at_every_instant(pair):
    _, _, fast, reference = pair
    diff_deg = np.degrees(np.abs(fast.trajectory.angle - reference.trajectory.angle))
    assert diff_deg.max() < 0.01, f"max angle difference {diff_deg.max():.4f} deg"


def test_recruitment_happens_at_the_same_instant(pair):
    _, _, fast, reference = pair
    assert np.array_equal(fast.trajectory.recruitment, reference.trajectory.recruitment)


@pytest.mark.parametrize("valve", ["orv", "mvs"])
def test_halving_the_substep_changes_iae_by_less_than_0_2_percent(valve):
    params = preset("default", valve_type=valve)
    base = SolverParams()
    coarse = simulate_arm(params, solver_params=base)
    fine = simulate_arm(params, solver_params=SolverParams(substeps=2 * base.substeps))
    assert fine.metrics["iae"] == pytest.approx(coarse.metrics["iae"], rel=2e-3)


@pytest.mark.parametrize("valve", ["orv", "mvs"])
def test_halving_the_substep_tolerance_changes_iae_by_less_than_0_2_percent(valve):
    params = preset("default", valve_type=valve)
    base = SolverParams()
    coarse = simulate_arm(params, solver_params=base)
    fine = simulate_arm(params, solver_params=SolverParams(tolerance=base.tolerance / 2))
    assert fine.metrics["iae"] == pytest.approx(coarse.metrics["iae"], rel=2e-3)


@pytest.mark.parametrize("valve", ["orv", "mvs"])
def test_halving_the_orifice_transition_pressure_changes_iae_by_less_than_1_percent(valve):
    params = preset("default", valve_type=valve)
    halved = preset(
        "default", valve_type=valve,
        **{"valve.transition_pressure_pa": params.valve.transition_pressure_pa / 2},
    )
    a = simulate_arm(params).metrics["iae"]
    b = simulate_arm(halved).metrics["iae"]
    assert b == pytest.approx(a, rel=1e-2)


def test_same_inputs_give_bit_identical_runs():
    params = preset("default", valve_type="orv")
    a = simulate_arm(params).trajectory
    b = simulate_arm(params).trajectory
    assert np.array_equal(a.states, b.states)
    assert np.array_equal(a.quad, b.quad)


def test_reference_path_conserves_fluid_tightly(pair):
    from test_physics import accumulator_balance_error, fluid_balance_error

    params, task, _, reference = pair
    plant = task.apply(params)
    error, throughput = fluid_balance_error(plant, reference)
    assert error < 1e-6 * throughput
    error, pumped = accumulator_balance_error(plant, reference)
    assert error < 1e-6 * pumped


RANDOM_STEPS = 120


@pytest.mark.parametrize("valve", ["orv", "mvs"])
def test_random_actions_angle_within_a_degree_of_the_reference(valve):
    from orv_gym.integrate.fast import FastIntegrator
    from orv_gym.integrate.reference import ReferenceIntegrator
    from orv_gym.model import layout as L

    packed, y0, commands, env_angles = random_direct_episode(valve, 0, RANDOM_STEPS)
    sp = SolverParams()
    runs = {}
    for name, integ in (("fast", FastIntegrator(packed, sp.substeps, sp.tolerance)),
                        ("reference", ReferenceIntegrator(packed))):
        y, quad, angles = y0.copy(), np.zeros(L.N_QUAD), []
        for u in commands:
            assert integ.advance(y, quad, u, sp.control_dt_s) == 0
            angles.append(y[0])
        runs[name] = np.asarray(angles)
    assert np.array_equal(runs["fast"], env_angles)  # the env runs this very integrator
    err_deg = np.degrees(np.abs(runs["fast"] - runs["reference"])).max()
    assert err_deg < 1.0, f"max angle error {err_deg:.3f} deg under random actions"
