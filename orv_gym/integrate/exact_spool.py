"""The exact-spool loop (``method="exact_spool"``): closed-form spools, substeps ending at port edges.

Step control on the arm, the fluid volumes and the power unit (unfiltered).
docs/model.md section 9 gives the reasons and the measured accuracy.
"""

from __future__ import annotations

import math

from ..compiled import compiled
from ..model import layout as L
from ..model.plain import plain
from ..model.system import evaluate, ledger_jacobian_offset
from .rosenbrock import (
    accept_substep,
    factor_w,
    final_status,
    grown_step,
    put_spools,
    shrunk_step,
    solve_w,
    stage_views,
    substep_bounds,
    work_start,
)
from .spool import spool_exact_advance


@compiled(inline="always")
def known_spool_stages(y, u, h, p, f0, k1, k2, ystage, sp, g1, jac, wrr, piv, wss, tmp, work, n, ns, i_s):
    """The two ROS2 stages of a substep with the spools a known input (their states at t + h in ``sp``).

    ROS2 for the system augmented by time: the spool stage derivatives are
    their rates at t (k1) and minus them (k2), the second stage sees the
    spools at t + h. Leaves the unfiltered error estimate, spools zeroed, in
    ``ystage``; ``f0`` and the factored W of the substep's start are inputs.
    """
    N = y.shape[0]
    for r in range(N):
        k1[r] = f0[r]
    solve_w(jac, h, n, ns, wrr, piv, wss, k1, tmp, plain(True))
    for r in range(N):
        ystage[r] = y[r] + h * k1[r]
    put_spools(ystage, sp, i_s, ns)
    evaluate(ystage, u, p, k2, g1, jac, plain(False), 0.0, work)
    for r in range(N):
        k2[r] -= 2.0 * k1[r]
    for r in range(i_s, i_s + 3 * ns):
        k2[r] = -f0[r]
    solve_w(jac, h, n, ns, wrr, piv, wss, k2, tmp, plain(True))
    for r in range(N):
        ystage[r] = 0.5 * h * (k1[r] + k2[r])
    for r in range(i_s, i_s + 3 * ns):
        ystage[r] = 0.0


@compiled
def next_port_edge(s0, s1, width, lo_edge, hi_edge):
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


@compiled
def _spool_at(y, u_j, tau, p, sc_j, sw, j, ns, i_s, out):
    """Spool j's state ``tau`` after the state ``y`` (exact where linear), into ``out`` (3)."""
    out[0] = y[i_s + j]
    out[1] = y[i_s + ns + j]
    out[2] = y[i_s + 2 * ns + j]
    # every call starts its ROS2 substeps (where the spool is not linear) from the same size:
    # a try's spool does not depend on the tries before it
    spool_exact_advance(out, u_j, tau, p, sc_j, tau, sw)


@compiled
def _time_to_edge(y, u_j, h, s_end, j, edge, p, sc_j, sw, ns, i_s, buf):
    """When in (0, h] spool j reaches ``edge``: Illinois regula falsi on the exact spool, the far side's end.

    ``s_end``: spool j's position h after ``y``. Stops when the far-side end is
    within 1e-7 of the port width past the edge (the step's kink error is then
    negligible) or the bracket within 1e-6 h.
    """
    width = p[L.P_XMAX]
    g_lo = y[i_s + j] - edge
    t_lo = 0.0
    t_hi = h
    g_hi = s_end - edge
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


@compiled
def error_norm_volumes(e, scale, n, i_s, ns):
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


@compiled(inline="always")  # into fast.advance_method's one compiled version (see there)
def advance_exact_spool(y, quad, u, dt, h_max, h_first, p, scale, ws, jac, wrr, piv, wss):
    """:func:`advance` with exact spools, substeps that end at port edges, and error control off the spools.

    * The spools do not feel the hydraulics; each is stepped by
      :func:`spool_exact_advance` (closed form while its hysteresis term is
      saturated) and enters the rest's ROS2 step as a known function of time,
      (:func:`known_spool_stages`: ROS2 for the system augmented by time,
      spool stage derivatives +-its rate at t, the second stage sees the
      spool at t + h, the step keeps its order with this W).
    * A substep that would carry a spool across a port edge (a kink of the
      flow law in the spool position) is cut to end just past it: the
      second-order step is then used only where the flows are smooth.
    * The step is accepted on the unfiltered error of the arm, the fluid
      volumes and the power unit (:func:`error_norm_volumes`, scales from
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
    f0, k1, k2, ystage, tmp, g0, g1 = stage_views(ws, N)
    o = ws.shape[0] - exact_spool_tail_size(ns)
    work = ws[work_start(N):o]
    sp = ws[o:o + 3 * ns]  # spool states at t + h
    sc = ws[o + 3 * ns:o + 6 * ns]
    buf = ws[o + 6 * ns:o + 6 * ns + 3]
    sw = ws[o + 6 * ns + 3:o + 6 * ns + 39]
    for j in range(ns):
        sc[3 * j] = scale[i_s + j]
        sc[3 * j + 1] = scale[i_s + ns + j]
        sc[3 * j + 2] = scale[i_s + 2 * ns + j]
    h_min, h_ctrl = substep_bounds(dt, h_max, h_first)
    status = plain(0)  # not a literal 0: accept_substep is compiled once, for an int
    t = 0.0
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
            e = next_port_edge(y[i_s + j], sp[3 * j], width, lo_edge, hi_edge)
            if e == e:  # not NaN
                te = _time_to_edge(y, u[j], h, sp[3 * j], j, e, p, sc[3 * j:3 * j + 3], sw, ns, i_s, buf)
                if te < h_edge:
                    h_edge = te
                    j_edge = j
        limited = j_edge >= 0 or h < h_ctrl
        if j_edge >= 0:
            h = h_edge
            for j in range(ns):
                _spool_at(y, u[j], h, p, sc[3 * j:3 * j + 3], sw, j, ns, i_s, sp[3 * j:3 * j + 3])
        st = evaluate(y, u, p, f0, g0, jac, plain(True), h, work)
        factor_w(jac, h, n, ns, wrr, piv, wss)
        known_spool_stages(y, u, h, p, f0, k1, k2, ystage, sp, g1, jac, wrr, piv, wss, tmp, work, n, ns, i_s)
        err = error_norm_volumes(ystage, scale, n, i_s, ns)
        if err > 1.0 and h > h_min:
            h_ctrl = shrunk_step(h, err, h_min)
            continue
        status = accept_substep(y, quad, k1, k2, g0, g1, work, o_lj, h, p, sp, i_s, ns, status, st)
        t += h
        steps += 1
        h_new = grown_step(h, err, h_max)
        if limited and h_new < h_ctrl:
            h_new = h_ctrl  # a step cut short by an edge or the period's end says nothing about the next
        if first:
            h_first[0] = h_ctrl if limited else h
            first = False
        h_ctrl = h_new
    return final_status(y, status, steps)


@compiled
def exact_spool_tail_size(n_spools):
    """Scratch at the workspace's tail for :func:`advance_exact_spool`."""
    return 6 * n_spools + 39
