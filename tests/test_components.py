"""Unit tests of each model component against its equation (docs: /work/shared/model-spec.md).

Sections, in spec order:

1. muscle (spec 2): Tondu-Lopez volume / active area, pressure law, free contraction;
2. orifice law with the laminar transition (spec 3.1);
3. ORV port openings (spec 3.4);
4. MVS openings (spec 3.3);
5. cross-flow between ORV ports, seen through the assembled right-hand side;
6. the analytic Jacobian of :func:`orv_gym.model.system.evaluate` against finite differences;
7. power unit: gas law, slope, equilibrium of the initial state (spec 5);
8. parameter validation (including a hypothesis property test).

Every expected value is computed here from the spec's formula, never by calling
the function under test a second time.

Longer than 600 lines on purpose: one section per component in the spec's
order, so a reader checks the model against the spec in one file.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import bundle_volume
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orv_gym.model import layout as L
from orv_gym.model.initial import initial_state
from orv_gym.model.muscle import (
    active_area,
    active_area_slope,
    fluid_volume_at_pressure,
    free_contraction,
    pressure,
    volume,
)
from orv_gym.model.power_unit import supply_pressure, supply_pressure_slope
from orv_gym.model.system import evaluate, make_buffers, muscle_pressures
from orv_gym.model.valves import mvs_openings, orifice_g, orifice_g_slope, orv_port_openings
from orv_gym.params import MuscleParams, ParameterError, SystemParams, preset

# ---------------------------------------------------------------------------
# shared helpers


def muscle_args(mu: MuscleParams | None = None) -> tuple[float, float, float, float]:
    mu = MuscleParams() if mu is None else mu
    return mu.rest_length_m, mu.rest_radius_m, mu.a, mu.b


def valid_contractions(mu: MuscleParams, margin: float = 0.02, count: int = 9) -> np.ndarray:
    """Contractions (m) spread over the ideal model's window, ``margin`` (strain) from its ends."""
    eps = np.linspace(mu.min_contraction_strain + margin, mu.max_contraction_strain - margin, count)
    return eps * mu.rest_length_m


def central_difference(f, x: float, h: float) -> float:
    return (f(x + h) - f(x - h)) / (2.0 * h)


def gas_volume_for(params: SystemParams, supply_pa: float) -> float:
    """Gas volume that gives supply pressure ``supply_pa`` (inverse of the spec's gas law)."""
    pw = params.power
    if pw.gas_law == "absolute":
        return (pw.precharge_pressure_pa + pw.atmospheric_pressure_pa) * pw.initial_gas_volume_m3 / (
            supply_pa + pw.atmospheric_pressure_pa
        )
    return pw.precharge_pressure_pa * pw.initial_gas_volume_m3 / supply_pa


def build_state(
    params: SystemParams,
    angle: float,
    pressures,
    spools,
    *,
    rate: float = 0.0,
    spool_velocities=None,
    hysteresis=None,
    supply_pa: float | None = None,
    pump_scale: tuple[float, float] = (1.0, 1.0),
    spool_mode: int = L.SPOOL_DYNAMIC,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """(y, packed params, slices) with the given muscle pressures and spool states set by hand.

    A pressure given as ``("slack", f)`` makes that muscle slack with fluid volume f * V(x_b).
    ``pump_scale`` multiplies the initial (steady) pump speed and motor current.
    """
    p = L.pack_params(params, spool_mode)
    y, _ = initial_state(params, angle)
    sl = L.state_slices(params.n_units, params.n_spools)
    y[0] = angle
    y[1] = rate
    vb, _ = bundle_volume(params, angle)
    m = []
    for pr in pressures:
        if isinstance(pr, tuple):
            m.append(pr[1] * vb)
        else:
            m.append(vb * math.exp(pr / params.muscle.bulk_modulus_pa))
    y[sl["fluid_volume"]] = m
    y[sl["spool"]] = spools
    y[sl["spool_velocity"]] = 0.0 if spool_velocities is None else spool_velocities
    y[sl["hysteresis"]] = 0.0 if hysteresis is None else hysteresis
    if supply_pa is not None:
        y[sl["gas_volume"]] = gas_volume_for(params, supply_pa)
    y[sl["pump_speed"]] *= pump_scale[0]
    y[sl["motor_current"]] *= pump_scale[1]
    return y, p, sl


def rates(y: np.ndarray, p: np.ndarray, u, want_jac: bool = False):
    """(dy, jac, status) from evaluate with fresh buffers (lookahead 0)."""
    n = int(p[L.P_N_UNITS])
    ns = 1 if int(p[L.P_VALVE_TYPE]) == L.VALVE_ORV else n
    dy, quad, jac, work = make_buffers(n, ns)
    status = evaluate(y, np.asarray(u, dtype=float), p, dy, quad, jac, want_jac, 0.0, work)
    return dy, jac, status


def muscle_flows(y, p, u) -> np.ndarray:
    n = int(p[L.P_N_UNITS])
    dy, _, status = rates(y, p, u)
    assert status == 0
    return dy[2 : 2 + n].copy()


# ---------------------------------------------------------------------------
# 1. muscle


@pytest.mark.parametrize("function, derivative", [(volume, active_area), (active_area, active_area_slope)],
                         ids=["active_area_is_dv_dx", "active_area_slope_is_da_dx"])
def test_muscle_derivatives_match_finite_differences(function, derivative):
    mu = MuscleParams()
    args = muscle_args(mu)
    h = 1e-6 * mu.rest_length_m
    for x in valid_contractions(mu):
        fd = central_difference(lambda z: function(z, *args), x, h)
        assert derivative(x, *args) == pytest.approx(fd, rel=1e-6)


def test_active_area_matches_tondu_formula():
    mu = MuscleParams()
    l0, r0, a, b = muscle_args(mu)
    alpha0 = mu.rest_braid_angle_rad
    assert a == pytest.approx(3.0 / math.tan(alpha0) ** 2, rel=1e-14)
    assert b == pytest.approx(1.0 / math.sin(alpha0) ** 2, rel=1e-14)
    for x in valid_contractions(mu):
        z = 1.0 - x / l0
        assert active_area(x, l0, r0, a, b) == pytest.approx(math.pi * r0**2 * (a * z * z - b), rel=1e-12)
        assert volume(x, l0, r0, a, b) == pytest.approx(
            math.pi * r0**2 * l0 * (b * z - a / 3.0 * z**3), rel=1e-12
        )


def test_window_ends_volume_and_area_vanish():
    mu = MuscleParams()
    args = muscle_args(mu)
    l0 = mu.rest_length_m
    v_rest = volume(0.0, *args)
    a_rest = active_area(0.0, *args)
    # braid straight, (1 - eps) cos(alpha0) = 1: V = 0 (about eps = -0.151 for Table 1: the figure the model
    # spec's section 2 and docs/model.md section 2 give, worked out from Table 1's muscle)
    assert mu.min_contraction_strain == pytest.approx(-0.151, abs=5e-4)
    assert abs(volume(mu.min_contraction_strain * l0, *args)) <= 1e-12 * v_rest
    # eps_max = 1 - sqrt(b/a): A_eff = 0 (about 0.336 for Table 1; the same two sources)
    assert mu.max_contraction_strain == pytest.approx(0.336, abs=5e-4)
    assert abs(active_area(mu.max_contraction_strain * l0, *args)) <= 1e-12 * a_rest
    # inside the window both are positive
    for x in valid_contractions(mu, margin=1e-3):
        assert volume(x, *args) > 0.0
        assert active_area(x, *args) > 0.0


def test_pressure_and_fluid_volume_round_trip():
    K = MuscleParams().bulk_modulus_pa
    vgeo = 2.3e-5
    for p_pa in (1.0, 1e3, 1e5, 5e5, 7.6e5, 2e6):
        m = fluid_volume_at_pressure(p_pa, vgeo, K)
        assert m == pytest.approx(vgeo * math.exp(p_pa / K), rel=1e-14)
        # m/V is stored near 1, so the pressure resolution is about K * 1e-16 (~2e-7 Pa)
        assert pressure(m, vgeo, K) == pytest.approx(p_pa, rel=1e-9, abs=1e-15 * K)
    # taut: K ln(m / V)
    assert pressure(1.001 * vgeo, vgeo, K) == pytest.approx(K * math.log(1.001), rel=1e-12)


def test_slack_muscle_has_zero_pressure():
    K = MuscleParams().bulk_modulus_pa
    vgeo = 2.3e-5
    for frac in (0.2, 0.9, 0.999999, 1.0):
        assert pressure(frac * vgeo, vgeo, K) == 0.0


def test_free_contraction_inverts_volume():
    mu = MuscleParams()
    args = muscle_args(mu)
    for x in valid_contractions(mu, margin=1e-3, count=15):
        m = volume(x, *args)
        xf = free_contraction(m, *args)
        assert xf == pytest.approx(x, abs=1e-12 * mu.rest_length_m)
        assert volume(xf, *args) == pytest.approx(m, rel=1e-9)


# ---------------------------------------------------------------------------
# 2. orifice law

DP_TRS = (1.0e3, 50.0, 2.0e4)


@pytest.mark.parametrize("dp_tr", DP_TRS)
def test_orifice_continuous_in_value_and_slope_at_transition(dp_tr):
    slope_sqrt = 0.5 / math.sqrt(dp_tr)  # d/d(dp) sqrt(dp) at dp_tr
    h = 1e-5 * dp_tr
    for sign in (1.0, -1.0):
        edge = sign * dp_tr
        inside = sign * math.nextafter(dp_tr, 0.0)  # laminar branch
        outside = sign * math.nextafter(dp_tr, math.inf)  # square-root branch
        # value: both sides agree with sgn * sqrt(dp_tr)
        for dp in (inside, edge, outside):
            assert orifice_g(dp, dp_tr) == pytest.approx(sign * math.sqrt(dp_tr), rel=1e-12)
        # slope: the analytic slope from both sides ...
        assert orifice_g_slope(inside, dp_tr) == pytest.approx(slope_sqrt, rel=1e-9)
        assert orifice_g_slope(outside, dp_tr) == pytest.approx(slope_sqrt, rel=1e-9)
        # ... and one-sided difference quotients of the value from both sides
        left = (orifice_g(edge, dp_tr) - orifice_g(edge - h, dp_tr)) / h
        right = (orifice_g(edge + h, dp_tr) - orifice_g(edge, dp_tr)) / h
        assert left == pytest.approx(slope_sqrt, rel=1e-4)
        assert right == pytest.approx(slope_sqrt, rel=1e-4)


@pytest.mark.parametrize("dp_tr", DP_TRS)
def test_orifice_is_odd(dp_tr):
    for dp in np.concatenate([np.linspace(0.0, 3.0 * dp_tr, 301), np.geomspace(1e-3, 1e7, 50)]):
        assert orifice_g(-dp, dp_tr) == -orifice_g(dp, dp_tr)
        assert orifice_g_slope(-dp, dp_tr) == orifice_g_slope(dp, dp_tr)


@pytest.mark.parametrize("dp_tr", DP_TRS)
def test_orifice_is_monotone_increasing(dp_tr):
    grid = np.unique(
        np.concatenate(
            [
                np.linspace(-3.0 * dp_tr, 3.0 * dp_tr, 20001),  # dense over the laminar region
                np.geomspace(dp_tr / 10.0, 1e7, 2000),
                -np.geomspace(dp_tr / 10.0, 1e7, 2000),
            ]
        )
    )
    values = np.array([orifice_g(dp, dp_tr) for dp in grid])
    assert np.all(np.diff(values) > 0.0)
    slopes = np.array([orifice_g_slope(dp, dp_tr) for dp in grid])
    assert np.all(slopes > 0.0)


@pytest.mark.parametrize("dp_tr", DP_TRS)
def test_orifice_is_square_root_law_above_transition(dp_tr):
    for dp in np.geomspace(dp_tr, 1e7, 60):
        assert orifice_g(dp, dp_tr) == pytest.approx(math.sqrt(dp), rel=1e-14)
        assert orifice_g(-dp, dp_tr) == pytest.approx(-math.sqrt(dp), rel=1e-14)
        assert orifice_g_slope(dp, dp_tr) == pytest.approx(0.5 / math.sqrt(dp), rel=1e-14)
    # below the transition the law is regularized: finite slope at 0, |g| <= sqrt|dp| blended
    assert orifice_g(0.0, dp_tr) == 0.0
    assert math.isfinite(orifice_g_slope(0.0, dp_tr))


@pytest.mark.parametrize("dp_tr", DP_TRS)
def test_orifice_slope_matches_finite_difference(dp_tr):
    points = np.concatenate(
        [np.linspace(-0.97, 0.97, 41) * dp_tr, np.geomspace(1.03 * dp_tr, 1e7, 30)]
    )
    points = np.concatenate([points, -points])
    for dp in points:
        h = 1e-6 * max(abs(dp), dp_tr)
        fd = central_difference(lambda z: orifice_g(z, dp_tr), dp, h)
        assert orifice_g_slope(dp, dp_tr) == pytest.approx(fd, rel=1e-6)


# ---------------------------------------------------------------------------
# 3. ORV port openings

W = 10.82e-3  # default port width = rated stroke


def orv_sweep(n: int, count: int = 4001) -> np.ndarray:
    return np.linspace(-W, (2 * n - 1) * W, count)


def clip(z: float, lo: float, hi: float) -> float:
    return min(max(z, lo), hi)


@pytest.mark.parametrize("n", [2, 3])
def test_orv_openings_match_spec_formula(n):
    for s in orv_sweep(n):
        for k in range(n):  # 0-based; spec port k+1 starts at a = 2 k w
            start = 2.0 * k * W
            sup, _, ven, _ = orv_port_openings(s, k, W)
            assert sup == pytest.approx(clip(s - start, 0.0, W), abs=1e-15)
            assert ven == pytest.approx(clip(start - s, 0.0, W), abs=1e-15)


@pytest.mark.parametrize("n", [2, 3])
def test_orv_all_ports_vent_fully_at_lower_end(n):
    for k in range(n):
        sup, _, ven, _ = orv_port_openings(-W, k, W)
        assert sup == 0.0
        assert ven == pytest.approx(W, rel=1e-15)


@pytest.mark.parametrize("n", [2, 3])
def test_orv_all_ports_fully_open_to_supply_at_upper_end(n):
    for k in range(n):
        sup, _, ven, _ = orv_port_openings((2 * n - 1) * W, k, W)
        assert sup == pytest.approx(W, rel=1e-12)
        assert ven == 0.0


@pytest.mark.parametrize("n", [2, 3])
def test_orv_ports_open_to_supply_in_order(n):
    grid = orv_sweep(n)
    first_open = []
    for k in range(n):
        start = 2.0 * k * W  # spec: 2 (k-1) w for 1-based k
        delta = 1e-4 * W
        assert orv_port_openings(start - delta, k, W)[0] == 0.0
        assert orv_port_openings(start, k, W)[0] == 0.0
        assert orv_port_openings(start + delta, k, W)[0] == pytest.approx(delta, rel=1e-9)
        sup = np.array([orv_port_openings(s, k, W)[0] for s in grid])
        assert np.all(sup[grid <= start] == 0.0)
        assert np.all(sup[grid > start + 1e-12] > 0.0)
        assert np.all(np.diff(sup) >= 0.0)  # supply opening never shrinks as the spool advances
        first_open.append(int(np.argmax(sup > 0.0)))
    assert first_open == sorted(first_open) and len(set(first_open)) == n


@pytest.mark.parametrize("n", [2, 3])
def test_orv_port_never_open_to_supply_and_reservoir(n):
    for s in orv_sweep(n, 8001):
        for k in range(n):
            sup, _, ven, _ = orv_port_openings(s, k, W)
            assert sup == 0.0 or ven == 0.0
            assert 0.0 <= sup <= W and 0.0 <= ven <= W


@pytest.mark.parametrize("n", [2, 3])
def test_orv_opening_derivatives_match_finite_difference(n):
    h = 1e-7 * W
    for s in orv_sweep(n, 1001):
        if abs(s / W - round(s / W)) < 1e-3:  # edges (multiples of w) are kinks
            continue
        for k in range(n):
            sup, dsup, ven, dven = orv_port_openings(s, k, W)
            fd_sup = central_difference(lambda z, k=k: orv_port_openings(z, k, W)[0], s, h)
            fd_ven = central_difference(lambda z, k=k: orv_port_openings(z, k, W)[2], s, h)
            assert dsup == pytest.approx(fd_sup, abs=1e-6)
            assert dven == pytest.approx(fd_ven, abs=1e-6)


# ---------------------------------------------------------------------------
# 4. MVS openings


def test_mvs_openings_match_spec_formula_and_derivatives():
    h = 1e-7 * W
    for s in np.linspace(-1.2 * W, 1.2 * W, 2401):
        sup, dsup, ven, dven = mvs_openings(s, W)
        assert sup == pytest.approx(clip(s, 0.0, W), abs=1e-15)
        assert ven == pytest.approx(clip(-s, 0.0, W), abs=1e-15)
        assert sup == 0.0 or ven == 0.0
        if min(abs(s), abs(abs(s) - W)) < 1e-3 * W:
            continue
        assert dsup == pytest.approx(central_difference(lambda z: mvs_openings(z, W)[0], s, h), abs=1e-6)
        assert dven == pytest.approx(central_difference(lambda z: mvs_openings(z, W)[2], s, h), abs=1e-6)


# ---------------------------------------------------------------------------
# 5. cross-flow through the assembled right-hand side

ANGLE = math.radians(-20.0)
P_HIGH, P_LOW = 500e3, 100e3


def orv_flows(rule: str, spool: float, pressures=(P_HIGH, P_LOW)) -> tuple[np.ndarray, SystemParams]:
    params = preset("default", valve_type="orv", **{"valve.crossflow_rule": rule})
    y, p, _ = build_state(params, ANGLE, pressures, [spool])
    return muscle_flows(y, p, [0.0]), params


def test_crossflow_between_ports_open_to_supply_follows_spec():
    w = preset("default").valve.rated_stroke_m
    frac = 0.4
    spool = 2.0 * w + frac * w  # port 1 fully open to supply, port 2 open by 0.4 w
    q_none, params = orv_flows("none", spool)
    q_max, _ = orv_flows("max", spool)
    q_min, _ = orv_flows("min", spool)
    cv = params.valve.flow_coefficient
    ps = params.power.precharge_pressure_pa  # gas at V_si
    assert params.valve.transition_pressure_pa < min(ps - P_HIGH, P_HIGH - P_LOW)  # pure sqrt law
    # without cross-flow: the plain orifice flows from the supply
    assert q_none[0] == pytest.approx(cv * w * math.sqrt(ps - P_HIGH), rel=1e-9)
    assert q_none[1] == pytest.approx(cv * frac * w * math.sqrt(ps - P_LOW), rel=1e-9)
    # cross-flow Q_cf,12 = c_v * max/min(open_1, open_2) * sgn(P1 - P2) sqrt|P1 - P2|
    root = math.sqrt(P_HIGH - P_LOW)
    for q_rule, opening in ((q_max, w), (q_min, frac * w)):
        qcf = cv * opening * root
        assert q_none[0] - q_rule[0] == pytest.approx(qcf, rel=1e-9)
        assert q_rule[1] - q_none[1] == pytest.approx(qcf, rel=1e-9)
    # muscle 1 feeds muscle 2: with "max" muscle 1 even loses fluid at 500 kPa vs 100 kPa
    assert q_max[0] < q_min[0] < q_none[0]
    assert q_max[1] > q_min[1] > q_none[1]


def test_series_crossflow_is_two_orifices_in_series():
    """Series rule: Q_cf = c_v * x1 x2 / sqrt(x1^2 + x2^2) * sqrt(P1 - P2), the flow of the two openings in series."""
    w = preset("default").valve.rated_stroke_m
    frac = 0.4
    spool = 2.0 * w + frac * w
    q_none, params = orv_flows("none", spool)
    q_series, _ = orv_flows("series", spool)
    cv = params.valve.flow_coefficient
    x1, x2 = w, frac * w
    qcf = cv * x1 * x2 / math.sqrt(x1 * x1 + x2 * x2) * math.sqrt(P_HIGH - P_LOW)
    assert q_none[0] - q_series[0] == pytest.approx(qcf, rel=1e-9)
    assert q_series[1] - q_none[1] == pytest.approx(qcf, rel=1e-9)


def test_gallery_flows_balance_at_the_chamber_pressure():
    """Gallery rule: one supply chamber at P_c fed through c_v * w_in; every open port takes c_v S_k g(P_c - P_k),
    and P_c is where the inflow equals the outflows. Checked by solving the balance here by bisection."""
    w = preset("default").valve.rated_stroke_m
    frac = 0.4
    spool = 2.0 * w + frac * w
    q, params = orv_flows("gallery", spool)
    cv = params.valve.flow_coefficient
    ps = params.power.precharge_pressure_pa
    c_in = cv * w * params.valve.gallery_port_widths
    openings = (w, frac * w)
    pressures = (P_HIGH, P_LOW)

    def balance(pc):
        return c_in * math.sqrt(ps - pc) - sum(cv * x * math.copysign(math.sqrt(abs(pc - p)), pc - p)
                                               for x, p in zip(openings, pressures))

    lo, hi = P_LOW, ps
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if balance(mid) > 0 else (lo, mid)
    pc = 0.5 * (lo + hi)
    assert P_HIGH < pc < ps  # the chamber sits below the supply while two ports draw from it
    for i, (x, p) in enumerate(zip(openings, pressures)):
        assert q[i] == pytest.approx(cv * x * math.sqrt(pc - p), rel=1e-6)
    assert q.sum() == pytest.approx(c_in * math.sqrt(ps - pc), rel=1e-6)


def test_gallery_pressure_solves_the_chamber_balance():
    from orv_gym.model.valves import gallery_pressure

    dp_tr = 1e3
    conductances = np.array([2e-7, 5e-8, 0.0])
    pressures = np.array([600e3, 0.0, 900e3])  # the third port is closed: it must not bound the root
    pc = gallery_pressure(1e-7, 760e3, conductances, pressures, 3, dp_tr)
    residual = 1e-7 * orifice_g(760e3 - pc, dp_tr) - sum(
        c * orifice_g(pc - p, dp_tr) for c, p in zip(conductances, pressures))
    assert 0.0 < pc < 760e3
    assert abs(residual) < 1e-9 * 1e-7 * math.sqrt(760e3)
    assert gallery_pressure(1e-7, 760e3, np.zeros(3), pressures, 3, dp_tr) == 760e3  # nothing open: supply


def test_no_crossflow_when_port_2_is_closed_to_supply():
    w = preset("default").valve.rated_stroke_m
    for spool in (1.2 * w, 1.5 * w, 1.9 * w):  # port 1 on supply, port 2 on the reservoir
        q_none, params = orv_flows("none", spool)
        q_max, _ = orv_flows("max", spool)
        q_min, _ = orv_flows("min", spool)
        np.testing.assert_array_equal(q_max, q_none)
        np.testing.assert_array_equal(q_min, q_none)
        # and those flows are port 1 filling, port 2 venting through (2w - s)
        cv = params.valve.flow_coefficient
        ps = params.power.precharge_pressure_pa
        assert q_none[0] == pytest.approx(cv * w * math.sqrt(ps - P_HIGH), rel=1e-9)
        assert q_none[1] == pytest.approx(-cv * (2.0 * w - spool) * math.sqrt(P_LOW), rel=1e-9)


def test_crossflow_between_ports_open_to_reservoir():
    w = preset("default").valve.rated_stroke_m
    frac = 0.6
    spool = -frac * w  # port 1 vents through 0.6 w, port 2 through w
    q_none, params = orv_flows("none", spool)
    q_max, _ = orv_flows("max", spool)
    q_min, _ = orv_flows("min", spool)
    cv = params.valve.flow_coefficient
    assert q_none[0] == pytest.approx(-cv * frac * w * math.sqrt(P_HIGH), rel=1e-9)
    assert q_none[1] == pytest.approx(-cv * w * math.sqrt(P_LOW), rel=1e-9)
    root = math.sqrt(P_HIGH - P_LOW)
    for q_rule, opening in ((q_max, w), (q_min, frac * w)):
        qcf = cv * opening * root
        assert q_none[0] - q_rule[0] == pytest.approx(qcf, rel=1e-9)
        assert q_rule[1] - q_none[1] == pytest.approx(qcf, rel=1e-9)


def test_crossflow_uses_laminar_blend_below_transition():
    """With |P1 - P2| below dp_tr the cross-flow follows the regularized law, not sqrt."""
    w = preset("default").valve.rated_stroke_m
    spool = 2.5 * w
    dp_tr = preset("default").valve.transition_pressure_pa
    pressures = (P_LOW + 0.3 * dp_tr, P_LOW)
    q_none, params = orv_flows("none", spool, pressures)
    q_max, _ = orv_flows("max", spool, pressures)
    cv = params.valve.flow_coefficient
    r = 0.3
    laminar = 0.25 * math.sqrt(dp_tr) * r * (5.0 - r * r)  # the documented odd cubic
    # dP is reconstructed from K ln(m/V), so allow a little roundoff in the pressure difference
    assert q_none[0] - q_max[0] == pytest.approx(cv * w * laminar, rel=1e-5)
    assert cv * w * laminar != pytest.approx(cv * w * math.sqrt(0.3 * dp_tr), rel=1e-2)


def test_mvs_has_no_coupling_between_muscles():
    params = preset("default", valve_type="mvs")
    w = params.valve.rated_stroke_m
    u = [0.0, 0.0]
    for spools in ([0.5 * w, 0.5 * w], [-0.5 * w, -0.7 * w], [w, 0.2 * w]):
        y_a, p, _ = build_state(params, ANGLE, (P_HIGH, P_LOW), spools)
        y_b, _, _ = build_state(params, ANGLE, (P_HIGH, 400e3), spools)
        q_a = muscle_flows(y_a, p, u)
        q_b = muscle_flows(y_b, p, u)
        assert q_a[0] == q_b[0]
        assert q_a[1] != q_b[1]  # the change of muscle 2 is seen by muscle 2 itself
        _, jac, _ = rates(y_a, p, u, want_jac=True)
        assert jac[2, 3] == 0.0 and jac[3, 2] == 0.0


# ---------------------------------------------------------------------------
# 6. analytic Jacobian vs finite differences


def fd_steps_and_scales(y: np.ndarray, params: SystemParams, sl: dict) -> tuple[np.ndarray, np.ndarray]:
    """Per-column FD steps and state scales.

    Steps: a muscle pressure moves by about K * 1e-9 (~2 Pa), small enough for the
    laminar cubic and large enough for roundoff. Scales: the change of each state
    that matters hydraulically -- for fluid volumes and the angle the change that
    moves a muscle pressure by the supply pressure, for the gas volume the volume
    itself, for the spool its port width and the velocity w * w_v.
    """
    n, ns = params.n_units, params.n_spools
    w = params.valve.rated_stroke_m
    vb, ab = bundle_volume(params, float(y[0]))
    lever = params.arm.lever_m
    supply = muscle_pressures(y, L.pack_params(params), np.zeros(n))
    fill = supply / params.muscle.bulk_modulus_pa  # relative volume change that pressurizes to P_s
    steps = np.empty_like(y)
    scales = np.empty_like(y)
    steps[0] = 1e-9 * vb / (ab * lever)  # V(x_b) moves by a relative 1e-9
    scales[0] = fill * vb / (ab * lever)
    steps[1] = 1e-6 * max(abs(y[1]), 0.1)
    scales[1] = max(abs(y[1]), 0.1)
    fv = sl["fluid_volume"]
    steps[fv] = 1e-9 * y[fv]
    scales[fv] = fill * vb
    spool_speed = w * params.valve.natural_frequency_rad_s
    for key, scale in (("spool", w), ("spool_velocity", spool_speed), ("hysteresis", 1.0)):
        steps[sl[key]] = 1e-9 * scale
        scales[sl[key]] = scale
    g = sl["gas_volume"]
    steps[g] = 1e-9 * y[g]
    scales[g] = y[g]
    for key in ("pump_speed", "motor_current"):
        i = sl[key]
        steps[i] = 1e-7 * max(abs(y[i]), 1.0)
        scales[i] = max(abs(y[i]), 1.0)
    assert n + 3 * ns + 5 == y.size
    return steps, scales


def fd_jacobian(y, u, p, steps) -> np.ndarray:
    N = y.size
    jac = np.empty((N, N))
    for c in range(N):
        yp, ym = y.copy(), y.copy()
        yp[c] += steps[c]
        ym[c] -= steps[c]
        dyp, _, st_p = rates(yp, p, u)
        dym, _, st_m = rates(ym, p, u)
        assert st_p == 0 and st_m == 0
        jac[:, c] = (dyp - dym) / (yp[c] - ym[c])
    return jac


def jacobian_mismatch(j_an: np.ndarray, j_fd: np.ndarray, scales: np.ndarray, rtol=1e-5, atol=1e-6):
    """Largest violation ratio of |J_an - J_fd| <= rtol |J_fd| + atol * (row scale) / scale_c.

    Entries are compared as sensitivities to a change of each state by its scale
    (J_rc * scale_c); the row scale is the row's largest such sensitivity, so an
    entry is only allowed an absolute error that is negligible in its own row.
    Returns (worst ratio, (row, col)); the check passes when the ratio is <= 1.
    """
    js_an = j_an * scales[None, :]
    js_fd = j_fd * scales[None, :]
    row_scale = np.max(np.abs(js_fd), axis=1, keepdims=True)
    row_scale = np.where(row_scale > 0.0, row_scale, 1.0)
    tol = rtol * np.abs(js_fd) + atol * row_scale
    ratio = np.abs(js_an - js_fd) / tol
    worst = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    return float(ratio[worst]), worst


def _case(name, params, angle, pressures, spools, u, **kw):
    return pytest.param(params, angle, pressures, spools, u, kw, id=name)


def jacobian_cases():
    deg = math.radians
    orv2 = lambda: preset("default", valve_type="orv")  # noqa: E731
    orv3 = lambda **o: preset("default", valve_type="orv", n_units=3, **o)  # noqa: E731
    mvs2 = lambda: preset("default", valve_type="mvs")  # noqa: E731
    mvs3 = lambda: preset("default", valve_type="mvs", n_units=3)  # noqa: E731
    w = preset("default").valve.rated_stroke_m
    moving = dict(rate=0.4, pump_scale=(1.02, 0.97))
    return [
        _case("orv2-recruiting", orv2(), deg(-15), (500e3, 100e3), [2.4 * w], [21.0],
              spool_velocities=[0.3], hysteresis=[0.4], supply_pa=755e3, **moving),
        _case("orv2-slack-deslacking", orv2(), deg(-10), (650e3, ("slack", 0.98)), [2.3 * w], [25.0],
              spool_velocities=[-0.2], hysteresis=[-0.7], supply_pa=700e3, **moving),
        _case("orv2-port1-filling-laminar-vent", orv2(), deg(-30), (300e3, 400.0), [0.5 * w], [3.0],
              spool_velocities=[0.05], hysteresis=[0.9], supply_pa=740e3, rate=-0.2),
        _case("orv2-venting-crossflow", orv2(), deg(-25), (450e3, 150e3), [-0.6 * w], [-8.0],
              spool_velocities=[-0.1], hysteresis=[-0.3], supply_pa=770e3, **moving),
        _case("orv3-recruiting-third", orv3(), deg(-20), (600e3, 300e3, 50e3), [4.5 * w], [40.0],
              spool_velocities=[0.1], hysteresis=[0.2], supply_pa=700e3, **moving),
        _case("orv3-min-rule", orv3(**{"valve.crossflow_rule": "min"}), deg(-20),
              (600e3, 300e3, ("slack", 0.95)), [2.7 * w], [30.0],
              spool_velocities=[0.15], hysteresis=[0.1], supply_pa=720e3, **moving),
        _case("orv2-min-rule-venting", preset("default", **{"valve.crossflow_rule": "min"}), deg(-25),
              (450e3, 150e3), [-0.35 * w], [-4.0],
              spool_velocities=[-0.1], hysteresis=[-0.3], supply_pa=770e3, **moving),
        _case("orv3-venting-slack", orv3(), deg(-35), (400e3, 200e3, ("slack", 0.9)), [-0.6 * w], [-5.0],
              spool_velocities=[0.2], hysteresis=[0.6], supply_pa=730e3, **moving),
        _case("mvs2-mixed", mvs2(), deg(-15), (500e3, 200e3), [0.7 * w, -0.3 * w], [5.0, -3.0],
              spool_velocities=[0.2, -0.1], hysteresis=[0.5, -0.5], supply_pa=755e3, **moving),
        _case("mvs2-slack-filling", mvs2(), deg(-5), (700e3, ("slack", 0.97)), [0.9 * w, 0.4 * w], [9.0, 4.0],
              spool_velocities=[-0.05, 0.3], hysteresis=[-0.2, 0.8], supply_pa=745e3, **moving),
        _case("mvs3-mixed", mvs3(), deg(-20), (600e3, 300e3, ("slack", 0.99)),
              [0.8 * w, 0.45 * w, -0.2 * w], [10.0, 2.0, -1.0],
              spool_velocities=[0.1, -0.2, 0.05], hysteresis=[0.3, -0.4, 0.0], supply_pa=710e3, **moving),
        _case("orv2-all-slack-falling", orv2(), deg(-10), (("slack", 0.9), ("slack", 0.95)), [0.6 * w], [8.0],
              spool_velocities=[0.2], hysteresis=[0.3], supply_pa=757e3, rate=-0.5),
        _case("orv2-gauge-gas-rigid", preset("study_literal"), deg(-12), (550e3, 120e3), [2.6 * w], [26.0],
              spool_velocities=[0.25], hysteresis=[-0.5], supply_pa=690e3, **moving),
        _case("orv3-series-rule", orv3(**{"valve.crossflow_rule": "series"}), deg(-20),
              (600e3, 300e3, ("slack", 0.95)), [2.7 * w], [30.0],
              spool_velocities=[0.15], hysteresis=[0.1], supply_pa=720e3, **moving),
        _case("orv2-series-venting", preset("default", **{"valve.crossflow_rule": "series"}), deg(-25),
              (450e3, 150e3), [-0.35 * w], [-4.0], spool_velocities=[-0.1], hysteresis=[-0.3], supply_pa=770e3,
              **moving),
        _case("orv3-gallery-recruiting", orv3(**{"valve.crossflow_rule": "gallery"}), deg(-20),
              (600e3, 300e3, ("slack", 0.95)), [2.7 * w], [30.0],
              spool_velocities=[0.15], hysteresis=[0.1], supply_pa=720e3, **moving),
        _case("orv2-gallery-venting", preset("default", **{"valve.crossflow_rule": "gallery"}), deg(-25),
              (450e3, 150e3), [-0.35 * w], [-4.0], spool_velocities=[-0.1], hysteresis=[-0.3], supply_pa=770e3,
              **moving),
        _case("mvs2-gallery-mixed", preset("default", valve_type="mvs", **{"valve.crossflow_rule": "gallery"}),
              deg(-15), (500e3, 200e3), [0.7 * w, -0.3 * w], [5.0, -3.0],
              spool_velocities=[0.2, -0.1], hysteresis=[0.5, -0.5], supply_pa=755e3, **moving),
    ]


@pytest.mark.parametrize("params, angle, pressures, spools, u, kw", jacobian_cases())
def test_analytic_jacobian_matches_finite_differences(params, angle, pressures, spools, u, kw):
    y, p, sl = build_state(params, angle, pressures, spools, **kw)
    dy, j_an, status = rates(y, p, u, want_jac=True)
    assert status == 0
    assert np.all(np.isfinite(dy)) and np.all(np.isfinite(j_an))
    steps, scales = fd_steps_and_scales(y, params, sl)
    j_fd = fd_jacobian(y, u, p, steps)
    ratio, (r, c) = jacobian_mismatch(j_an, j_fd, scales)
    assert ratio <= 1.0, f"J[{r},{c}]: analytic {j_an[r, c]!r} vs FD {j_fd[r, c]!r} (ratio {ratio:.3g})"
    # the comparison is not vacuous: the arm responds to its angle, and a taut
    # muscle's flow to its own volume and the angle (through its pressure)
    m0 = sl["fluid_volume"].start
    assert j_fd[1, 0] != 0.0
    if y[m0] > bundle_volume(params, angle)[0]:
        assert j_fd[m0, m0] != 0.0 and j_fd[m0, 0] != 0.0 and j_fd[1, m0] != 0.0


def test_analytic_jacobian_bench_regulated_prescribed_spool():
    """The bench preset: hanging load off its stop, regulated supply, prescribed spool."""
    params = preset("bench")
    w = params.valve.rated_stroke_m
    y, p, sl = build_state(
        params, 0.004, (150e3, 60e3), [2.5 * w], rate=0.001, spool_velocities=[9.25e-4],
        supply_pa=200e3, spool_mode=L.SPOOL_PRESCRIBED,
    )
    u = [0.0]
    _, j_an, status = rates(y, p, u, want_jac=True)
    assert status == 0
    steps, scales = fd_steps_and_scales(y, params, sl)
    j_fd = fd_jacobian(y, u, p, steps)
    ratio, (r, c) = jacobian_mismatch(j_an, j_fd, scales)
    assert ratio <= 1.0, f"J[{r},{c}]: analytic {j_an[r, c]!r} vs FD {j_fd[r, c]!r} (ratio {ratio:.3g})"


def test_jacobian_check_detects_errors():
    """The tolerance of the Jacobian check is tight enough to catch a 0.1 % error or a dropped term."""
    params = preset("default", valve_type="orv")
    w = params.valve.rated_stroke_m
    y, p, sl = build_state(params, math.radians(-15), (500e3, 100e3), [2.4 * w], rate=0.4,
                           spool_velocities=[0.3], hysteresis=[0.4], supply_pa=755e3)
    u = [21.0]
    _, j_an, _ = rates(y, p, u, want_jac=True)
    steps, scales = fd_steps_and_scales(y, params, sl)
    j_fd = fd_jacobian(y, u, p, steps)
    m1, m2 = sl["fluid_volume"].start, sl["fluid_volume"].start + 1
    g = sl["gas_volume"]
    for r, c, factor in ((m1, m2, 1.001), (m1, m2, 0.0), (m1, g, 1.001), (1, 0, 1.001), (g, sl["spool"].start, 0.0)):
        bad = j_an.copy()
        bad[r, c] *= factor
        assert j_an[r, c] != 0.0
        assert jacobian_mismatch(bad, j_fd, scales)[0] > 1.0, (r, c, factor)


# ---------------------------------------------------------------------------
# 7. power unit


def test_supply_pressure_gas_laws():
    psi, vsi, patm = 760e3, 3.8e-4, 101.325e3
    for vg in (3.0e-4, 3.5e-4, 3.8e-4, 4.0e-4):
        absolute = (psi + patm) * vsi / vg - patm
        gauge = psi * vsi / vg
        assert supply_pressure(vg, psi, vsi, patm, True) == pytest.approx(absolute, rel=1e-14)
        assert supply_pressure(vg, psi, vsi, patm, False) == pytest.approx(gauge, rel=1e-14)
    # both give the pre-charge at V_si; compressing the gas raises the absolute law more
    assert supply_pressure(vsi, psi, vsi, patm, True) == pytest.approx(psi, rel=1e-14)
    assert supply_pressure(vsi, psi, vsi, patm, False) == pytest.approx(psi, rel=1e-14)
    assert supply_pressure(3.0e-4, psi, vsi, patm, True) > supply_pressure(3.0e-4, psi, vsi, patm, False)
    # worked by hand: (760 + 101.325) kPa x 3.8 / 3.0 - 101.325 kPa = 989.687 kPa
    assert supply_pressure(3.0e-4, psi, vsi, patm, True) == pytest.approx(989.687e3, rel=1e-6)


def test_supply_pressure_slope_matches_finite_difference():
    psi, vsi, patm = 760e3, 3.8e-4, 101.325e3
    for absolute in (True, False):
        for vg in (2.5e-4, 3.5e-4, 3.8e-4, 4.5e-4):
            h = 1e-6 * vg
            fd = central_difference(lambda v, absolute=absolute: supply_pressure(v, psi, vsi, patm, absolute), vg, h)
            assert supply_pressure_slope(vg, psi, vsi, patm, absolute) == pytest.approx(fd, rel=1e-6)


@pytest.mark.parametrize("gas_law", ["absolute", "gauge"])
def test_packed_gas_law_reaches_the_model(gas_law):
    params = preset("default", **{"power.gas_law": gas_law})
    y, p, sl = build_state(params, ANGLE, (300e3, 0.0), [0.0])
    pw = params.power
    vg = 3.3e-4
    y[sl["gas_volume"]] = vg
    if gas_law == "absolute":
        expected = (pw.precharge_pressure_pa + pw.atmospheric_pressure_pa) * pw.initial_gas_volume_m3 / vg
        expected -= pw.atmospheric_pressure_pa
    else:
        expected = pw.precharge_pressure_pa * pw.initial_gas_volume_m3 / vg
    ps = muscle_pressures(y, p, np.zeros(params.n_units))
    assert ps == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    "name, overrides, angle_deg",
    [
        ("default", {"valve_type": "orv"}, -20.0),
        ("default", {"valve_type": "mvs"}, -20.0),
        ("default", {"valve_type": "orv", "n_units": 3}, -45.0),
        ("default", {"valve_type": "orv", "arm.tip_mass_kg": 4.0}, -20.0),  # starts in state 2
        ("default", {"valve_type": "mvs", "arm.tip_mass_kg": 4.0}, -20.0),
        ("study_literal", {}, -20.0),
        ("rigid", {"valve_type": "mvs"}, 0.0),
    ],
)
def test_initial_state_is_in_equilibrium(name, overrides, angle_deg):
    params = preset(name, **overrides)
    y, k0 = initial_state(params, math.radians(angle_deg))
    p = L.pack_params(params)
    sl = L.state_slices(params.n_units, params.n_spools)
    if overrides.get("arm.tip_mass_kg") == 4.0:
        assert k0 == 2
    dy, _, status = rates(y, p, np.zeros(params.n_spools))
    assert status == 0
    pw = params.power
    speed = y[sl["pump_speed"]]
    current = y[sl["motor_current"]]
    assert speed > 0.0 and current > 0.0
    pump_flow = pw.pump_displacement_m3_per_rad * speed
    # gas volume: pump flow = relief flow + valve flow (= 0 at rest)
    assert abs(dy[sl["gas_volume"]]) <= 1e-9 * pump_flow
    # pump speed and motor current against their own driving terms
    assert abs(dy[sl["pump_speed"]]) <= 1e-9 * pw.motor_torque_nm_per_a * current / pw.pump_inertia_kgm2
    assert abs(dy[sl["motor_current"]]) <= 1e-9 * pw.motor_voltage_v / pw.motor_inductance_h
    # the arm holds still: muscle flows zero, acceleration zero relative to gravity
    assert np.all(np.abs(dy[sl["fluid_volume"]]) <= 1e-9 * pump_flow)
    assert abs(dy[1]) <= 1e-9 * params.arm.gravity_torque_nm / params.arm.inertia_kgm2
    assert dy[0] == 0.0


# ---------------------------------------------------------------------------
# 8. parameter validation


@pytest.mark.parametrize(
    "overrides, name",
    [
        ({"muscle.bulk_modulus_pa": -1}, "bulk_modulus_pa"),
        ({"arm.tip_mass_kg": 0}, "tip_mass_kg"),
        ({"n_units": 1}, "n_units"),
        ({"valve.crossflow_rule": "bogus"}, "crossflow_rule"),
        ({"power.initial_gas_volume_m3": float("nan")}, "initial_gas_volume_m3"),
        ({"arm.nonexistent": 1}, "nonexistent"),
    ],
)
def test_bad_parameters_are_refused_by_name(overrides, name):
    with pytest.raises(ParameterError, match=name):
        preset("default", **overrides)


def test_unknown_preset_is_refused_by_name():
    with pytest.raises(ParameterError, match="no_such_preset"):
        preset("no_such_preset")


def test_angle_range_must_keep_bundle_in_muscle_window():
    params = preset("default")
    with pytest.raises(ParameterError, match="angle"):
        params.check_angle_range(math.radians(-80.0), 0.0)
    params.check_angle_range(math.radians(-45.0), 0.0)
    # the spec's bound: over [-45 deg, 0] the braid limit needs x_b0 >= about 12.5 mm
    with pytest.raises(ParameterError):
        preset("default", **{"arm.bundle_offset_m": 0.011}).check_angle_range(math.radians(-45.0), 0.0)
    # and initial_state refuses an initial angle outside the window
    with pytest.raises(ParameterError):
        initial_state(params, math.radians(-80.0))


POSITIVE_FIELDS = [
    "muscle.bulk_modulus_pa",
    "muscle.rest_radius_m",
    "arm.tip_mass_kg",
    "valve.nominal_flow_m3_s",
    "valve.transition_pressure_pa",
    "power.motor_inductance_h",
    "power.initial_gas_volume_m3",
]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    field=st.sampled_from(POSITIVE_FIELDS),
    value=st.floats(min_value=0.0, exclude_min=True, allow_nan=False, allow_infinity=False),
)
def test_positive_finite_overrides_validate(field, value):
    params = preset("default", **{field: value})
    group, attr = field.split(".")
    assert getattr(getattr(params, group), attr) == value


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(field=st.sampled_from(POSITIVE_FIELDS), value=st.floats(max_value=0.0, allow_nan=False))
def test_non_positive_overrides_are_refused_by_name(field, value):
    with pytest.raises(ParameterError, match=field.split(".")[1]):
        preset("default", **{field: value})


# ---------------------------------------------------------------------------
# regressions of defects found while writing these tests


def test_strain_near_the_window_end_is_refused_or_flagged():
    """Within STRAIN_MARGIN of the braid limit the operating range is refused, and the model flags it."""
    params = preset("default", **{"arm.bundle_offset_m": 0.0})
    mu = params.muscle
    angle = (mu.min_contraction_strain + 5e-4) * mu.rest_length_m / params.arm.lever_m
    with pytest.raises(ParameterError, match="window"):
        params.check_angle_range(angle, angle)
    ok_angle = (mu.min_contraction_strain + 2e-3) * mu.rest_length_m / params.arm.lever_m
    y, _ = initial_state(params, ok_angle)
    y[0] = angle
    _, _, status = rates(y, L.pack_params(params), [0.0])
    assert status == 1


def test_numpy_scalars_are_accepted_and_bools_refused():
    import numpy as np

    assert preset("default", n_units=np.int64(3)).n_units == 3
    preset("default", **{"arm.tip_mass_kg": np.float32(2.2)})
    with pytest.raises(ParameterError, match="tip_mass_kg"):
        preset("default", **{"arm.tip_mass_kg": True})


def test_group_replaced_by_non_dataclass_is_a_parameter_error():
    with pytest.raises(ParameterError, match="muscle"):
        preset("default", muscle=5)


def test_plain_passes_a_constant_as_a_plain_value_so_the_callee_compiles_once():
    from numba import njit

    from orv_gym.model.plain import plain

    @njit
    def callee(x, flag, k):
        return x + (1.0 if flag else 0.0) + k

    @njit
    def caller(x):
        return callee(x, plain(True), plain(2)) + callee(x, plain(False), plain(0))

    @njit
    def literal_caller(x):
        return callee(x, True, 2) + callee(x, False, 0)

    assert caller(1.0) == literal_caller(1.0) == 5.0
    assert caller.py_func(1.0) == 5.0  # plain() is the identity outside compiled code too
    plain_signatures = [s for s in callee.signatures if "Literal" not in str(s)]
    assert len(plain_signatures) == 1
    assert len(callee.signatures) == 3  # the literal calls compiled the callee once per constant set


def test_retired_and_unknown_solver_methods_are_refused_by_name():
    from orv_gym.integrate.fast import METHODS, FastIntegrator

    assert METHODS == ("ros2", "exact_spool")
    packed = L.pack_params(preset("default"))
    for name in ("known_spool", "rk4"):
        with pytest.raises(ValueError, match=name):
            FastIntegrator(packed, method=name)
