"""The default fast-path loop ``method="exact_spool"`` (orv_gym.integrate.exact_spool; ``-v1``'s solver).

Exact spools, substeps ending at port edges, step control on the arm and the
fluid volumes. Checked here: its spool against a tightly integrated one, the
port-edge search, the accuracy bound on a short random-action episode against
the reference path, fluid conservation, determinism, and that the env's
``solver_method`` runs this very integrator. docs/model.md §9 has the
measured numbers (benchmarks/agreement.py, benchmarks/bench_env.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import random_direct_episode

from orv_gym.integrate import exact_spool, fast, spool
from orv_gym.integrate.fast import FastIntegrator
from orv_gym.integrate.reference import ReferenceIntegrator
from orv_gym.model import layout as L
from orv_gym.params import SOLVER_METHODS, ParameterError, SolverParams, preset
from orv_gym.simulation import simulate_arm

METHOD = "exact_spool"
RANDOM_STEPS = 120


def _replay(integ, y0, commands, dt=1e-3):
    y, quad, states, quads = y0.copy(), np.zeros(L.N_QUAD), [], []
    for u in commands:
        assert integ.advance(y, quad, np.ascontiguousarray(u, dtype=float), dt) == 0
        states.append(y.copy())
        quads.append(quad.copy())
    return np.asarray(states), np.asarray(quads)


def test_method_names_agree():
    assert fast.METHODS == SOLVER_METHODS
    assert fast.DEFAULT_METHOD == SolverParams().method == METHOD  # the default of SolverParams, -v1 and FastIntegrator
    with pytest.raises(ParameterError, match="method"):
        SolverParams(method="rk4").validate()
    with pytest.raises(ValueError, match="method"):
        FastIntegrator(L.pack_params(preset("default")), method="rk4")


def test_spool_closed_form_matches_a_tightly_integrated_spool():
    packed = L.pack_params(preset("default", valve_type="orv"))
    x_max = packed[L.P_XMAX]
    tight = np.array([1e-9 * x_max, 1e-9 * x_max * packed[L.P_WV], 1e-9])
    loose = np.array([1e-3 * x_max, 1e-3 * x_max * packed[L.P_WV], 1e-3])
    sw = np.zeros(40)
    exact = np.zeros(3)
    integrated = np.zeros(3)
    worst = 0.0
    for u in (8.0, -3.0, 25.0, 24.0, 0.5, -10.0, 12.0):  # jumps large and small, onto a stop and off it
        spool.spool_exact_advance(exact, u, 1e-3, packed, loose, 1e-3, sw)
        spool.spool_advance(integrated, u, 1e-3, packed, tight, np.array([1e-7]), sw)
        worst = max(worst, abs(exact[0] - integrated[0]) / x_max)
        integrated[:] = exact  # each period from the same start
    # the creep near rest is integrated to 1e-3 of the stroke; the linear pieces are exact
    assert worst < 2e-3


def test_spool_linear_response_is_the_oscillator():
    from orv_gym.model.valves import spool_linear_response

    wv, tau = 2.0 * math.pi * 1800.0, 3e-4
    for dv in (0.5, 1.0, 1.5):
        s, v = spool_linear_response(1e-3, 2.0, 4e-3, wv, dv, tau)
        # against the matrix exponential of A = [[0, 1], [-wv^2, -2 dv wv]] about the equilibrium
        a = np.array([[0.0, 1.0], [-wv * wv, -2.0 * dv * wv]]) * tau
        expm = np.eye(2)
        term = np.eye(2)
        for k in range(1, 60):
            term = term @ a / k
            expm = expm + term
        e = expm @ np.array([1e-3 - 4e-3, 2.0])
        assert s == pytest.approx(4e-3 + e[0], rel=1e-9, abs=1e-12)
        assert v == pytest.approx(e[1], rel=1e-9, abs=1e-9)


def test_next_port_edge():
    w = 1.0
    assert exact_spool.next_port_edge(0.2, 2.3, w, -w, 3 * w) == 1.0
    assert exact_spool.next_port_edge(1.0, 2.3, w, -w, 3 * w) == 2.0  # starting on an edge, the next one
    assert exact_spool.next_port_edge(1.0, -0.5, w, -w, 3 * w) == 0.0
    assert math.isnan(exact_spool.next_port_edge(1.0, 0.5, w, -w, 3 * w))  # down from an edge, short of the next
    assert math.isnan(exact_spool.next_port_edge(0.2, 0.9, w, -w, 3 * w))
    assert math.isnan(exact_spool.next_port_edge(3.5, 5.0, w, -w, 3 * w))  # past the last port: no kink


@pytest.mark.parametrize("valve", ["orv", "mvs"])
def test_random_actions_angle_close_to_the_reference(valve):
    packed, y0, commands, env_angles = random_direct_episode(valve, 0, RANDOM_STEPS, solver_method=METHOD)
    sp = SolverParams(method=METHOD)
    states, _ = _replay(FastIntegrator(packed, sp.substeps, sp.tolerance, method=METHOD), y0, commands)
    assert np.array_equal(states[:, 0], env_angles)  # the env's solver_method runs this very integrator
    reference, _ = _replay(ReferenceIntegrator(packed), y0, commands)
    err_deg = np.degrees(np.abs(states[:, 0] - reference[:, 0])).max()
    # issue 12: an episode's largest error at most 1 deg (measured here: ~0.2 ORV, ~0.01 MVS)
    assert err_deg < 0.5, f"max angle error {err_deg:.3f} deg under random actions"


@pytest.mark.parametrize("valve", ["orv", "mvs"])
def test_fluid_is_conserved_under_random_actions(valve):
    packed, y0, commands, _ = random_direct_episode(valve, 1, RANDOM_STEPS)
    n = int(packed[L.P_N_UNITS])
    states, quads = _replay(FastIntegrator(packed, 4, 1.0, method=METHOD), y0, commands)
    # sum(m) - V_supply + V_vent and V_gas - V_supply + V_pump - V_relief are invariants of the model
    fluid = states[:, 2:2 + n].sum(axis=1) - y0[2:2 + n].sum() - quads[:, L.QD_V_SUPPLY] + quads[:, L.QD_V_VENT]
    i_g = 2 + n + 3 * (1 if valve == "orv" else n)
    gas = (states[:, i_g] - y0[i_g] - quads[:, L.QD_V_SUPPLY] + quads[:, L.QD_V_PUMP]
           - quads[:, L.QD_V_RELIEF])
    throughput = quads[-1, L.QD_V_SUPPLY] + quads[-1, L.QD_V_VENT]
    assert throughput > 0
    assert np.max(np.abs(fluid)) < 1e-12 * throughput + 1e-18
    assert np.max(np.abs(gas)) < 1e-12 * (throughput + quads[-1, L.QD_V_PUMP]) + 1e-18


@pytest.mark.parametrize("valve", ["orv", "mvs"])
def test_smooth_commands_agree_and_conserve(valve):
    from test_physics import FAST_BALANCE_TOLERANCE, fluid_balance_error

    params = preset("default", valve_type=valve)
    result = simulate_arm(params, solver_params=SolverParams(method=METHOD))
    other = simulate_arm(params, solver_params=SolverParams(method="ros2"))  # the -v0 loop (the default is METHOD)
    assert result.status == "ok"
    error, throughput = fluid_balance_error(params, result)
    assert error < FAST_BALANCE_TOLERANCE * throughput
    # each loop's largest angle difference to the reference path on smooth commands is a few thousandths of a
    # degree (benchmarks/agreement.py -> benchmarks/results/agreement.json, "smooth"; docs/performance.md):
    # 0.02 deg between the two leaves room for another CPU and plant
    assert np.degrees(np.abs(result.trajectory.angle - other.trajectory.angle)).max() < 0.02


def test_same_inputs_give_bit_identical_runs():
    packed, y0, commands, _ = random_direct_episode("mvs", 2, 60)
    a = _replay(FastIntegrator(packed, 4, 1.0, method=METHOD), y0, commands)
    b = _replay(FastIntegrator(packed, 4, 1.0, method=METHOD), y0, commands)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
