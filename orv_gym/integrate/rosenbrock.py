"""What the fast path's ROS2 loops share: the factored W, its solve, the state-and-ledger update, the stops.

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

The loops themselves live one per module (:mod:`.ros2`, :mod:`.exact_spool`);
:mod:`.fast` is the one interface to them.
"""

from __future__ import annotations

import math

from numba import njit

from ..compiled import compiled
from ..model import layout as L
from ..model.system import N_LEDGER_ROWS

GAMMA = 1.0 + 1.0 / math.sqrt(2.0)

STATUS_NONFINITE = L.STATUS_NON_FINITE


@compiled
def lu_factor(a, piv):
    """In-place LU with partial pivoting of a small dense matrix (solved by :func:`solve_w`)."""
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


@compiled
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


@compiled
def factor_w(jac, h, n, ns, wrr, piv, wss):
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


@compiled
def solve_w(jac, h, n, ns, wrr, piv, wss, x, tmp, spool_known=False):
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


@compiled
def advance_state_and_ledgers(y, quad, k1, k2, g0, g1, work, o_lj, h, N):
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


@compiled
def put_spools(y, sp, i_s, ns):
    """Spool states (s, s', h per spool, in ``sp``) into the state vector's spool blocks."""
    for j in range(ns):
        y[i_s + j] = sp[3 * j]
        y[i_s + ns + j] = sp[3 * j + 1]
        y[i_s + 2 * ns + j] = sp[3 * j + 2]


@compiled
def substep_bounds(dt, h_max, h_first):
    """(smallest substep, first substep to try) of a control period ``dt``: h_first[0] carries over, <= h_max."""
    return dt * 1e-6, min(h_first[0], h_max, dt)


@compiled
def accept_substep(y, quad, k1, k2, g0, g1, work, o_lj, h, p, sp, i_s, ns_given, status, substep_status):
    """Take an accepted substep of size h; returns the period's worst status with the substep's.

    State and ledgers from the stages (:func:`advance_state_and_ledgers`);
    ``ns_given`` spools (0 when the spools are integrated with the rest) take
    their states at t + h from ``sp`` (:func:`put_spools`) over the stage
    update; then the stops (:func:`project_on_stops`).
    """
    advance_state_and_ledgers(y, quad, k1, k2, g0, g1, work, o_lj, h, y.shape[0])
    put_spools(y, sp, i_s, ns_given)
    project_on_stops(y, p)
    return max(status, substep_status)


# returns views: with numba's reference counting (called from Python it must box them as views), and
# inlined into the step's compiled callers, which count nothing (orv_gym/compiled.py)
@njit(cache=True, inline="always")
def stage_views(ws, N):
    """The stage scratch at the workspace's head: f0, k1, k2, ystage, tmp (N each), g0, g1 (ledger rates)."""
    q = L.N_QUAD
    return (ws[0:N], ws[N:2 * N], ws[2 * N:3 * N], ws[3 * N:4 * N], ws[4 * N:5 * N], ws[5 * N:5 * N + q],
            ws[5 * N + q:5 * N + 2 * q])


@compiled
def work_start(N):
    """Where the model's work array starts in the workspace (after :func:`stage_views`)."""
    return 5 * N + 2 * L.N_QUAD


@compiled
def shrunk_step(h, err, h_min):
    """The retry size after a rejected substep of error norm ``err`` > 1."""
    return max(h * max(0.2, 0.9 / math.sqrt(err)), h_min)


@compiled
def grown_step(h, err, h_max):
    """The next size after an accepted substep of error norm ``err``."""
    grow = 2.0 if err < 0.0625 else 0.9 / math.sqrt(err)
    return min(h * grow, h_max)


@compiled
def final_status(y, status, steps):
    """(status, steps) of a finished control period: non-finite overrides the worst model status."""
    for r in range(y.shape[0]):
        if not math.isfinite(y[r]):
            return STATUS_NONFINITE, steps
    return status, steps
