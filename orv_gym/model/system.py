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

from ..compiled import compiled
from ..params import STRAIN_MARGIN
from . import layout as L
from .arm import bundle_contraction, load_torque, load_torque_slope
from .muscle import active_area, active_area_slope, volume
from .plain import plain
from .power_unit import relief_flow, supply_pressure, supply_pressure_slope
from .valves import (
    crossflow_opening,
    dahl_rate,
    gallery_pressure,
    hysteresis_sign,
    mvs_openings,
    orifice_g,
    orifice_g_slope,
    orv_port_openings,
    spool_acceleration,
)

STATUS_OK = L.STATUS_OK
STATUS_STRAIN_OUT_OF_RANGE = L.STATUS_STRAIN_OUT_OF_RANGE

# margin (in strain) kept from the window's ends: outside it the model reports
# the failure and evaluates the muscle at the margin, rather than return a NaN
_EPS_MARGIN = STRAIN_MARGIN

# work-array layout: per-muscle rows of length n, then an n x n block
_W_P, _W_DPDM, _W_DPDQ, _W_Q, _W_S, _W_DS, _W_R, _W_DR = 0, 1, 2, 3, 4, 5, 6, 7
_W_QS, _W_QR, _W_DQSDP, _W_DQSDS, _W_DQDPS, _W_DQDS, _W_TAUT = 8, 9, 10, 11, 12, 13, 14
_W_DQRDP, _W_DQRDS = 15, 16
_W_ROWS = 17
# after the rows and the n x n block: the Jacobian rows of the volume ledgers
# (supply outflow, vented, pumped, relieved), N entries each, so that the fast
# path can integrate them consistently with the muscle volumes
N_LEDGER_ROWS = 4


@compiled
def ledger_jacobian_offset(n_units):
    return _W_ROWS * n_units + n_units * n_units


def work_size(n_units: int) -> int:
    state_max = 4 * n_units + 5  # the MVS's state size, the larger of the two
    # then the gallery model's scratch (_gallery_scratch_offset): 4 rows of n
    return ledger_jacobian_offset(n_units) + N_LEDGER_ROWS * state_max + 4 * n_units


@compiled
def _gallery_scratch_offset(n_units):
    """Where the gallery model's scratch (4 rows of n: conductances, pressures, slopes, flows) starts in ``work``."""
    return ledger_jacobian_offset(n_units) + N_LEDGER_ROWS * (4 * n_units + 5)


@compiled
def _gallery_side(first, m, source_c, source_p, opening_row, slope_row, dp_tr, cv, n, work, supply):
    """One gallery (supply or return side) over ports ``first .. first + m - 1``: flows and derivatives into ``work``.

    Supply side: the gallery at ``P_c`` is fed from the supply at ``source_p`` and feeds muscle ``k``
    ``Qs_k = c_v S_k g(P_c - P_k)``. Return side: it drains to the reservoir (``source_p`` = 0) and
    takes ``Qr_k = c_v R_k g(P_k - P_c)`` from muscle ``k``. ``P_c`` is the root of the gallery's mass
    balance (:func:`gallery_pressure`); its derivatives follow by implicit differentiation, so the
    Jacobian stays exact. Adds this gallery's terms to the rows the plain orifice law fills. Its
    per-port scratch is rows of ``work`` (nothing allocated: the step's compiled code runs without
    numba's reference counting).
    """
    o_g = _gallery_scratch_offset(n)
    o_cond = o_g
    o_pres = o_g + n
    o_slope = o_g + 2 * n
    o_flow = o_g + 3 * n
    o_P = _W_P * n
    for a in range(m):
        k = first + a
        work[o_cond + a] = cv * work[opening_row * n + k]
        work[o_pres + a] = work[o_P + k]
    pc = gallery_pressure(source_c, source_p, work[o_cond:o_cond + m], work[o_pres:o_pres + m], m, dp_tr)
    d_src = source_c * orifice_g_slope(source_p - pc, dp_tr)
    total_d = d_src
    for a in range(m):
        work[o_slope + a] = work[o_cond + a] * orifice_g_slope(pc - work[o_pres + a], dp_tr)
        work[o_flow + a] = orifice_g(pc - work[o_pres + a], dp_tr)  # g(P_c - P_k): > 0 into the muscle
        total_d += work[o_slope + a]
    o_dQdP = _W_ROWS * n
    for a in range(m):
        k = first + a
        slope_a = work[o_slope + a]
        flow_a = work[o_flow + a]
        q = work[o_cond + a] * flow_a  # into muscle k from the gallery
        dpc_dopen = -cv * flow_a / total_d  # d P_c / d opening_k
        if supply:
            work[_W_QS * n + k] += q
            work[_W_DQDPS * n + k] += slope_a * d_src / total_d
            # d(total supply outflow) / d P_k and / d spool (column rows of the ledgers and the gas volume)
            work[_W_DQSDP * n + k] += -d_src * slope_a / total_d
            work[_W_DQSDS * n + first] += -d_src * dpc_dopen * work[slope_row * n + k]
        else:
            work[_W_QR * n + k] += -q
            work[_W_DQRDP * n + k] += d_src * slope_a / total_d
            work[_W_DQRDS * n + first] += d_src * dpc_dopen * work[slope_row * n + k]
        for b in range(m):
            j = first + b
            slope_b = work[o_slope + b]
            # dQ_k/dP_j = s_k (dP_c/dP_j - delta_kj), dP_c/dP_j = s_j / D
            d = slope_a * slope_b / total_d - (slope_a if a == b else 0.0)
            work[o_dQdP + k * n + j] += d  # q enters the muscle's net inflow with + on both sides
            dq_dopen_j = slope_a * (-cv * work[o_flow + b] / total_d) + (cv * flow_a if a == b else 0.0)
            work[_W_DQDS * n + k] += dq_dopen_j * work[slope_row * n + j]


@compiled
def _gallery_flows(n, orv, Ps, cv, dp_tr, p, work):
    """Port flows of the gallery model: no direct port-to-port path, one chamber per valve side.

    The ORV's one spool has one supply gallery shared by every port open to supply and one return
    gallery; each MVS valve has its own. Fills the per-muscle rows that the plain orifice law fills
    (``_W_QS``, ``_W_QR``, ``_W_Q``, the n x n block and the spool, supply and ledger slopes).
    """
    for row in (_W_QS, _W_QR, _W_DQSDP, _W_DQSDS, _W_DQDPS, _W_DQDS, _W_DQRDP, _W_DQRDS):
        for i in range(n):
            work[row * n + i] = 0.0
    c_supply = p[L.P_GALLERY_SUPPLY]
    c_return = p[L.P_GALLERY_RETURN]
    groups = 1 if orv else n
    for g in range(groups):
        size = n if orv else 1
        first = 0 if orv else g  # the ORV's one gallery serves every port; each MVS valve its own
        # plain(): one compiled _gallery_side for both sides (a literal row index or flag would make two)
        _gallery_side(first, size, c_supply, Ps, plain(_W_S), plain(_W_DS), dp_tr, cv, n, work, plain(True))
        _gallery_side(first, size, c_return, 0.0, plain(_W_R), plain(_W_DR), dp_tr, cv, n, work, plain(False))
    for i in range(n):
        # a leak (a failed muscle) vents straight to the reservoir, beside its port
        leak = p[L.P_LEAK0 + i]
        if leak > 0.0:
            work[_W_QR * n + i] += leak * orifice_g(work[_W_P * n + i], dp_tr)
            slope = leak * orifice_g_slope(work[_W_P * n + i], dp_tr)
            work[_W_ROWS * n + i * n + i] -= slope
            work[_W_DQRDP * n + i] += slope
        work[_W_Q * n + i] = work[_W_QS * n + i] - work[_W_QR * n + i]


@compiled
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
    i_m = L.Y_FLUID0
    i_s = L.Y_FLUID0 + n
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

    # per-muscle scratch rows in ``work`` (offsets, not views: cheaper in the hot loop)
    o_P = _W_P * n
    o_dPdm = _W_DPDM * n
    o_dPdq = _W_DPDQ * n
    o_Q = _W_Q * n
    o_S = _W_S * n
    o_dS = _W_DS * n
    o_R = _W_R * n
    o_dR = _W_DR * n
    o_Qs = _W_QS * n
    o_Qr = _W_QR * n
    o_dQsdP = _W_DQSDP * n
    o_dQsds = _W_DQSDS * n
    o_dQdPs = _W_DQDPS * n
    o_dQds = _W_DQDS * n
    o_taut = _W_TAUT * n
    o_dQdP = _W_ROWS * n
    o_dQrdP = _W_DQRDP * n
    o_dQrds = _W_DQRDS * n
    o_LJ = _W_ROWS * n + n * n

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
            work[o_P + i] = bulk * math.log(m / Vb)
            work[o_dPdm + i] = bulk / m
            work[o_dPdq + i] = -bulk * Ab / Vb * dxb_dq
            work[o_taut + i] = 1.0
        else:
            work[o_P + i] = 0.0
            work[o_dPdm + i] = 0.0
            work[o_dPdq + i] = 0.0
            work[o_taut + i] = 0.0
        sumP += work[o_P + i]

    Ps = supply_pressure(y[i_g], p[L.P_PSI], p[L.P_VSI], p[L.P_PATM], p[L.P_GAS_ABS] > 0.5)
    dPs_dVg = supply_pressure_slope(y[i_g], p[L.P_PSI], p[L.P_VSI], p[L.P_PATM], p[L.P_GAS_ABS] > 0.5)

    # --- port flows ----------------------------------------------------------
    for k in range(n * n):
        work[o_dQdP + k] = 0.0
    for i in range(n):
        if orv:
            work[o_S + i], work[o_dS + i], work[o_R + i], work[o_dR + i] = orv_port_openings(y[i_s], i, width)
        else:
            work[o_S + i], work[o_dS + i], work[o_R + i], work[o_dR + i] = mvs_openings(y[i_s + i], width)
    if rule == L.RULE_GALLERY:
        _gallery_flows(n, orv, Ps, cv, dp_tr, p, work)
    for i in range(n):
        if rule == L.RULE_GALLERY:
            break
        gs = orifice_g(Ps - work[o_P + i], dp_tr)
        gs1 = orifice_g_slope(Ps - work[o_P + i], dp_tr)
        gr = orifice_g(work[o_P + i], dp_tr)
        gr1 = orifice_g_slope(work[o_P + i], dp_tr)
        work[o_Qs + i] = cv * work[o_S + i] * gs
        # venting: the port's reservoir opening plus a leak (a failed muscle), if any
        vent = cv * work[o_R + i] + p[L.P_LEAK0 + i]
        work[o_Qr + i] = vent * gr
        work[o_Q + i] = work[o_Qs + i] - work[o_Qr + i]
        work[o_dQsdP + i] = -cv * work[o_S + i] * gs1
        work[o_dQsds + i] = cv * work[o_dS + i] * gs
        work[o_dQdP + i * n + i] = work[o_dQsdP + i] - vent * gr1
        work[o_dQdPs + i] = cv * work[o_S + i] * gs1
        work[o_dQds + i] = work[o_dQsds + i] - cv * work[o_dR + i] * gr
        work[o_dQrdP + i] = vent * gr1
        work[o_dQrds + i] = cv * work[o_dR + i] * gr

    if orv and rule != L.RULE_NONE:
        for i in range(n):
            for j in range(i + 1, n):
                for chamber in range(2):
                    if chamber == 0:
                        c, dci, dcj = crossflow_opening(work[o_S + i], work[o_S + j], rule)
                        dc_ds = dci * work[o_dS + i] + dcj * work[o_dS + j]
                    else:
                        c, dci, dcj = crossflow_opening(work[o_R + i], work[o_R + j], rule)
                        dc_ds = dci * work[o_dR + i] + dcj * work[o_dR + j]
                    if c > 0.0:
                        gx = orifice_g(work[o_P + i] - work[o_P + j], dp_tr)
                        gx1 = cv * c * orifice_g_slope(work[o_P + i] - work[o_P + j], dp_tr)
                        qc = cv * c * gx
                        work[o_Q + i] -= qc
                        work[o_Q + j] += qc
                        work[o_dQdP + i * n + i] -= gx1
                        work[o_dQdP + i * n + j] += gx1
                        work[o_dQdP + j * n + i] += gx1
                        work[o_dQdP + j * n + j] -= gx1
                        work[o_dQds + i] -= cv * dc_ds * gx
                        work[o_dQds + j] += cv * dc_ds * gx

    for i in range(n):
        dy[i_m + i] = work[o_Q + i]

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
    # (one local per parameter, as for the muscles above: the same shape of lines, different parameters)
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
        q_out += work[o_Qs + i]
        q_vent += work[o_Qr + i]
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
        volume_rate += Ab * xb_rate if work[o_taut + i] > 0.5 else work[o_Q + i]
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
            if work[o_taut + i] < 0.5 and y[i_m + i] + 2.0 * lookahead * max(work[o_Q + i], 0.0) > Vb:
                work[o_dPdm + i] = bulk / Vb
                work[o_dPdq + i] = -bulk * Ab / Vb * dxb_dq
    for i in range(n):
        row = i_m + i
        dq_sum = 0.0
        for j in range(n):
            d = work[o_dQdP + i * n + j]
            jac[row, i_m + j] = d * work[o_dPdm + j]
            dq_sum += d * work[o_dPdq + j]
        jac[row, 0] = dq_sum
        jac[row, i_g] = work[o_dQdPs + i] * dPs_dVg
        if orv:
            jac[row, i_s] = work[o_dQds + i]
        else:
            jac[row, i_s + i] = work[o_dQds + i]

    if not load_pinned:
        jac[0, 1] = 1.0
        dA = active_area_slope(xb, l0, r0, a, b) * dxb_dq
        sum_dPdq = 0.0
        for j in range(n):
            jac[1, i_m + j] = Ab * lever * work[o_dPdm + j] / inertia
            sum_dPdq += work[o_dPdq + j]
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
        jac[i_g, i_m + i] = work[o_dQsdP + i] * work[o_dPdm + i]
        jac[i_g, 0] += work[o_dQsdP + i] * work[o_dPdq + i]
        dqdps_sum += work[o_dQdPs + i]
        if orv:
            jac[i_g, i_s] += work[o_dQsds + i]
        else:
            jac[i_g, i_s + i] = work[o_dQsds + i]
    jac[i_g, i_g] = (dqdps_sum - inflow_slope + relief_slope) * dPs_dVg

    # ledger rows: d(sum Qs)/dy, d(sum Qr)/dy, d(q_in)/dy, d(q_relief)/dy
    for k in range(N_LEDGER_ROWS * N):
        work[o_LJ + k] = 0.0
    o_sup = o_LJ
    o_ven = o_LJ + N
    o_pum = o_LJ + 2 * N
    o_rel = o_LJ + 3 * N
    for i in range(n):
        work[o_sup + i_m + i] = work[o_dQsdP + i] * work[o_dPdm + i]
        work[o_sup + 0] += work[o_dQsdP + i] * work[o_dPdq + i]
        work[o_ven + i_m + i] = work[o_dQrdP + i] * work[o_dPdm + i]
        work[o_ven + 0] += work[o_dQrdP + i] * work[o_dPdq + i]
        col = i_s if orv else i_s + i
        work[o_sup + col] += work[o_dQsds + i]
        work[o_ven + col] += work[o_dQrds + i]
    work[o_sup + i_g] = dqdps_sum * dPs_dVg
    if pump:
        work[o_pum + i_w] = p[L.P_DP]
    else:
        work[o_pum + i_g] = inflow_slope * dPs_dVg
    work[o_rel + i_g] = relief_slope * dPs_dVg
    if pump:
        jac[i_g, i_w] = -p[L.P_DP]
        jac[i_w, i_i] = p[L.P_KM] / p[L.P_JP]
        jac[i_w, i_g] = -p[L.P_DP] * dPs_dVg / p[L.P_JP]
        jac[i_i, i_w] = -p[L.P_KB] / p[L.P_LM]
        jac[i_i, i_i] = -p[L.P_RM] / p[L.P_LM]
    return status


@compiled
def muscle_pressures(y, p, out):
    """Gauge pressures of all muscles at state y (Pa), into ``out``; returns the supply pressure."""
    n = int(p[L.P_N_UNITS])
    xb = bundle_contraction(y[0], p[L.P_XB0], p[L.P_LEVER])
    l0 = p[L.P_L0]
    xb = min(max(xb, (p[L.P_EPS_MIN] + _EPS_MARGIN) * l0), (p[L.P_EPS_MAX] - _EPS_MARGIN) * l0)
    Vb = volume(xb, l0, p[L.P_R0], p[L.P_A], p[L.P_B])
    for i in range(n):
        m = y[L.Y_FLUID0 + i]
        out[i] = p[L.P_K] * math.log(m / Vb) if m > Vb else 0.0
    orv = int(p[L.P_VALVE_TYPE]) == L.VALVE_ORV
    ns = 1 if orv else n
    i_g = L.Y_FLUID0 + n + 3 * ns  # the gas volume follows the spool positions, velocities, hysteresis
    return supply_pressure(y[i_g], p[L.P_PSI], p[L.P_VSI], p[L.P_PATM], p[L.P_GAS_ABS] > 0.5)


def make_buffers(n_units: int, n_spools: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(dy, quad_rate, jac, work) arrays sized for one system."""
    N = L.state_size(n_units, n_spools)
    return np.zeros(N), np.zeros(L.N_QUAD), np.zeros((N, N)), np.zeros(work_size(n_units))


@njit(cache=True)  # allocates (its pressures): with numba's reference counting (orv_gym/compiled.py)
def stop_accelerations(y, u, p, out):
    """Unconstrained accelerations of the stop-limited coordinates, into ``out``.

    ``out[j]`` for spool j (0 in the prescribed mode), ``out[ns]`` for the load.
    The reference solver uses their sign to detect release from a stop.
    """
    n = int(p[L.P_N_UNITS])
    ns = 1 if int(p[L.P_VALVE_TYPE]) == L.VALVE_ORV else n
    i_s = L.Y_FLUID0 + n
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
