"""The ROS2 loop (``method="ros2"``): every state in one W, the embedded estimate filtered through W^-1.

The fast path's first integrator and the solver of the ``-v0`` envs; see
:mod:`.rosenbrock` for the method and docs/model.md section 9 for the step
control and its measured accuracy.
"""

from __future__ import annotations

from ..compiled import compiled
from ..model import layout as L
from ..model.arm import bundle_contraction
from ..model.muscle import active_area, volume
from ..model.plain import plain
from ..model.system import evaluate, ledger_jacobian_offset
from ..params import STRAIN_MARGIN
from .rosenbrock import (
    accept_substep,
    factor_w,
    final_status,
    grown_step,
    shrunk_step,
    solve_w,
    stage_views,
    substep_bounds,
    work_start,
)


@compiled
def error_norm(y, e, p, scale, n):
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


@compiled(inline="always")
def _ros2_step(y, u, h, p, f0, k1, k2, ystage, g0, g1, jac, wrr, piv, wss, tmp, work):
    """One ROS2 step of size h from y: fills k1, k2 (state) and g0, g1 (ledger rates)."""
    N = y.shape[0]
    n = int(p[L.P_N_UNITS])
    ns = 1 if int(p[L.P_VALVE_TYPE]) == L.VALVE_ORV else n
    # plain(): the same compiled evaluate and solve_w for every call (a literal flag would compile each twice)
    status = evaluate(y, u, p, f0, g0, jac, plain(True), h, work)
    factor_w(jac, h, n, ns, wrr, piv, wss)
    for r in range(N):
        k1[r] = f0[r]
    solve_w(jac, h, n, ns, wrr, piv, wss, k1, tmp, plain(False))
    for r in range(N):
        ystage[r] = y[r] + h * k1[r]
    # want_jac=False leaves jac alone: solve_w still needs it for k2
    evaluate(ystage, u, p, k2, g1, jac, plain(False), 0.0, work)
    for r in range(N):
        k2[r] -= 2.0 * k1[r]
    solve_w(jac, h, n, ns, wrr, piv, wss, k2, tmp, plain(False))
    return status


@compiled(inline="always")  # into fast.advance_method's one compiled version (see there)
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
    f0, k1, k2, ystage, tmp, g0, g1 = stage_views(ws, N)
    work = ws[work_start(N):]
    h_min, h = substep_bounds(dt, h_max, h_first)
    status = plain(0)  # not a literal 0: accept_substep is compiled once, for an int
    t = 0.0
    first = True
    steps = 0
    while t < dt * (1.0 - 1e-12):
        h = min(h, dt - t)
        st = _ros2_step(y, u, h, p, f0, k1, k2, ystage, g0, g1, jac, wrr, piv, wss, tmp, work)
        # Shampine's filtered estimate W^-1 (y_ros2 - y_euler): stiff components
        # whose local errors the L-stable step damps at once do not shrink h
        for r in range(N):
            ystage[r] = 0.5 * h * (k1[r] + k2[r])
        solve_w(jac, h, n, ns, wrr, piv, wss, ystage, tmp, plain(False))
        err = error_norm(y, ystage, p, scale, n)
        if err > 1.0 and h > h_min:
            h = shrunk_step(h, err, h_min)
            continue
        # the volume ledgers take the same Rosenbrock stages as the state, their
        # Jacobian rows included, so that sum(m) - V_supply + V_vent and
        # V_gas - V_supply + V_pump - V_relief are conserved to rounding
        status = accept_substep(y, quad, k1, k2, g0, g1, work, ledger_jacobian_offset(n), h, p, tmp, plain(0), plain(0),
                                status, st)
        t += h
        steps += 1
        if first:
            h_first[0] = h
            first = False
        h = grown_step(h, err, h_max)
    return final_status(y, status, steps)
