"""The assembled plant: one state vector, one right-hand side, its Jacobian.

Both solvers (``orv_gym.integrate``) call :func:`evaluate`; the layout of ``y``
is documented in :mod:`orv_gym.model.layout`. Inputs ``u`` are the valve
commands in volts (one per spool), held over a control period; in the
prescribed-spool mode (bench scenario) the spool velocity is a state and ``u``
is ignored.

Hybrid behaviour without event logic: muscles are slack or taut through the
zero-pressure fluid volume ``m_i`` (spec section 3.4, the suggested form).
The only true hybrid modes are the mechanical stops (spool end stops and the
bench load's rest stop); :func:`evaluate` pins a coordinate that sits on its
stop while pushed into it, and the solvers project onto the stop on contact.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..params import STRAIN_MARGIN
from . import layout as L
from .arm import bundle_contraction, load_torque, load_torque_slope
from .muscle import active_area, active_area_slope, volume
from .power_unit import relief_flow, supply_pressure, supply_pressure_slope
from .valves import (
    crossflow_opening,
    dahl_rate,
    hysteresis_sign,
    mvs_openings,
    orifice_g,
    orifice_g_slope,
    orv_port_openings,
    spool_acceleration,
)

STATUS_OK = 0
STATUS_STRAIN_OUT_OF_RANGE = 1

# margin (in strain) kept from the window's ends: outside it the model reports
# the failure and evaluates the muscle at the margin, rather than return a NaN
_EPS_MARGIN = STRAIN_MARGIN

# work-array layout: per-muscle rows of length n, then an n x n block
_W_P, _W_DPDM, _W_DPDQ, _W_Q, _W_S, _W_DS, _W_R, _W_DR = 0, 1, 2, 3, 4, 5, 6, 7
_W_QS, _W_QR, _W_DQSDP, _W_DQSDS, _W_DQDPS, _W_DQDS, _W_TAUT = 8, 9, 10, 11, 12, 13, 14
_W_ROWS = 15


def work_size(n_units: int) -> int:
    return _W_ROWS * n_units + n_units * n_units


@njit(cache=True)
def evaluate(y, u, p, dy, quad_rate, jac, want_jac, lookahead, work):
    """Fill ``dy`` (state rates), ``quad_rate`` (ledger rates) and, if asked, ``jac``.

    ``lookahead`` > 0 (the fast path's substep) makes the Jacobian treat a slack
    muscle that will turn taut within that time as taut, which keeps the
    linearly-implicit method stable across the slack-to-taut kink. Returns a
    status code (0 ok, 1 bundle strain outside the ideal muscle's window).
    """
    n = int(p[L.P_N_UNITS])
    orv = int(p[L.P_VALVE_TYPE]) == L.VALVE_ORV
    ns = 1 if orv else n
    i_m = 2
    i_s = 2 + n
    i_sv = i_s + ns
    i_h = i_sv + ns
    i_g = i_h + ns
    i_w = i_g + 1
    i_i = i_g + 2

    l0 = p[L.P_L0]
    r0 = p[L.P_R0]
    a = p[L.P_A]
    b = p[L.P_B]
    bulk = p[L.P_K]
    lever = p[L.P_LEVER]
    hanging = int(p[L.P_PLANT]) == L.PLANT_HANGING
    cv = p[L.P_CV]
    width = p[L.P_XMAX]
    dp_tr = p[L.P_DP_TR]
    rule = int(p[L.P_XF_RULE])

    P = work[_W_P * n:(_W_P + 1) * n]
    dPdm = work[_W_DPDM * n:(_W_DPDM + 1) * n]
    dPdq = work[_W_DPDQ * n:(_W_DPDQ + 1) * n]
    Q = work[_W_Q * n:(_W_Q + 1) * n]
    S = work[_W_S * n:(_W_S + 1) * n]
    dS = work[_W_DS * n:(_W_DS + 1) * n]
    R = work[_W_R * n:(_W_R + 1) * n]
    dR = work[_W_DR * n:(_W_DR + 1) * n]
    Qs = work[_W_QS * n:(_W_QS + 1) * n]
    Qr = work[_W_QR * n:(_W_QR + 1) * n]
    dQsdP = work[_W_DQSDP * n:(_W_DQSDP + 1) * n]
    dQsds = work[_W_DQSDS * n:(_W_DQSDS + 1) * n]
    dQdPs = work[_W_DQDPS * n:(_W_DQDPS + 1) * n]
    dQds = work[_W_DQDS * n:(_W_DQDS + 1) * n]
    taut = work[_W_TAUT * n:(_W_TAUT + 1) * n]
    dQdP = work[_W_ROWS * n:_W_ROWS * n + n * n]  # row-major n x n

    # --- bundle geometry ---------------------------------------------------
    q = y[0]
    v = y[1]
    xb = bundle_contraction(q, p[L.P_XB0], lever)
    status = STATUS_OK
    x_lo = (p[L.P_EPS_MIN] + _EPS_MARGIN) * l0
    x_hi = (p[L.P_EPS_MAX] - _EPS_MARGIN) * l0
    dxb_dq = lever
    if xb < x_lo:
        xb = x_lo
        dxb_dq = 0.0
        status = STATUS_STRAIN_OUT_OF_RANGE
    elif xb > x_hi:
        xb = x_hi
        dxb_dq = 0.0
        status = STATUS_STRAIN_OUT_OF_RANGE
    Vb = volume(xb, l0, r0, a, b)
    Ab = active_area(xb, l0, r0, a, b)

    # --- muscle pressures ----------------------------------------------------
    sumP = 0.0
    for i in range(n):
        m = y[i_m + i]
        if m > Vb:
            P[i] = bulk * math.log(m / Vb)
            dPdm[i] = bulk / m
            dPdq[i] = -bulk * Ab / Vb * dxb_dq
            taut[i] = 1.0
        else:
            P[i] = 0.0
            dPdm[i] = 0.0
            dPdq[i] = 0.0
            taut[i] = 0.0
        sumP += P[i]

    Ps = supply_pressure(y[i_g], p[L.P_PSI], p[L.P_VSI], p[L.P_PATM], p[L.P_GAS_ABS] > 0.5)
    dPs_dVg = supply_pressure_slope(y[i_g], p[L.P_PSI], p[L.P_VSI], p[L.P_PATM], p[L.P_GAS_ABS] > 0.5)

    # --- port flows ----------------------------------------------------------
    for k in range(n * n):
        dQdP[k] = 0.0
    for i in range(n):
        if orv:
            S[i], dS[i], R[i], dR[i] = orv_port_openings(y[i_s], i, width)
        else:
            S[i], dS[i], R[i], dR[i] = mvs_openings(y[i_s + i], width)
        gs = orifice_g(Ps - P[i], dp_tr)
        gs1 = orifice_g_slope(Ps - P[i], dp_tr)
        gr = orifice_g(P[i], dp_tr)
        gr1 = orifice_g_slope(P[i], dp_tr)
        Qs[i] = cv * S[i] * gs
        Qr[i] = cv * R[i] * gr
        Q[i] = Qs[i] - Qr[i]
        dQsdP[i] = -cv * S[i] * gs1
        dQsds[i] = cv * dS[i] * gs
        dQdP[i * n + i] = dQsdP[i] - cv * R[i] * gr1
        dQdPs[i] = cv * S[i] * gs1
        dQds[i] = dQsds[i] - cv * dR[i] * gr

    if orv and rule != L.RULE_NONE:
        for i in range(n):
            for j in range(i + 1, n):
                for chamber in range(2):
                    if chamber == 0:
                        c, dci, dcj = crossflow_opening(S[i], S[j], rule)
                        dc_ds = dci * dS[i] + dcj * dS[j]
                    else:
                        c, dci, dcj = crossflow_opening(R[i], R[j], rule)
                        dc_ds = dci * dR[i] + dcj * dR[j]
                    if c > 0.0:
                        gx = orifice_g(P[i] - P[j], dp_tr)
                        gx1 = cv * c * orifice_g_slope(P[i] - P[j], dp_tr)
                        qc = cv * c * gx
                        Q[i] -= qc
                        Q[j] += qc
                        dQdP[i * n + i] -= gx1
                        dQdP[i * n + j] += gx1
                        dQdP[j * n + i] += gx1
                        dQdP[j * n + j] -= gx1
                        dQds[i] -= cv * dc_ds * gx
                        dQds[j] += cv * dc_ds * gx

    for i in range(n):
        dy[i_m + i] = Q[i]

    # --- arm (or hanging load) -------------------------------------------------
    inertia = p[L.P_INERTIA]
    damping = p[L.P_DAMPING]
    force = Ab * sumP
    acc = (force * lever - load_torque(q, p[L.P_GRAV_AMP], hanging) - damping * v) / inertia
    load_pinned = hanging and q <= 0.0 and v <= 0.0 and acc <= 0.0
    if load_pinned:
        dy[0] = 0.0
        dy[1] = 0.0
    else:
        dy[0] = v
        dy[1] = acc

    # --- spools ----------------------------------------------------------------
    dynamic = int(p[L.P_SPOOL_MODE]) == L.SPOOL_DYNAMIC
    wv = p[L.P_WV]
    dv = p[L.P_DV]
    kv = p[L.P_KV]
    fhs = p[L.P_FHS]
    travel = p[L.P_HYST_TRAVEL]
    s_min = p[L.P_S_MIN]
    s_max = p[L.P_S_MAX]
    dahl = int(p[L.P_HYST_MODEL]) == L.HYST_DAHL
    v_h = p[L.P_HYST_VELOCITY]
    for j in range(ns):
        s = y[i_s + j]
        sv = y[i_sv + j]
        h = y[i_h + j]
        if dynamic:
            sg, _ = hysteresis_sign(sv, h, dahl, v_h)
            sa = spool_acceleration(s, sv, sg, u[j], wv, dv, kv, width, fhs)
            hd = dahl_rate(sv, h, travel) if dahl else 0.0
            pinned = (s >= s_max and sv >= 0.0 and sa >= 0.0) or (s <= s_min and sv <= 0.0 and sa <= 0.0)
        else:
            sa = 0.0
            hd = 0.0
            pinned = (s >= s_max and sv >= 0.0) or (s <= s_min and sv <= 0.0)
        if pinned:
            dy[i_s + j] = 0.0
            dy[i_sv + j] = 0.0
            dy[i_h + j] = 0.0
        else:
            dy[i_s + j] = sv
            dy[i_sv + j] = sa
            dy[i_h + j] = hd

    # --- power unit ------------------------------------------------------------
    q_out = 0.0
    q_vent = 0.0
    for i in range(n):
        q_out += Qs[i]
        q_vent += Qr[i]
    pump = int(p[L.P_SUPPLY]) == L.SUPPLY_PUMP
    if pump:
        q_in = p[L.P_DP] * y[i_w]
        q_relief, relief_slope = relief_flow(Ps, p[L.P_RELIEF_CRACK], p[L.P_RELIEF_GAIN])
        dy[i_w] = (p[L.P_KM] * y[i_i] - p[L.P_DP] * Ps) / p[L.P_JP]
        dy[i_i] = (p[L.P_VMOTOR] - p[L.P_KB] * y[i_w] - p[L.P_RM] * y[i_i]) / p[L.P_LM]
        inflow_slope = 0.0
    else:
        q_in = p[L.P_REG_GAIN] * (p[L.P_REG_PRESSURE] - Ps)
        q_relief = 0.0
        relief_slope = 0.0
        dy[i_w] = 0.0
        dy[i_i] = 0.0
        inflow_slope = -p[L.P_REG_GAIN]  # d q_in / d Ps
    dy[i_g] = q_out - q_in + q_relief

    # --- ledgers -----------------------------------------------------------------
    xb_rate = dy[0] * dxb_dq
    volume_rate = 0.0
    for i in range(n):
        volume_rate += Ab * xb_rate if taut[i] > 0.5 else Q[i]
    quad_rate[L.QD_WORK] = force * xb_rate
    quad_rate[L.QD_E_IN] = Ps * volume_rate
    quad_rate[L.QD_E_SUPPLY] = Ps * q_out
    quad_rate[L.QD_V_SUPPLY] = q_out
    quad_rate[L.QD_V_VENT] = q_vent
    quad_rate[L.QD_V_PUMP] = q_in
    quad_rate[L.QD_V_RELIEF] = q_relief
    quad_rate[L.QD_E_DAMP] = damping * dy[0] * dy[0]

    if not want_jac:
        return status

    # --- Jacobian ------------------------------------------------------------------
    N = y.shape[0]
    for r in range(N):
        for c in range(N):
            jac[r, c] = 0.0
    if lookahead > 0.0:
        for i in range(n):
            if taut[i] < 0.5 and y[i_m + i] + 2.0 * lookahead * max(Q[i], 0.0) > Vb:
                dPdm[i] = bulk / Vb
                dPdq[i] = -bulk * Ab / Vb * dxb_dq
    for i in range(n):
        row = i_m + i
        dq_sum = 0.0
        for j in range(n):
            d = dQdP[i * n + j]
            jac[row, i_m + j] = d * dPdm[j]
            dq_sum += d * dPdq[j]
        jac[row, 0] = dq_sum
        jac[row, i_g] = dQdPs[i] * dPs_dVg
        if orv:
            jac[row, i_s] = dQds[i]
        else:
            jac[row, i_s + i] = dQds[i]

    if not load_pinned:
        jac[0, 1] = 1.0
        dA = active_area_slope(xb, l0, r0, a, b) * dxb_dq
        sum_dPdq = 0.0
        for j in range(n):
            jac[1, i_m + j] = Ab * lever * dPdm[j] / inertia
            sum_dPdq += dPdq[j]
        jac[1, 0] = (
            dA * sumP * lever + Ab * lever * sum_dPdq - load_torque_slope(q, p[L.P_GRAV_AMP], hanging)
        ) / inertia
        jac[1, 1] = -damping / inertia

    for j in range(ns):
        if dy[i_s + j] == 0.0 and dy[i_sv + j] == 0.0 and dy[i_h + j] == 0.0 and (
            y[i_s + j] >= s_max or y[i_s + j] <= s_min
        ):
            continue  # pinned on an end stop
        jac[i_s + j, i_sv + j] = 1.0
        if dynamic:
            sv = y[i_sv + j]
            h = y[i_h + j]
            jac[i_sv + j, i_s + j] = -wv * wv
            _, dsg = hysteresis_sign(sv, h, dahl, v_h)
            jac[i_sv + j, i_sv + j] = -2.0 * dv * wv - wv * wv * fhs * width * dsg
            if dahl:
                jac[i_sv + j, i_h + j] = -wv * wv * fhs * width
                sgn = 1.0 if sv > 0.0 else (-1.0 if sv < 0.0 else 0.0)
                jac[i_h + j, i_sv + j] = (1.0 - h * sgn) / travel
                jac[i_h + j, i_h + j] = -abs(sv) / travel

    dqdps_sum = 0.0
    for i in range(n):
        jac[i_g, i_m + i] = dQsdP[i] * dPdm[i]
        jac[i_g, 0] += dQsdP[i] * dPdq[i]
        dqdps_sum += dQdPs[i]
        if orv:
            jac[i_g, i_s] += dQsds[i]
        else:
            jac[i_g, i_s + i] = dQsds[i]
    jac[i_g, i_g] = (dqdps_sum - inflow_slope + relief_slope) * dPs_dVg
    if pump:
        jac[i_g, i_w] = -p[L.P_DP]
        jac[i_w, i_i] = p[L.P_KM] / p[L.P_JP]
        jac[i_w, i_g] = -p[L.P_DP] * dPs_dVg / p[L.P_JP]
        jac[i_i, i_w] = -p[L.P_KB] / p[L.P_LM]
        jac[i_i, i_i] = -p[L.P_RM] / p[L.P_LM]
    return status


@njit(cache=True)
def muscle_pressures(y, p, out):
    """Gauge pressures of all muscles at state y (Pa), into ``out``; returns the supply pressure."""
    n = int(p[L.P_N_UNITS])
    xb = bundle_contraction(y[0], p[L.P_XB0], p[L.P_LEVER])
    l0 = p[L.P_L0]
    xb = min(max(xb, (p[L.P_EPS_MIN] + _EPS_MARGIN) * l0), (p[L.P_EPS_MAX] - _EPS_MARGIN) * l0)
    Vb = volume(xb, l0, p[L.P_R0], p[L.P_A], p[L.P_B])
    for i in range(n):
        m = y[2 + i]
        out[i] = p[L.P_K] * math.log(m / Vb) if m > Vb else 0.0
    orv = int(p[L.P_VALVE_TYPE]) == L.VALVE_ORV
    ns = 1 if orv else n
    i_g = 2 + n + 3 * ns
    return supply_pressure(y[i_g], p[L.P_PSI], p[L.P_VSI], p[L.P_PATM], p[L.P_GAS_ABS] > 0.5)


def make_buffers(n_units: int, n_spools: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(dy, quad_rate, jac, work) arrays sized for one system."""
    N = L.state_size(n_units, n_spools)
    return np.zeros(N), np.zeros(L.N_QUAD), np.zeros((N, N)), np.zeros(work_size(n_units))


@njit(cache=True)
def stop_accelerations(y, u, p, out):
    """Unconstrained accelerations of the stop-limited coordinates, into ``out``.

    ``out[j]`` for spool j (0 in the prescribed mode), ``out[ns]`` for the load.
    The reference solver uses their sign to detect release from a stop.
    """
    n = int(p[L.P_N_UNITS])
    ns = 1 if int(p[L.P_VALVE_TYPE]) == L.VALVE_ORV else n
    i_s = 2 + n
    dynamic = int(p[L.P_SPOOL_MODE]) == L.SPOOL_DYNAMIC
    dahl = int(p[L.P_HYST_MODEL]) == L.HYST_DAHL
    for j in range(ns):
        if dynamic:
            sg, _ = hysteresis_sign(y[i_s + ns + j], y[i_s + 2 * ns + j], dahl, p[L.P_HYST_VELOCITY])
            out[j] = spool_acceleration(
                y[i_s + j], y[i_s + ns + j], sg, u[j],
                p[L.P_WV], p[L.P_DV], p[L.P_KV], p[L.P_XMAX], p[L.P_FHS],
            )
        else:
            out[j] = 0.0
    pressures = np.empty(n)
    muscle_pressures(y, p, pressures)
    l0 = p[L.P_L0]
    xb = bundle_contraction(y[0], p[L.P_XB0], p[L.P_LEVER])
    xb = min(max(xb, (p[L.P_EPS_MIN] + _EPS_MARGIN) * l0), (p[L.P_EPS_MAX] - _EPS_MARGIN) * l0)
    force = active_area(xb, l0, p[L.P_R0], p[L.P_A], p[L.P_B]) * pressures.sum()
    hanging = int(p[L.P_PLANT]) == L.PLANT_HANGING
    out[ns] = (
        force * p[L.P_LEVER] - load_torque(y[0], p[L.P_GRAV_AMP], hanging) - p[L.P_DAMPING] * y[1]
    ) / p[L.P_INERTIA]
