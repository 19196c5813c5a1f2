"""Fast path: compiled two-stage Rosenbrock (ROS2) substeps over a control period.

(Over 600 lines on purpose: every compiled piece of the fast path lives in
this one module, so that numba compiles and caches it as one unit and the
caller in ``envs/kernel.py`` imports a single place; the two integrator
loops share their stage and update helpers.)

ROS2 (Verwer, Spee, Blom & Hundsdorfer 1999), gamma = 1 + 1/sqrt(2)::

    W = I - gamma h J
    W k1 = f(y_n)
    W k2 = f(y_n + h k1) - 2 k1
    y_{n+1} = y_n + 3/2 h k1 + 1/2 h k2

It is L-stable with the exact Jacobian, and second order for *any* W (a
W-method). The second property is what we lean on: the Jacobian is analytic
and exact except that a slack muscle about to turn taut is linearized as taut
(``lookahead``), which keeps the step stable across the slack/taut kink, and
the energy-ledger rows are left out of W, which reduces their update to
``q += h/2 (g(y_n) + g(y_n + h k1))``; the volume ledgers keep their Jacobian
rows, so fluid volume is conserved to rounding. One LU of the small dense W per
substep, two right-hand-side evaluations, no Newton iteration.

After each substep, coordinates that crossed a mechanical stop are projected
onto it with their velocity into the stop removed (an inelastic stop).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..model import layout as L
from ..model.arm import bundle_contraction
from ..model.muscle import active_area, volume
from ..model.system import N_LEDGER_ROWS, evaluate, ledger_jacobian_offset, work_size
from ..model.valves import (
    TANH_SATURATION,
    dahl_rate,
    hysteresis_sign,
    spool_acceleration,
    spool_linear_response,
)
from ..params import STRAIN_MARGIN

GAMMA = 1.0 + 1.0 / math.sqrt(2.0)

STATUS_NONFINITE = L.STATUS_NON_FINITE


@njit(cache=True)
def lu_factor(a, piv):
    """In-place LU with partial pivoting of a small dense matrix (solved by :func:`_solve_w`)."""
    n = a.shape[0]
    for k in range(n):
        best = k
        big = abs(a[k, k])
        for r in range(k + 1, n):
            if abs(a[r, k]) > big:
                big = abs(a[r, k])
                best = r
        piv[k] = best
        if best != k:
            for c in range(n):
                tmp = a[k, c]
                a[k, c] = a[best, c]
                a[best, c] = tmp
        pivot = a[k, k]
        if pivot == 0.0:
            continue
        for r in range(k + 1, n):
            f = a[r, k] / pivot
            if f != 0.0:
                a[r, k] = f
                for c in range(k + 1, n):
                    a[r, c] -= f * a[k, c]
            else:
                a[r, k] = 0.0


@njit(cache=True)
def project_on_stops(y, p):
    """Inelastic mechanical stops: spool end stops and the bench load's rest stop."""
    n = int(p[L.P_N_UNITS])
    ns = 1 if int(p[L.P_VALVE_TYPE]) == L.VALVE_ORV else n
    i_s = 2 + n
    i_sv = i_s + ns
    i_h = i_sv + ns
    s_min = p[L.P_S_MIN]
    s_max = p[L.P_S_MAX]
    for j in range(ns):
        if y[i_s + j] > s_max:
            y[i_s + j] = s_max
            if y[i_sv + j] > 0.0:
                y[i_sv + j] = 0.0
        elif y[i_s + j] < s_min:
            y[i_s + j] = s_min
            if y[i_sv + j] < 0.0:
                y[i_sv + j] = 0.0
        # the Dahl state is bounded by construction; keep rounding from leaving [-1, 1]
        if y[i_h + j] > 1.0:
            y[i_h + j] = 1.0
        elif y[i_h + j] < -1.0:
            y[i_h + j] = -1.0
    if int(p[L.P_PLANT]) == L.PLANT_HANGING and y[0] < 0.0:
        y[0] = 0.0
        if y[1] < 0.0:
            y[1] = 0.0


@njit(cache=True)
def _factor_w(jac, h, n, ns, wrr, piv, wss):
    """Factor W = I - gamma h J using its block-triangular structure.

    The spools do not feel the hydraulics (no flow forces in the model), so in
    the ordering (rest, spools) W = [[W_rr, W_rs], [0, W_ss]] with W_ss
    block-diagonal, one 3 x 3 block per spool. W_rr (arm, muscles, power
    unit: n + 5 states) gets a dense LU; each spool block is inverted.
    """
    g = GAMMA * h
    i_s = 2 + n
    i_g = i_s + 3 * ns
    nr = n + 5
    for a in range(nr):
        ra = a if a < 2 + n else i_g + (a - 2 - n)
        for b in range(nr):
            rb = b if b < 2 + n else i_g + (b - 2 - n)
            wrr[a, b] = -g * jac[ra, rb]
        wrr[a, a] += 1.0
    lu_factor(wrr, piv)
    for j in range(ns):
        idx0 = i_s + j
        idx1 = i_s + ns + j
        idx2 = i_s + 2 * ns + j
        a00 = 1.0 - g * jac[idx0, idx0]
        a01 = -g * jac[idx0, idx1]
        a02 = -g * jac[idx0, idx2]
        a10 = -g * jac[idx1, idx0]
        a11 = 1.0 - g * jac[idx1, idx1]
        a12 = -g * jac[idx1, idx2]
        a20 = -g * jac[idx2, idx0]
        a21 = -g * jac[idx2, idx1]
        a22 = 1.0 - g * jac[idx2, idx2]
        c00 = a11 * a22 - a12 * a21
        c01 = a02 * a21 - a01 * a22
        c02 = a01 * a12 - a02 * a11
        det = a00 * c00 + a10 * c01 + a20 * c02
        inv = 1.0 / det
        wss[j, 0] = c00 * inv
        wss[j, 1] = c01 * inv
        wss[j, 2] = c02 * inv
        wss[j, 3] = (a12 * a20 - a10 * a22) * inv
        wss[j, 4] = (a00 * a22 - a02 * a20) * inv
        wss[j, 5] = (a02 * a10 - a00 * a12) * inv
        wss[j, 6] = (a10 * a21 - a11 * a20) * inv
        wss[j, 7] = (a01 * a20 - a00 * a21) * inv
        wss[j, 8] = (a00 * a11 - a01 * a10) * inv


@njit(cache=True)
def _solve_w(jac, h, n, ns, wrr, piv, wss, x, tmp, spool_known=False):
    """Solve W x_new = x in place: spool blocks first, then the rest (LU written out).

    ``spool_known``: the spool entries of x are given (not solved for) and
    only couple into the rest.
    """
    g = GAMMA * h
    i_s = 2 + n
    nr = n + 5
    for j in range(0 if spool_known else ns):
        idx0 = i_s + j
        idx1 = idx0 + ns
        idx2 = idx1 + ns
        b0 = x[idx0]
        b1 = x[idx1]
        b2 = x[idx2]
        x[idx0] = wss[j, 0] * b0 + wss[j, 1] * b1 + wss[j, 2] * b2
        x[idx1] = wss[j, 3] * b0 + wss[j, 4] * b1 + wss[j, 5] * b2
        x[idx2] = wss[j, 6] * b0 + wss[j, 7] * b1 + wss[j, 8] * b2
    for a in range(nr):
        ra = a if a < i_s else a + 3 * ns
        acc = x[ra]
        # - W_rs x_s = + gamma h J_rs x_s; only the spool positions couple in
        for j in range(ns):
            acc += g * jac[ra, i_s + j] * x[i_s + j]
        tmp[a] = acc
    for k in range(nr):
        pk = int(piv[k])
        if pk != k:
            t = tmp[k]
            tmp[k] = tmp[pk]
            tmp[pk] = t
    for r in range(1, nr):
        acc = tmp[r]
        for c in range(r):
            acc -= wrr[r, c] * tmp[c]
        tmp[r] = acc
    for r in range(nr - 1, -1, -1):
        acc = tmp[r]
        for c in range(r + 1, nr):
            acc -= wrr[r, c] * tmp[c]
        tmp[r] = acc / wrr[r, r]
    for a in range(nr):
        ra = a if a < i_s else a + 3 * ns
        x[ra] = tmp[a]


@njit(cache=True)
def _error_norm(y, e, p, scale, n):
    """Max-norm of the (filtered) local error estimate ``e`` against ``scale``.

    A taut muscle's fluid volume is judged by the pressure error it implies,
    dP = (K/m) dm + (dP/dq) dq, against ``scale[m_i]`` read as a pressure (Pa):
    a fluid-volume error that moves with the bundle (the slow manifold) is an
    angle error, already judged as such, not a pressure error. A slack
    muscle's volume is judged as volume, against ``scale[N]`` (m^3).
    """
    N = y.shape[0]
    l0 = p[L.P_L0]
    xb = bundle_contraction(y[0], p[L.P_XB0], p[L.P_LEVER])
    xb = min(max(xb, (p[L.P_EPS_MIN] + STRAIN_MARGIN) * l0), (p[L.P_EPS_MAX] - STRAIN_MARGIN) * l0)
    vb = volume(xb, l0, p[L.P_R0], p[L.P_A], p[L.P_B])
    ab = active_area(xb, l0, p[L.P_R0], p[L.P_A], p[L.P_B])
    bulk = p[L.P_K]
    err = 0.0
    for r in range(N):
        if 2 <= r < 2 + n:
            m = y[r]
            if m > vb:
                e_r = abs(bulk / m * e[r] - bulk * ab / vb * p[L.P_LEVER] * e[0]) / scale[r]
            else:
                e_r = abs(e[r]) / scale[N]
        else:
            e_r = abs(e[r]) / scale[r]
        if not (e_r <= err):  # also catches NaN
            err = e_r
    return err


@njit(cache=True)
def _ros2_step(y, u, h, p, f0, k1, k2, ystage, g0, g1, jac, wrr, piv, wss, tmp, work):
    """One ROS2 step of size h from y: fills k1, k2 (state) and g0, g1 (ledger rates)."""
    N = y.shape[0]
    n = int(p[L.P_N_UNITS])
    ns = 1 if int(p[L.P_VALVE_TYPE]) == L.VALVE_ORV else n
    status = evaluate(y, u, p, f0, g0, jac, True, h, work)
    _factor_w(jac, h, n, ns, wrr, piv, wss)
    for r in range(N):
        k1[r] = f0[r]
    _solve_w(jac, h, n, ns, wrr, piv, wss, k1, tmp)
    for r in range(N):
        ystage[r] = y[r] + h * k1[r]
    # want_jac=False leaves jac alone: _solve_w still needs it for k2
    evaluate(ystage, u, p, k2, g1, jac, False, 0.0, work)
    for r in range(N):
        k2[r] -= 2.0 * k1[r]
    _solve_w(jac, h, n, ns, wrr, piv, wss, k2, tmp)
    return status



@njit(cache=True)
def _advance_state_and_ledgers(y, quad, k1, k2, g0, g1, work, o_lj, h, N):
    """The ROS2 update of the state and the ledgers from the two stages of one substep.

    The energy ledgers (no Jacobian rows in W) take the trapezoidal rule on the
    stage values; the volume ledgers take the same Rosenbrock stages as the
    state, their Jacobian rows included, so that sum(m) - V_supply + V_vent and
    V_gas - V_supply + V_pump - V_relief are conserved to rounding.
    """
    for r in range(L.N_QUAD):
        if not (L.QD_V_SUPPLY <= r < L.QD_V_SUPPLY + N_LEDGER_ROWS):
            quad[r] += 0.5 * h * (g0[r] + g1[r])
    gh = GAMMA * h
    for r in range(N_LEDGER_ROWS):
        row = o_lj + r * N
        d1 = 0.0
        d2 = 0.0
        for c in range(N):
            d1 += work[row + c] * k1[c]
            d2 += work[row + c] * k2[c]
        kl1 = g0[L.QD_V_SUPPLY + r] + gh * d1
        kl2 = g1[L.QD_V_SUPPLY + r] - 2.0 * kl1 + gh * d2
        quad[L.QD_V_SUPPLY + r] += h * (1.5 * kl1 + 0.5 * kl2)
    for r in range(N):
        y[r] += h * (1.5 * k1[r] + 0.5 * k2[r])

@njit(cache=True)
def advance(y, quad, u, dt, h_max, h_first, p, scale, ws, jac, wrr, piv, wss):
    """Advance state ``y`` and ledgers ``quad`` by ``dt`` with inputs ``u`` held; in place.

    Substeps are at most ``h_max`` and adapted below it by the embedded
    first-order estimate ``h/2 (k1 + k2)`` (linearly implicit Euler vs ROS2),
    filtered through W^-1 and measured against ``scale`` (absolute tolerance
    per state) in the max norm. The spool's fast transient after an input
    change is where small steps are needed; elsewhere the steps sit at
    ``h_max``. ``h_first[0]`` carries the first substep size from one control
    period to the next.

    Scratch: ``ws`` of length >= :func:`workspace_size`, ``jac`` N x N, ``wrr``
    (n+5) x (n+5), ``piv`` (int64 or float64) of length n+5, ``wss`` (n_spools, 9).
    Returns (worst status seen: 0 ok, 1 muscle strain out of range, 2
    non-finite state; number of substeps taken).
    """
    N = y.shape[0]
    n = int(p[L.P_N_UNITS])
    ns = 1 if int(p[L.P_VALVE_TYPE]) == L.VALVE_ORV else n
    f0 = ws[0:N]
    k1 = ws[N:2 * N]
    k2 = ws[2 * N:3 * N]
    ystage = ws[3 * N:4 * N]
    tmp = ws[4 * N:5 * N]
    g0 = ws[5 * N:5 * N + L.N_QUAD]
    g1 = ws[5 * N + L.N_QUAD:5 * N + 2 * L.N_QUAD]
    work = ws[5 * N + 2 * L.N_QUAD:]
    h_min = dt * 1e-6
    status = 0
    t = 0.0
    h = min(h_first[0], h_max, dt)
    first = True
    steps = 0
    while t < dt * (1.0 - 1e-12):
        h = min(h, dt - t)
        st = _ros2_step(y, u, h, p, f0, k1, k2, ystage, g0, g1, jac, wrr, piv, wss, tmp, work)
        # Shampine's filtered estimate W^-1 (y_ros2 - y_euler): stiff components
        # whose local errors the L-stable step damps at once do not shrink h
        for r in range(N):
            ystage[r] = 0.5 * h * (k1[r] + k2[r])
        _solve_w(jac, h, n, ns, wrr, piv, wss, ystage, tmp)
        err = _error_norm(y, ystage, p, scale, n)
        if err > 1.0 and h > h_min:
            h = max(h * max(0.2, 0.9 / math.sqrt(err)), h_min)
            continue
        if st > status:
            status = st
        # the volume ledgers take the same Rosenbrock stages as the state, their
        # Jacobian rows included, so that sum(m) - V_supply + V_vent and
        # V_gas - V_supply + V_pump - V_relief are conserved to rounding
        o_lj = ledger_jacobian_offset(n)
        _advance_state_and_ledgers(y, quad, k1, k2, g0, g1, work, o_lj, h, N)
        project_on_stops(y, p)
        t += h
        steps += 1
        if first:
            h_first[0] = h
            first = False
        grow = 2.0 if err < 0.0625 else 0.9 / math.sqrt(err)
        h = min(h * grow, h_max)
    for r in range(N):
        if not math.isfinite(y[r]):
            return STATUS_NONFINITE, steps
    return status, steps


@njit(cache=True)
def _spool_rhs(s, v, hh, u, p, f, jm):
    """One dynamic spool: f = (s', v', h') and its 3 x 3 Jacobian ``jm`` (row-major), pinned on a stop."""
    wv = p[L.P_WV]
    dv = p[L.P_DV]
    width = p[L.P_XMAX]
    fhs = p[L.P_FHS]
    dahl = int(p[L.P_HYST_MODEL]) == L.HYST_DAHL
    travel = p[L.P_HYST_TRAVEL]
    sg, dsg = hysteresis_sign(v, hh, dahl, p[L.P_HYST_VELOCITY])
    a = spool_acceleration(s, v, sg, u, wv, dv, p[L.P_KV], width, fhs)
    hd = dahl_rate(v, hh, travel) if dahl else 0.0
    for k in range(9):
        jm[k] = 0.0
    if (s >= p[L.P_S_MAX] and v >= 0.0 and a >= 0.0) or (s <= p[L.P_S_MIN] and v <= 0.0 and a <= 0.0):
        f[0] = 0.0
        f[1] = 0.0
        f[2] = 0.0
        return
    f[0] = v
    f[1] = a
    f[2] = hd
    jm[1] = 1.0
    jm[3] = -wv * wv
    jm[4] = -2.0 * dv * wv - wv * wv * fhs * width * dsg
    if dahl:
        jm[5] = -wv * wv * fhs * width
        sgn = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
        jm[7] = (1.0 - hh * sgn) / travel
        jm[8] = -abs(v) / travel


@njit(cache=True)
def _inv3(jm, g, w):
    """w = (I - g J)^-1 for the 3 x 3 row-major ``jm``."""
    a00 = 1.0 - g * jm[0]
    a01 = -g * jm[1]
    a02 = -g * jm[2]
    a10 = -g * jm[3]
    a11 = 1.0 - g * jm[4]
    a12 = -g * jm[5]
    a20 = -g * jm[6]
    a21 = -g * jm[7]
    a22 = 1.0 - g * jm[8]
    c00 = a11 * a22 - a12 * a21
    c01 = a02 * a21 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    inv = 1.0 / (a00 * c00 + a10 * c01 + a20 * c02)
    w[0] = c00 * inv
    w[1] = c01 * inv
    w[2] = c02 * inv
    w[3] = (a12 * a20 - a10 * a22) * inv
    w[4] = (a00 * a22 - a02 * a20) * inv
    w[5] = (a02 * a10 - a00 * a12) * inv
    w[6] = (a10 * a21 - a11 * a20) * inv
    w[7] = (a01 * a20 - a00 * a21) * inv
    w[8] = (a00 * a11 - a01 * a10) * inv


@njit(cache=True)
def _mul3(w, x0, x1, x2, out):
    out[0] = w[0] * x0 + w[1] * x1 + w[2] * x2
    out[1] = w[3] * x0 + w[4] * x1 + w[5] * x2
    out[2] = w[6] * x0 + w[7] * x1 + w[8] * x2


@njit(cache=True)
def spool_advance(state, u, H, p, sc, h_sp, sw):
    """Advance one dynamic spool (s, s', h) in ``state`` by H with the command u held, in place.

    Its own adaptive ROS2 substeps (3 x 3, closed-form inverse), error
    against the spool scales ``sc`` (3), end stops projected after each
    substep. ``h_sp[0]`` carries the substep size between calls. ``sw``:
    scratch of length >= 33. Returns the number of substeps.
    """
    f = sw[0:3]
    jm = sw[3:12]
    w = sw[12:21]
    k1 = sw[21:24]
    k2 = sw[24:27]
    st = sw[27:30]
    e = sw[30:33]
    s_min = p[L.P_S_MIN]
    s_max = p[L.P_S_MAX]
    t = 0.0
    h = min(h_sp[0], H)
    h_min = H * 1e-9
    steps = 0
    while t < H * (1.0 - 1e-12):
        h = min(h, H - t)
        _spool_rhs(state[0], state[1], state[2], u, p, f, jm)
        _inv3(jm, GAMMA * h, w)
        _mul3(w, f[0], f[1], f[2], k1)
        for r in range(3):
            st[r] = state[r] + h * k1[r]
        _spool_rhs(st[0], st[1], st[2], u, p, f, jm)  # jm is not needed again: w holds W^-1
        _mul3(w, f[0] - 2.0 * k1[0], f[1] - 2.0 * k1[1], f[2] - 2.0 * k1[2], k2)
        _mul3(w, 0.5 * h * (k1[0] + k2[0]), 0.5 * h * (k1[1] + k2[1]), 0.5 * h * (k1[2] + k2[2]), e)
        err = 0.0
        for r in range(3):
            er = abs(e[r]) / sc[r]
            if not (er <= err):
                err = er
        if err > 1.0 and h > h_min:
            h = max(h * max(0.2, 0.9 / math.sqrt(err)), h_min)
            continue
        for r in range(3):
            state[r] += h * (1.5 * k1[r] + 0.5 * k2[r])
        if state[0] > s_max:
            state[0] = s_max
            if state[1] > 0.0:
                state[1] = 0.0
        elif state[0] < s_min:
            state[0] = s_min
            if state[1] < 0.0:
                state[1] = 0.0
        if state[2] > 1.0:
            state[2] = 1.0
        elif state[2] < -1.0:
            state[2] = -1.0
        t += h
        steps += 1
        h_sp[0] = h
        grow = 2.0 if err < 0.0625 else 0.9 / math.sqrt(err)
        h = min(h * grow, H)
    # the next call starts from the last size that was not cut short by the end of the interval
    return steps


@njit(cache=True)
def _known_spool_stages(y, u, h, p, f0, k1, k2, ystage, sp, g1, jac, wrr, piv, wss, tmp, work, n, ns, i_s):
    """The two ROS2 stages of a substep with the spools a known input (their states at t + h in ``sp``).

    ROS2 for the system augmented by time: the spool stage derivatives are
    their rates at t (k1) and minus them (k2), the second stage sees the
    spools at t + h. Leaves the unfiltered error estimate, spools zeroed, in
    ``ystage``; ``f0`` and the factored W of the substep's start are inputs.
    """
    N = y.shape[0]
    for r in range(N):
        k1[r] = f0[r]
    _solve_w(jac, h, n, ns, wrr, piv, wss, k1, tmp, True)
    for r in range(N):
        ystage[r] = y[r] + h * k1[r]
    _put_spools(ystage, sp, i_s, ns)
    evaluate(ystage, u, p, k2, g1, jac, False, 0.0, work)
    for r in range(N):
        k2[r] -= 2.0 * k1[r]
    for r in range(i_s, i_s + 3 * ns):
        k2[r] = -f0[r]
    _solve_w(jac, h, n, ns, wrr, piv, wss, k2, tmp, True)
    for r in range(N):
        ystage[r] = 0.5 * h * (k1[r] + k2[r])
    for r in range(i_s, i_s + 3 * ns):
        ystage[r] = 0.0


@njit(cache=True)
def _put_spools(y, sp, i_s, ns):
    """Spool states (s, s', h per spool, in ``sp``) into the state vector's spool blocks."""
    for j in range(ns):
        y[i_s + j] = sp[3 * j]
        y[i_s + ns + j] = sp[3 * j + 1]
        y[i_s + 2 * ns + j] = sp[3 * j + 2]


@njit(cache=True)
def advance_known_spool(y, quad, u, dt, h_max, h_first, p, scale, ws, jac, wrr, piv, wss):
    """:func:`advance` with the spools integrated apart and fed to ROS2 as a known input.

    The spools do not feel the hydraulics, so over each substep [t, t + h] of
    the rest (arm, muscles, power unit) they are integrated on their own
    (:func:`spool_advance`, small 3 x 3 substeps with their own error
    control) and enter the rest's ROS2 step as a known function of time: the
    step is ROS2 for the system augmented by time, so the stage derivatives
    of the spool states are their exact rates at t (k1) and minus them (k2),
    the second stage sees the spool at t + h, and the substep is accepted on
    the error of the rest alone. Same scratch and return value as :func:`advance`.

    Not the default: measured slower and less accurate under random actions
    (``benchmarks/agreement.py``, docs/model.md §9); kept as the measured
    alternative. Its step-size control repeats :func:`advance`'s few lines on
    purpose, so that the default loop stays free of the variant's branches.
    """
    N = y.shape[0]
    n = int(p[L.P_N_UNITS])
    ns = 1 if int(p[L.P_VALVE_TYPE]) == L.VALVE_ORV else n
    i_s = 2 + n
    f0 = ws[0:N]
    k1 = ws[N:2 * N]
    k2 = ws[2 * N:3 * N]
    ystage = ws[3 * N:4 * N]
    tmp = ws[4 * N:5 * N]
    g0 = ws[5 * N:5 * N + L.N_QUAD]
    g1 = ws[5 * N + L.N_QUAD:5 * N + 2 * L.N_QUAD]
    o = ws.shape[0] - (8 * ns + 36)  # the spool scratch is the workspace's tail
    work = ws[5 * N + 2 * L.N_QUAD:o]
    sp = ws[o:o + 3 * ns]  # spool states at t + h
    sc = ws[o + 3 * ns:o + 6 * ns]
    h_sp = ws[o + 6 * ns:o + 7 * ns]
    h_try = ws[o + 7 * ns:o + 8 * ns]
    sw = ws[o + 8 * ns:o + 8 * ns + 33]
    spst = ws[o + 8 * ns + 33:o + 8 * ns + 36]
    for j in range(ns):
        sc[3 * j] = scale[i_s + j]
        sc[3 * j + 1] = scale[i_s + ns + j]
        sc[3 * j + 2] = scale[i_s + 2 * ns + j]
        h_sp[j] = dt * 1e-2  # the same start in every control period (deterministic whatever came before)
    h_min = dt * 1e-6
    status = 0
    t = 0.0
    h = min(h_first[0], h_max, dt)
    first = True
    steps = 0
    o_lj = ledger_jacobian_offset(n)
    while t < dt * (1.0 - 1e-12):
        h = min(h, dt - t)
        st = evaluate(y, u, p, f0, g0, jac, True, h, work)
        _factor_w(jac, h, n, ns, wrr, piv, wss)
        # the spools over [t, t + h], from the same starting substep size on every try
        for j in range(ns):
            spst[0] = y[i_s + j]
            spst[1] = y[i_s + ns + j]
            spst[2] = y[i_s + 2 * ns + j]
            h_try[j] = h_sp[j]
            spool_advance(spst, u[j], h, p, sc[3 * j:3 * j + 3], h_try[j:j + 1], sw)
            sp[3 * j] = spst[0]
            sp[3 * j + 1] = spst[1]
            sp[3 * j + 2] = spst[2]
        _known_spool_stages(y, u, h, p, f0, k1, k2, ystage, sp, g1, jac, wrr, piv, wss, tmp, work, n, ns, i_s)
        _solve_w(jac, h, n, ns, wrr, piv, wss, ystage, tmp, True)
        err = _error_norm(y, ystage, p, scale, n)
        if err > 1.0 and h > h_min:
            h = max(h * max(0.2, 0.9 / math.sqrt(err)), h_min)
            continue
        if st > status:
            status = st
        _advance_state_and_ledgers(y, quad, k1, k2, g0, g1, work, o_lj, h, N)
        _put_spools(y, sp, i_s, ns)
        for j in range(ns):
            h_sp[j] = h_try[j]
        project_on_stops(y, p)
        t += h
        steps += 1
        if first:
            h_first[0] = h
            first = False
        grow = 2.0 if err < 0.0625 else 0.9 / math.sqrt(err)
        h = min(h * grow, h_max)
    for r in range(N):
        if not math.isfinite(y[r]):
            return STATUS_NONFINITE, steps
    return status, steps


@njit(cache=True)
def _spool_substep(state, u, h, p, sc, sw, out):
    """One 3 x 3 ROS2 substep of a dynamic spool from ``state`` into ``out``; returns its error norm."""
    f = sw[0:3]
    jm = sw[3:12]
    w = sw[12:21]
    k1 = sw[21:24]
    k2 = sw[24:27]
    st = sw[27:30]
    e = sw[30:33]
    _spool_rhs(state[0], state[1], state[2], u, p, f, jm)
    _inv3(jm, GAMMA * h, w)
    _mul3(w, f[0], f[1], f[2], k1)
    for r in range(3):
        st[r] = state[r] + h * k1[r]
    _spool_rhs(st[0], st[1], st[2], u, p, f, jm)
    _mul3(w, f[0] - 2.0 * k1[0], f[1] - 2.0 * k1[1], f[2] - 2.0 * k1[2], k2)
    _mul3(w, 0.5 * h * (k1[0] + k2[0]), 0.5 * h * (k1[1] + k2[1]), 0.5 * h * (k1[2] + k2[2]), e)
    err = 0.0
    for r in range(3):
        er = abs(e[r]) / sc[r]
        if not (er <= err):
            err = er
        out[r] = state[r] + h * (1.5 * k1[r] + 0.5 * k2[r])
    return err


@njit(cache=True)
def _clamp_spool(state, s_min, s_max):
    """Inelastic end stops and the Dahl state's bounds, as :func:`project_on_stops`."""
    if state[0] > s_max:
        state[0] = s_max
        if state[1] > 0.0:
            state[1] = 0.0
    elif state[0] < s_min:
        state[0] = s_min
        if state[1] < 0.0:
            state[1] = 0.0
    if state[2] > 1.0:
        state[2] = 1.0
    elif state[2] < -1.0:
        state[2] = -1.0


@njit(cache=True)
def _saturated_motion(s, v, v_sign, v_sat, s_min, s_max):
    """The linear piece holds: moving the same way faster than the saturation speed, off the stops."""
    return v * v_sign > v_sat and s_min < s < s_max


@njit(cache=True)
def spool_exact_advance(state, u, H, p, sc, h_start, sw):
    """Advance one dynamic spool (s, s', h) by H with the command u held, in place.

    Exact while the tanh model's hysteresis term is saturated (|s'| >
    ``TANH_SATURATION`` v_h, where the model itself returns +-1 exactly): the
    spool equation is then linear with a constant forcing and
    :func:`~orv_gym.model.valves.spool_linear_response` steps it in closed
    form, to the end of H or to the instant (bisection) it reaches a stop or
    slows below the saturation speed. Pinned on a stop and pushed into it, the
    spool stays there for the rest of H (its acceleration is constant while
    pinned). Elsewhere (creeping near rest, reversing, the Dahl model) it takes
    adaptive 3 x 3 ROS2 substeps against ``sc``, the first of size ``h_start``.
    ``sw``: scratch of length >= 36. Returns the number of ROS2 substeps.
    """
    wv = p[L.P_WV]
    dv = p[L.P_DV]
    width = p[L.P_XMAX]
    fhs = p[L.P_FHS]
    s_min = p[L.P_S_MIN]
    s_max = p[L.P_S_MAX]
    dahl = int(p[L.P_HYST_MODEL]) == L.HYST_DAHL
    v_sat = TANH_SATURATION * p[L.P_HYST_VELOCITY]
    target = p[L.P_KV] * u / 100.0 * width
    trial = sw[33:36]
    t = 0.0
    h = min(h_start, H)
    h_min = H * 1e-9
    steps = 0
    while t < H * (1.0 - 1e-12):
        rem = H - t
        s = state[0]
        v = state[1]
        # at rest the tanh term is 0; the Dahl state is then frozen (dh/dt = 0)
        push = target - s - (fhs * width * state[2] if dahl else 0.0)
        if v == 0.0 and ((s >= s_max and push >= 0.0) or (s <= s_min and push <= 0.0)):
            break  # pinned on a stop for the rest of H: nothing moves the spool while it is there
        if not dahl and abs(v) > v_sat and s_min < s < s_max:
            v_sign = 1.0 if v > 0.0 else -1.0
            s_eq = target - fhs * width * v_sign
            s1, v1 = spool_linear_response(s, v, s_eq, wv, dv, rem)
            sm, vm = spool_linear_response(s, v, s_eq, wv, dv, 0.5 * rem)
            if _saturated_motion(s1, v1, v_sign, v_sat, s_min, s_max) and _saturated_motion(
                    sm, vm, v_sign, v_sat, s_min, s_max):
                state[0] = s1
                state[1] = v1
                break
            # the first instant the linear piece stops holding, to 1e-3 of the spool's
            # time scale 1 / wv: overshooting that far below the saturation speed changes
            # it by ~1e-3, where tanh is still 1 to 1e-16
            lo = 0.0
            hi = rem
            while hi - lo > 1e-3 / wv:
                mid = 0.5 * (lo + hi)
                sm, vm = spool_linear_response(s, v, s_eq, wv, dv, mid)
                if _saturated_motion(sm, vm, v_sign, v_sat, s_min, s_max):
                    lo = mid
                else:
                    hi = mid
            s1, v1 = spool_linear_response(s, v, s_eq, wv, dv, hi)
            state[0] = s1
            state[1] = v1
            _clamp_spool(state, s_min, s_max)
            t += hi
            continue
        h = min(h, rem)
        err = _spool_substep(state, u, h, p, sc, sw, trial)
        if err > 1.0 and h > h_min:
            h = max(h * max(0.2, 0.9 / math.sqrt(err)), h_min)
            continue
        for r in range(3):
            state[r] = trial[r]
        _clamp_spool(state, s_min, s_max)
        t += h
        steps += 1
        grow = 2.0 if err < 0.0625 else 0.9 / math.sqrt(err)
        h = min(h * grow, H)
    return steps


@njit(cache=True)
def _next_port_edge(s0, s1, width, lo_edge, hi_edge):
    """The first port edge (a multiple of the port width in [lo_edge, hi_edge]) strictly past s0 towards s1, or NaN.

    ORV port k's supply opening clip(s - 2 k w, 0, w) and reservoir opening
    clip(2 k w - s, 0, w) (and the cross-flow openings built from them) have
    their kinks at multiples of w; so do the MVS's at -w, 0, w.
    """
    if s1 > s0:
        e = (math.floor(s0 / width) + 1.0) * width
        if e < s1 and lo_edge <= e <= hi_edge:
            return e
    elif s1 < s0:
        e = (math.ceil(s0 / width) - 1.0) * width
        if e > s1 and lo_edge <= e <= hi_edge:
            return e
    return math.nan


@njit(cache=True)
def _spool_at(y, u_j, tau, p, sc_j, sw, j, ns, i_s, out):
    """Spool j's state ``tau`` after the state ``y`` (exact where linear), into ``out`` (3)."""
    out[0] = y[i_s + j]
    out[1] = y[i_s + ns + j]
    out[2] = y[i_s + 2 * ns + j]
    # every call starts its ROS2 substeps (where the spool is not linear) from the same size:
    # a try's spool does not depend on the tries before it
    spool_exact_advance(out, u_j, tau, p, sc_j, tau, sw)


@njit(cache=True)
def _time_to_edge(y, u_j, h, j, edge, p, sc_j, sw, ns, i_s, buf):
    """When in (0, h] spool j reaches ``edge``: Illinois regula falsi on the exact spool, the far side's end.

    Stops when the far-side end is within 1e-7 of the port width past the
    edge (the step's kink error is then negligible) or the bracket within
    1e-6 h.
    """
    width = p[L.P_XMAX]
    g_lo = y[i_s + j] - edge
    t_lo = 0.0
    t_hi = h
    _spool_at(y, u_j, h, p, sc_j, sw, j, ns, i_s, buf)
    g_hi = buf[0] - edge
    side = 0
    for _ in range(40):
        if t_hi - t_lo <= 1e-6 * h or abs(g_hi) <= 1e-7 * width:
            break
        tm = (t_lo * g_hi - t_hi * g_lo) / (g_hi - g_lo)
        if not (t_lo < tm < t_hi):
            tm = 0.5 * (t_lo + t_hi)
        _spool_at(y, u_j, tm, p, sc_j, sw, j, ns, i_s, buf)
        gm = buf[0] - edge
        if gm == 0.0:
            return tm
        if gm * g_hi > 0.0:
            t_hi = tm
            g_hi = gm
            if side == 1:
                g_lo *= 0.5
            side = 1
        else:
            t_lo = tm
            g_lo = gm
            if side == -1:
                g_hi *= 0.5
            side = -1
    return t_hi


@njit(cache=True)
def _error_norm_volumes(e, scale, n, i_s, ns):
    """Max-norm of the (unfiltered) error estimate on the arm, the fluid volumes and the power unit.

    Not the spools (exact, or error-controlled on their own) and not the
    pressures: every muscle's fluid volume, taut or slack, is judged as a
    volume against ``scale[N]`` (m^3). A taut muscle's stiff pressure follows
    its volume, and the L-stable step settles it; what the arm feels in the
    long run is how much fluid went where. Unfiltered (no W^-1): the filter
    hides the error of fluid that a stiff pressure mode carries from one
    muscle to another (a cross-flow, or a taut muscle and a slack one on one
    supply chamber), measured in the agreement runs as most of the error.
    """
    N = e.shape[0]
    err = 0.0
    for r in range(N):
        if i_s <= r < i_s + 3 * ns:
            continue
        e_r = abs(e[r]) / (scale[N] if 2 <= r < 2 + n else scale[r])
        if not (e_r <= err):  # also catches NaN
            err = e_r
    return err


@njit(cache=True)
def advance_exact_spool(y, quad, u, dt, h_max, h_first, p, scale, ws, jac, wrr, piv, wss):
    """:func:`advance` with exact spools, substeps that end at port edges, and error control off the spools.

    * The spools do not feel the hydraulics; each is stepped by
      :func:`spool_exact_advance` (closed form while its hysteresis term is
      saturated) and enters the rest's ROS2 step as a known function of time,
      as in :func:`advance_known_spool` (ROS2 for the system augmented by
      time: spool stage derivatives +-its rate at t, the second stage sees the
      spool at t + h, the step keeps its order with this W).
    * A substep that would carry a spool across a port edge (a kink of the
      flow law in the spool position) is cut to end just past it: the
      second-order step is then used only where the flows are smooth.
    * The step is accepted on the unfiltered error of the arm, the fluid
      volumes and the power unit (:func:`_error_norm_volumes`, scales from
      :func:`error_scale` with ``method="exact_spool"``): not the spools and
      not the pressures, which the L-stable step settles.

    Same scratch and return value as :func:`advance`.
    """
    N = y.shape[0]
    n = int(p[L.P_N_UNITS])
    orv = int(p[L.P_VALVE_TYPE]) == L.VALVE_ORV
    ns = 1 if orv else n
    i_s = 2 + n
    width = p[L.P_XMAX]
    lo_edge = -width
    hi_edge = (2.0 * (n - 1) + 1.0) * width if orv else width
    f0 = ws[0:N]
    k1 = ws[N:2 * N]
    k2 = ws[2 * N:3 * N]
    ystage = ws[3 * N:4 * N]
    tmp = ws[4 * N:5 * N]
    g0 = ws[5 * N:5 * N + L.N_QUAD]
    g1 = ws[5 * N + L.N_QUAD:5 * N + 2 * L.N_QUAD]
    o = ws.shape[0] - _spool_tail_size(ns)
    work = ws[5 * N + 2 * L.N_QUAD:o]
    sp = ws[o:o + 3 * ns]  # spool states at t + h
    sc = ws[o + 3 * ns:o + 6 * ns]
    buf = ws[o + 6 * ns:o + 6 * ns + 3]
    sw = ws[o + 6 * ns + 3:o + 6 * ns + 39]
    for j in range(ns):
        sc[3 * j] = scale[i_s + j]
        sc[3 * j + 1] = scale[i_s + ns + j]
        sc[3 * j + 2] = scale[i_s + 2 * ns + j]
    h_min = dt * 1e-6
    status = 0
    t = 0.0
    h_ctrl = min(h_first[0], h_max, dt)
    first = True
    steps = 0
    o_lj = ledger_jacobian_offset(n)
    while t < dt * (1.0 - 1e-12):
        h = min(h_ctrl, dt - t)
        for j in range(ns):
            _spool_at(y, u[j], h, p, sc[3 * j:3 * j + 3], sw, j, ns, i_s, sp[3 * j:3 * j + 3])
        # end the substep just past the first port edge any spool crosses
        h_edge = h
        j_edge = -1
        for j in range(ns):
            e = _next_port_edge(y[i_s + j], sp[3 * j], width, lo_edge, hi_edge)
            if e == e:  # not NaN
                te = _time_to_edge(y, u[j], h, j, e, p, sc[3 * j:3 * j + 3], sw, ns, i_s, buf)
                if te < h_edge:
                    h_edge = te
                    j_edge = j
        limited = j_edge >= 0 or h < h_ctrl
        if j_edge >= 0:
            h = h_edge
            for j in range(ns):
                _spool_at(y, u[j], h, p, sc[3 * j:3 * j + 3], sw, j, ns, i_s, sp[3 * j:3 * j + 3])
        st = evaluate(y, u, p, f0, g0, jac, True, h, work)
        _factor_w(jac, h, n, ns, wrr, piv, wss)
        _known_spool_stages(y, u, h, p, f0, k1, k2, ystage, sp, g1, jac, wrr, piv, wss, tmp, work, n, ns, i_s)
        err = _error_norm_volumes(ystage, scale, n, i_s, ns)
        if err > 1.0 and h > h_min:
            h_ctrl = max(h * max(0.2, 0.9 / math.sqrt(err)), h_min)
            continue
        if st > status:
            status = st
        _advance_state_and_ledgers(y, quad, k1, k2, g0, g1, work, o_lj, h, N)
        _put_spools(y, sp, i_s, ns)
        project_on_stops(y, p)
        t += h
        steps += 1
        grow = 2.0 if err < 0.0625 else 0.9 / math.sqrt(err)
        h_new = min(h * grow, h_max)
        if limited and h_new < h_ctrl:
            h_new = h_ctrl  # a step cut short by an edge or the period's end says nothing about the next
        if first:
            h_first[0] = h_ctrl if limited else h
            first = False
        h_ctrl = h_new
    for r in range(N):
        if not math.isfinite(y[r]):
            return STATUS_NONFINITE, steps
    return status, steps


@njit(cache=True)
def _spool_tail_size(n_spools):
    """Scratch at the workspace's tail for :func:`advance_exact_spool`."""
    return 6 * n_spools + 39


def workspace_size(n_units: int, n_spools: int) -> int:
    N = L.state_size(n_units, n_spools)
    return 5 * N + 2 * L.N_QUAD + work_size(n_units) + max(8 * n_spools + 36, _spool_tail_size(n_spools))


# method="exact_spool" judges its substeps on the arm and the fluid volumes alone
# (fast._error_norm_volumes): chosen on the random-action episodes of
# benchmarks/agreement.py, the volumes (and the power unit, and the spools where
# they are integrated) at a tenth of the default scales (1e-5 of the rest
# volume), the arm at ten times them (1e-5 rad, 1e-3 rad/s): a tighter arm scale
# doubles the substeps without improving the episode error, which the fluid
# volumes decide
EXACT_SPOOL_SCALE_FACTOR = 0.1
EXACT_SPOOL_ARM_FACTOR = 10.0


def error_scale(packed_params: np.ndarray, tolerance: float = 1.0, method: str = "ros2") -> np.ndarray:
    """Absolute tolerance per state for the substep control (times ``tolerance``).

    Each scale is a physically small amount of its quantity: 1e-6 rad of arm
    angle, 0.2 kPa of a taut muscle's pressure, 1e-3 of the stroke, and so on
    (docs/model.md). The vector has one entry more than the state: the scale
    for a slack muscle's fluid volume, 1e-4 of its rest volume (m^3).
    ``method="exact_spool"``: the scales of that loop (``EXACT_SPOOL_*``).
    """
    p = packed_params
    n = int(p[L.P_N_UNITS])
    ns = 1 if int(p[L.P_VALVE_TYPE]) == L.VALVE_ORV else n
    sl = L.state_slices(n, ns)
    scale = np.empty(L.state_size(n, ns) + 1)
    hanging = int(p[L.P_PLANT]) == L.PLANT_HANGING
    angle_tol = 1e-8 if hanging else 1e-6  # m of load travel, rad of arm angle
    scale[sl["angle"]] = angle_tol
    scale[sl["rate"]] = angle_tol * 100.0
    rest_volume = np.pi * p[L.P_R0] ** 2 * p[L.P_L0]
    scale[sl["fluid_volume"]] = 200.0  # Pa, for taut muscles
    scale[-1] = 1e-4 * rest_volume  # m^3, for slack muscles
    x_max = p[L.P_XMAX]
    # the spool's own error matters through the flows it meters, which the
    # pressure and angle scales already judge; 1e-3 of the stroke is enough
    scale[sl["spool"]] = 1e-3 * x_max
    scale[sl["spool_velocity"]] = 1e-3 * x_max * p[L.P_WV]
    scale[sl["hysteresis"]] = 1e-3
    scale[sl["gas_volume"]] = 1e-4 * p[L.P_VSI]
    scale[sl["pump_speed"]] = 1e-2
    scale[sl["motor_current"]] = 1e-3
    if method == "exact_spool":
        scale *= EXACT_SPOOL_SCALE_FACTOR
        scale[sl["angle"]] = angle_tol * EXACT_SPOOL_ARM_FACTOR
        scale[sl["rate"]] = angle_tol * 100.0 * EXACT_SPOOL_ARM_FACTOR
        for name in ("spool", "spool_velocity", "hysteresis"):
            scale[sl[name]] /= EXACT_SPOOL_SCALE_FACTOR
    return scale * tolerance


# the fast path's integrator loops, by name (``FastIntegrator(method=...)``, ``SolverParams.method``)
METHODS = ("ros2", "known_spool", "exact_spool")
METHOD_ROS2 = 0
METHOD_KNOWN_SPOOL = 1
METHOD_EXACT_SPOOL = 2


def method_code(method: str, packed_params: np.ndarray) -> int:
    """The loop :func:`advance_method` runs for ``method`` on this plant.

    The spool variants need dynamic spools; with a prescribed spool (the
    bench scenario) every method is the plain ROS2 loop.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if int(packed_params[L.P_SPOOL_MODE]) != L.SPOOL_DYNAMIC:
        return METHOD_ROS2
    return METHODS.index(method)


@njit(cache=True)
def advance_method(method, y, quad, u, dt, h_max, h_first, p, scale, ws, jac, wrr, piv, wss):
    """:func:`advance`, :func:`advance_known_spool` or :func:`advance_exact_spool` by ``method`` (``METHOD_*``)."""
    if method == METHOD_EXACT_SPOOL:
        return advance_exact_spool(y, quad, u, dt, h_max, h_first, p, scale, ws, jac, wrr, piv, wss)
    if method == METHOD_KNOWN_SPOOL:
        return advance_known_spool(y, quad, u, dt, h_max, h_first, p, scale, ws, jac, wrr, piv, wss)
    return advance(y, quad, u, dt, h_max, h_first, p, scale, ws, jac, wrr, piv, wss)


class FastIntegrator:
    """Owns the scratch buffers and step-size memory of the fast path's loop for one system.

    ``substeps`` sets the largest substep, ``control_dt / substeps``;
    ``tolerance`` scales the per-state error scales of :func:`error_scale`;
    ``method`` picks the loop (``METHODS``: "ros2" :func:`advance`,
    "known_spool" :func:`advance_known_spool`, "exact_spool"
    :func:`advance_exact_spool`). ``known_spool=True`` is the older spelling
    of ``method="known_spool"``.
    """

    def __init__(self, packed_params: np.ndarray, substeps: int = 10, tolerance: float = 1.0,
                 known_spool: bool = False, method: str = "ros2") -> None:
        if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
            raise ValueError(f"substeps must be an int >= 1, got {substeps!r}")
        if not (math.isfinite(tolerance) and tolerance > 0):
            raise ValueError(f"tolerance must be > 0, got {tolerance!r}")
        self.params = packed_params
        self.substeps = int(substeps)
        self.method = "known_spool" if known_spool else method
        self._method_code = method_code(self.method, packed_params)
        self.known_spool = self._method_code == METHOD_KNOWN_SPOOL
        n = int(packed_params[L.P_N_UNITS])
        ns = 1 if int(packed_params[L.P_VALVE_TYPE]) == L.VALVE_ORV else n
        N = L.state_size(n, ns)
        self._ws = np.zeros(workspace_size(n, ns))
        self._jac = np.zeros((N, N))
        self._wrr = np.zeros((n + 5, n + 5))
        self._piv = np.zeros(n + 5, dtype=np.int64)
        self._wss = np.zeros((ns, 9))
        self._scale = error_scale(packed_params, tolerance, self.method)
        self._h_first = np.array([np.inf])
        self.substeps_taken = 0

    def reset(self) -> None:
        self._h_first[0] = np.inf
        self.substeps_taken = 0

    def advance(self, y: np.ndarray, quad: np.ndarray, u: np.ndarray, dt: float) -> int:
        status, steps = advance_method(
            self._method_code, y, quad, u, dt, dt / self.substeps, self._h_first, self.params, self._scale,
            self._ws, self._jac, self._wrr, self._piv, self._wss,
        )
        self.substeps_taken += steps
        return status
