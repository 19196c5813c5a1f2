"""Physical behaviour of the simulated system: conservation, equilibria, the study's phenomena."""

from __future__ import annotations

import math

import numpy as np
import pytest

from orv_gym.controller import BaselineController
from orv_gym.integrate.fast import FastIntegrator
from orv_gym.model import layout as L
from orv_gym.model.initial import initial_state
from orv_gym.params import ControllerParams, ParameterError, SolverParams, preset
from orv_gym.simulation import ArmTask, BenchTask, simulate_arm, simulate_bench


# every reading of the valves' flow that conserves fluid by construction: the default, the study's eq. 4,
# the series orifices and the gallery (one chamber per valve side, solved inside the right-hand side)
@pytest.fixture(scope="module", params=[("orv", "min"), ("mvs", "min"), ("orv", "max"), ("orv", "series"),
                                        ("orv", "gallery"), ("mvs", "gallery")], ids=lambda p: "-".join(p))
def run(request):
    valve, rule = request.param
    params = preset("default", valve_type=valve, **{"valve.crossflow_rule": rule})
    return params, simulate_arm(params)


def fluid_balance_error(params, result) -> tuple[float, float]:
    """Largest |change of muscle fluid - (supply outflow - vented)| and the fluid throughput (m^3)."""
    tr = result.trajectory
    sl = L.state_slices(params.n_units, params.n_spools)
    muscles = tr.states[:, sl["fluid_volume"]].sum(axis=1)
    ledger = tr.quad[:, L.QD_V_SUPPLY] - tr.quad[:, L.QD_V_VENT]
    throughput = np.abs(np.diff(tr.quad[:, L.QD_V_SUPPLY])).sum() + np.abs(np.diff(tr.quad[:, L.QD_V_VENT])).sum()
    return float(np.max(np.abs((muscles - muscles[0]) - ledger))), float(throughput)


def accumulator_balance_error(params, result) -> tuple[float, float]:
    """Largest |change of gas volume - (supply outflow - pumped + relieved)| and the pumped volume."""
    tr = result.trajectory
    sl = L.state_slices(params.n_units, params.n_spools)
    gas = tr.states[:, sl["gas_volume"]]
    ledger = tr.quad[:, L.QD_V_SUPPLY] - tr.quad[:, L.QD_V_PUMP] + tr.quad[:, L.QD_V_RELIEF]
    return float(np.max(np.abs((gas - gas[0]) - ledger))), float(tr.quad[-1, L.QD_V_PUMP])


# The fast path integrates the volume ledgers with the same Rosenbrock stages
# as the muscle volumes, so its balance holds to rounding; the reference path
# (tests/test_solvers.py) holds it to its tolerance, 1e-6 of the throughput.
FAST_BALANCE_TOLERANCE = 1e-9


def test_fluid_volume_is_conserved(run):
    """Fluid in the muscles changes by what left the supply through the ports minus what was vented."""
    params, result = run
    error, throughput = fluid_balance_error(params, result)
    assert throughput > 1e-6  # fluid really moved (m^3)
    assert error < FAST_BALANCE_TOLERANCE * throughput


def test_accumulator_volume_is_conserved(run):
    params, result = run
    error, pumped = accumulator_balance_error(params, result)
    assert pumped > 1e-6
    assert error < FAST_BALANCE_TOLERANCE * pumped


def test_arm_energy_balance(run):
    """Bundle work = kinetic + potential energy gained + damping losses."""
    params, result = run
    tr = result.trajectory
    arm = params.arm
    inertia = arm.inertia_kgm2
    theta, rate = tr.states[:, 0], tr.states[:, 1]
    kinetic = 0.5 * inertia * rate**2
    potential = arm.gravity_torque_nm * np.sin(theta)  # integral of G cos(theta) d theta
    balance = tr.quad[:, L.QD_WORK] - (kinetic - kinetic[0]) - (potential - potential[0]) - tr.quad[:, L.QD_E_DAMP]
    assert tr.quad[-1, L.QD_WORK] > 1.0  # J
    assert np.max(np.abs(balance)) < 1e-3 * tr.quad[-1, L.QD_WORK]


def test_pressures_stay_physical(run):
    params, result = run
    tr = result.trajectory
    assert np.all(tr.muscle_pressures >= 0.0)
    # a taut muscle stretched by the decelerating arm compresses above the
    # supply (up to ~18 % here) before its valve relieves it; never a runaway
    assert np.all(tr.muscle_pressures <= 1.3 * params.power.precharge_pressure_pa)


@pytest.mark.parametrize("valve", ["orv", "mvs"])
def test_a_held_arm_stays_put(valve):
    """At the initial state with the controlled port closed, nothing moves."""
    params = preset("default", valve_type=valve)
    y, _ = initial_state(params, math.radians(-20.0))
    y0 = y.copy()
    quad = np.zeros(L.N_QUAD)
    u = np.zeros(params.n_spools)
    if valve == "mvs":
        u[1:] = -10.0
    integ = FastIntegrator(L.pack_params(params))
    for _ in range(500):
        assert integ.advance(y, quad, u, 1e-3) == 0
    assert abs(y[0] - y0[0]) < 1e-9
    assert abs(y[1]) < 1e-8


def test_dwell_is_visible_after_recruitment_in_the_mvs():
    """Muscle 2 takes flow with no pressure (de-slacking) for a while after it is recruited."""
    params = preset("default", valve_type="mvs")
    tr = simulate_arm(params).trajectory
    i_rec = int(np.argmax(tr.recruitment >= 2))
    assert i_rec > 0
    sl = L.state_slices(params.n_units, params.n_spools)
    fluid2 = tr.states[:, sl["fluid_volume"]][:, 1]
    dwell = 0
    for i in range(i_rec, len(tr.time)):
        if tr.muscle_pressures[i, 1] > 1e3:
            break
        dwell += 1
    assert dwell >= 10  # control steps of 1 ms
    assert fluid2[i_rec + dwell - 1] > fluid2[i_rec] * (1 + 1e-3)  # it took fluid meanwhile


def test_orv_crossflow_drops_muscle_1_pressure_when_port_2_opens():
    params = preset("default", valve_type="orv")
    tr = simulate_arm(params).trajectory
    w = params.valve.rated_stroke_m
    i_open = int(np.argmax(tr.spool[:, 0] > 2 * w))
    assert i_open > 0
    drop = tr.muscle_pressures[i_open - 1, 0] - tr.muscle_pressures[i_open:i_open + 20, 0].min()
    none = preset("default", valve_type="orv", **{"valve.crossflow_rule": "none"})
    tr_none = simulate_arm(none).trajectory
    i_open = int(np.argmax(tr_none.spool[:, 0] > 2 * w))
    drop_none = tr_none.muscle_pressures[i_open - 1, 0] - tr_none.muscle_pressures[i_open:i_open + 20, 0].min()
    assert drop > 5e3  # Pa
    assert drop > drop_none + 3e3


def test_recruitment_near_the_reported_angle():
    """The calibrated default recruits muscle 2 at about -13 deg (the study's report)."""
    for valve in ("orv", "mvs"):
        angles = simulate_arm(preset("default", valve_type=valve)).metrics["recruit_angles_deg"]
        assert len(angles) == 1
        assert -14.0 < angles[0] < -12.0


@pytest.mark.parametrize("valve", ["orv", "mvs"])
def test_three_units_recruit_in_order(valve):
    params = preset("default", valve_type=valve, n_units=3)
    result = simulate_arm(params, ArmTask(rise_deg=45.0, tip_mass_kg=2.2))
    assert result.status == "ok"
    rec = result.trajectory.recruitment
    assert np.all(np.diff(rec[: int(np.argmax(rec))]) >= 0)
    assert rec.max() >= 2


@pytest.mark.parametrize("valve", ["orv", "mvs"])
def test_priming_starts_before_recruitment_and_feeds_unit_2(valve):
    """With k_th < 1, unit 2 primes before it is recruited and has de-slacked further by then."""
    params = preset("default", valve_type=valve)
    sl = L.state_slices(params.n_units, params.n_spools)
    volume_at_recruitment = {}
    for kth in (1.0, 0.95):
        tr = simulate_arm(params, controller=ControllerParams(kth=kth)).trajectory
        i_rec = int(np.argmax(tr.recruitment >= 2))
        if kth < 1.0:
            i_prime = int(np.argmax(tr.priming > 0))
            assert 0 < i_prime < i_rec
        else:
            assert not np.any(tr.priming)
        volume_at_recruitment[kth] = tr.states[i_rec, sl["fluid_volume"]][1]
    assert volume_at_recruitment[0.95] > volume_at_recruitment[1.0] * 1.05


def test_mvs_priming_shrinks_the_dip():
    params = preset("default", valve_type="mvs")
    plain = simulate_arm(params).metrics
    primed = simulate_arm(params, controller=ControllerParams(kth=0.95)).metrics
    assert primed["dip_deg"] < 0.5 * plain["dip_deg"]
    assert primed["iae"] < plain["iae"]


def test_quadratures_start_at_zero_and_the_metrics_are_sane(run):
    _, result = run
    m = result.metrics
    assert result.trajectory.quad[0].tolist() == [0.0] * L.N_QUAD
    assert 0.0 < m["efficiency"] < 1.0
    assert m["iae"] > 0.0
    assert m["dip_deg"] is not None and m["dip_deg"] > 0.0


def test_bench_pressurizes_in_sequence_with_crossflow_dip():
    params = preset("bench")
    result = simulate_bench(params, BenchTask(hold_s=0.5))
    assert result.status == "ok"
    tr = result.trajectory
    p1, p2, ps = tr.muscle_pressures[:, 0], tr.muscle_pressures[:, 1], tr.supply_pressure
    first = [int(np.argmax(p > 0.5 * p[-1])) for p in (p1, p2)]
    assert 0 < first[0] < first[1]
    # the source droops while muscle 1 fills
    assert ps[: first[0] + 200].min() < ps[0] - 2e3
    # port 2 opens at s = 2w: muscle 1 (and the source) dip below their value just before
    w = params.valve.rated_stroke_m
    i_open = int(np.argmax(tr.spool[:, 0] > 2 * w))
    assert p1[i_open:i_open + 500].min() < p1[i_open - 1] - 2e3
    assert ps[i_open:i_open + 500].min() < ps[i_open - 1] - 2e3
    # both converge to the supply pressure: the bench source is regulated at 207 kPa (the study's bench, the
    # model spec's section 8 and docs/model.md section 6; preset('bench').power.precharge_pressure_pa)
    assert p1[-1] == pytest.approx(207e3, rel=5e-3)
    assert p2[-1] == pytest.approx(207e3, rel=5e-3)


def test_operating_range_outside_the_muscle_window_is_refused():
    with pytest.raises(ParameterError, match="window"):
        simulate_arm(preset("default"), ArmTask(rise_deg=80.0))


def test_a_load_the_muscles_cannot_hold_is_refused():
    with pytest.raises(ParameterError, match="cannot hold"):
        simulate_arm(preset("default"), ArmTask(rise_deg=20.0, tip_mass_kg=20.0))


def test_the_baseline_refuses_the_bench_plant():
    with pytest.raises(ValueError, match="arm plant"):
        BaselineController(preset("bench"), ControllerParams(), 1e-3, 0.0, 0.1, 0.5)


def test_bad_solver_settings_are_refused():
    with pytest.raises(ParameterError, match="substeps"):
        simulate_arm(preset("default"), solver_params=SolverParams(substeps=0))
    with pytest.raises(ParameterError, match="unknown solver"):
        simulate_arm(preset("default"), solver="euler")


def test_energy_input_is_the_supply_pressure_times_the_swept_muscle_volume(run):
    """The study's E_in (eq. 34) = integral of P_s d(sum of geometric muscle volumes): between the lowest and the
    highest supply pressure of the run times the volume swept. So with a near-constant supply, E_in depends on
    where the muscles end, not on how they got there (docs/model.md section 8: why the efficiency order of two
    valves is a second-order effect)."""
    params, result = run
    tr = result.trajectory
    sl = L.state_slices(params.n_units, params.n_spools)
    mu = params.muscle
    from orv_gym.model.muscle import volume

    def geometric(i):
        xb = params.arm.bundle_offset_m + params.arm.lever_m * tr.states[i, 0]
        vb = volume(xb, mu.rest_length_m, mu.rest_radius_m, mu.a, mu.b)
        return np.minimum(tr.states[i, sl["fluid_volume"]], vb).sum()

    swept = geometric(len(tr.time) - 1) - geometric(0)
    e_in = tr.quad[-1, L.QD_E_IN]
    assert swept > 1e-6  # m^3
    lo, hi = tr.supply_pressure.min(), tr.supply_pressure.max()
    # the geometric volumes rise almost monotonically on a rise; allow the part that came back (re-slack, overshoot)
    back = 0.02 * swept
    assert lo * (swept - back) <= e_in <= hi * (swept + back)


def test_the_gallery_orv_tends_to_the_mvs_as_its_supply_port_grows():
    """One chamber per valve side: with a huge inlet the gallery sits at the supply pressure, and the ORV's ports
    are independent orifices, as with no cross-flow at all."""
    none = simulate_arm(preset("default", valve_type="orv", **{"valve.crossflow_rule": "none"})).metrics["iae"]
    big = simulate_arm(preset("default", valve_type="orv", **{"valve.crossflow_rule": "gallery",
                                                                "valve.gallery_port_widths": 100.0})).metrics["iae"]
    small = simulate_arm(preset("default", valve_type="orv", **{"valve.crossflow_rule": "gallery",
                                                                  "valve.gallery_port_widths": 1.0})).metrics["iae"]
    assert big == pytest.approx(none, rel=0.01)
    assert small > 1.2 * none  # a narrow inlet starves muscle 1 while port 2 fills
