"""The known-spool loop (``method="known_spool"``): spools integrated apart, fed to ROS2 as a known input.

Tried and not adopted (docs/model.md section 9): kept selectable as the
measured alternative.
"""

from __future__ import annotations

from numba import njit

from ..model import layout as L
from ..model.system import evaluate, ledger_jacobian_offset
from .ros2 import error_norm
from .rosenbrock import (
    advance_state_and_ledgers,
    factor_w,
    final_status,
    grown_step,
    known_spool_stages,
    project_on_stops,
    put_spools,
    shrunk_step,
    solve_w,
    stage_views,
    work_start,
)
from .spool import spool_advance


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
    f0, k1, k2, ystage, tmp, g0, g1 = stage_views(ws, N)
    o = ws.shape[0] - known_spool_tail_size(ns)  # the spool scratch is the workspace's tail
    work = ws[work_start(N):o]
    sp = ws[o:o + 3 * ns]  # spool states at t + h
    sc = ws[o + 3 * ns:o + 6 * ns]
    h_sp = ws[o + 6 * ns:o + 7 * ns]
    h_try = ws[o + 7 * ns:o + 8 * ns]
    sw = ws[o + 8 * ns:o + 8 * ns + 36]
    spst = ws[o + 8 * ns + 36:o + 8 * ns + 39]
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
        factor_w(jac, h, n, ns, wrr, piv, wss)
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
        known_spool_stages(y, u, h, p, f0, k1, k2, ystage, sp, g1, jac, wrr, piv, wss, tmp, work, n, ns, i_s)
        solve_w(jac, h, n, ns, wrr, piv, wss, ystage, tmp, True)
        err = error_norm(y, ystage, p, scale, n)
        if err > 1.0 and h > h_min:
            h = shrunk_step(h, err, h_min)
            continue
        if st > status:
            status = st
        advance_state_and_ledgers(y, quad, k1, k2, g0, g1, work, o_lj, h, N)
        put_spools(y, sp, i_s, ns)
        for j in range(ns):
            h_sp[j] = h_try[j]
        project_on_stops(y, p)
        t += h
        steps += 1
        if first:
            h_first[0] = h
            first = False
        h = grown_step(h, err, h_max)
    return final_status(y, status, steps)


@njit(cache=True)
def known_spool_tail_size(n_spools):
    """Scratch at the workspace's tail for :func:`advance_known_spool`."""
    return 8 * n_spools + 39
