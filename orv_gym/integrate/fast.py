"""Fast path: compiled two-stage Rosenbrock (ROS2) substeps over a control period.

ROS2 (Verwer, Spee, Blom & Hundsdorfer 1999), gamma = 1 + 1/sqrt(2)::

    W = I - gamma h J
    W k1 = f(y_n)
    W k2 = f(y_n + h k1) - 2 k1
    y_{n+1} = y_n + 3/2 h k1 + 1/2 h k2

It is L-stable with the exact Jacobian, and second order for *any* W (a
W-method). The second property is what we lean on: the Jacobian is analytic
and exact except that a slack muscle about to turn taut is linearized as taut
(``lookahead``), which keeps the step stable across the slack/taut kink, and
the ledger (quadrature) rows are left out of W, which reduces their update to
``q += h/2 (g(y_n) + g(y_n + h k1))``. One LU of the small dense W per
substep, two right-hand-side evaluations, no Newton iteration.

After each substep, coordinates that crossed a mechanical stop are projected
onto it with their velocity into the stop removed (an inelastic stop).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..model import layout as L
from ..model.system import evaluate, work_size

GAMMA = 1.0 + 1.0 / math.sqrt(2.0)

STATUS_NONFINITE = 2


@njit(cache=True)
def lu_factor(a, piv):
    """In-place LU with partial pivoting of a small dense matrix."""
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
def lu_solve(a, piv, x):
    """Solve in place with the factors of :func:`lu_factor`."""
    n = a.shape[0]
    for k in range(n):
        if piv[k] != k:
            tmp = x[k]
            x[k] = x[piv[k]]
            x[piv[k]] = tmp
    for r in range(1, n):
        acc = x[r]
        for c in range(r):
            acc -= a[r, c] * x[c]
        x[r] = acc
    for r in range(n - 1, -1, -1):
        acc = x[r]
        for c in range(r + 1, n):
            acc -= a[r, c] * x[c]
        x[r] = acc / a[r, r]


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
def advance(y, quad, u, dt, substeps, p, ws, jac, piv):
    """Advance state ``y`` and ledgers ``quad`` by ``dt`` with inputs ``u`` held; in place.

    ``ws`` is scratch of length >= :func:`workspace_size`; ``jac`` an N x N
    scratch matrix; ``piv`` an int64 scratch vector of length N. Returns the
    worst status seen (0 ok, 1 muscle strain out of range, 2 non-finite state).
    """
    N = y.shape[0]
    h = dt / substeps
    f0 = ws[0:N]
    k1 = ws[N:2 * N]
    k2 = ws[2 * N:3 * N]
    ystage = ws[3 * N:4 * N]
    g0 = ws[4 * N:4 * N + L.N_QUAD]
    g1 = ws[4 * N + L.N_QUAD:4 * N + 2 * L.N_QUAD]
    work = ws[4 * N + 2 * L.N_QUAD:]
    status = 0
    for _ in range(substeps):
        st = evaluate(y, u, p, f0, g0, jac, True, h, work)
        if st > status:
            status = st
        for r in range(N):
            for c in range(N):
                jac[r, c] = -GAMMA * h * jac[r, c]
            jac[r, r] += 1.0
        lu_factor(jac, piv)
        for r in range(N):
            k1[r] = f0[r]
        lu_solve(jac, piv, k1)
        for r in range(N):
            ystage[r] = y[r] + h * k1[r]
        evaluate(ystage, u, p, k2, g1, jac, False, 0.0, work)
        for r in range(N):
            k2[r] -= 2.0 * k1[r]
        lu_solve(jac, piv, k2)
        for r in range(N):
            y[r] += h * (1.5 * k1[r] + 0.5 * k2[r])
        for r in range(L.N_QUAD):
            quad[r] += 0.5 * h * (g0[r] + g1[r])
        project_on_stops(y, p)
    for r in range(N):
        if not math.isfinite(y[r]):
            return STATUS_NONFINITE
    return status


def workspace_size(n_units: int, n_spools: int) -> int:
    N = L.state_size(n_units, n_spools)
    return 4 * N + 2 * L.N_QUAD + work_size(n_units)


class FastIntegrator:
    """Owns the scratch buffers of :func:`advance` for one system."""

    def __init__(self, packed_params: np.ndarray, substeps: int = 10) -> None:
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f"substeps must be an int >= 1, got {substeps!r}")
        self.params = packed_params
        self.substeps = int(substeps)
        n = int(packed_params[L.P_N_UNITS])
        ns = 1 if int(packed_params[L.P_VALVE_TYPE]) == L.VALVE_ORV else n
        N = L.state_size(n, ns)
        self._ws = np.zeros(workspace_size(n, ns))
        self._jac = np.zeros((N, N))
        self._piv = np.zeros(N, dtype=np.int64)

    def advance(self, y: np.ndarray, quad: np.ndarray, u: np.ndarray, dt: float) -> int:
        return advance(y, quad, u, dt, self.substeps, self.params, self._ws, self._jac, self._piv)
