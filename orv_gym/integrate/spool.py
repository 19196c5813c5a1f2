"""One dynamic spool (s, s', h) on its own: its right-hand side, 3 x 3 ROS2 substeps, the exact linear piece.

The spools do not feel the hydraulics (no flow forces in the model), so the
exact-spool loop (:mod:`.exact_spool`) steps each spool apart and feeds it to
the rest's ROS2 step as a known function of time (:func:`spool_exact_advance`);
:func:`spool_advance` (adaptive ROS2 substeps throughout) is its integrated
check (tests/test_exact_spool.py).
"""

from __future__ import annotations

from ..compiled import compiled
from ..model import layout as L
from ..model.valves import TANH_SATURATION, dahl_rate, hysteresis_sign, spool_acceleration, spool_linear_response
from .rosenbrock import GAMMA, grown_step, shrunk_step


@compiled
def spool_rhs(s, v, hh, u, p, f, jm):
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


@compiled
def inv3(jm, g, w):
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


@compiled
def mul3(w, x0, x1, x2, out):
    out[0] = w[0] * x0 + w[1] * x1 + w[2] * x2
    out[1] = w[3] * x0 + w[4] * x1 + w[5] * x2
    out[2] = w[6] * x0 + w[7] * x1 + w[8] * x2


@compiled
def spool_substep(state, u, h, p, sc, sw, out):
    """One 3 x 3 ROS2 substep of a dynamic spool from ``state`` into ``out``; returns its error norm."""
    f = sw[0:3]
    jm = sw[3:12]
    w = sw[12:21]
    k1 = sw[21:24]
    k2 = sw[24:27]
    st = sw[27:30]
    e = sw[30:33]
    spool_rhs(state[0], state[1], state[2], u, p, f, jm)
    inv3(jm, GAMMA * h, w)
    mul3(w, f[0], f[1], f[2], k1)
    for r in range(3):
        st[r] = state[r] + h * k1[r]
    spool_rhs(st[0], st[1], st[2], u, p, f, jm)
    mul3(w, f[0] - 2.0 * k1[0], f[1] - 2.0 * k1[1], f[2] - 2.0 * k1[2], k2)
    mul3(w, 0.5 * h * (k1[0] + k2[0]), 0.5 * h * (k1[1] + k2[1]), 0.5 * h * (k1[2] + k2[2]), e)
    err = 0.0
    for r in range(3):
        er = abs(e[r]) / sc[r]
        if not (er <= err):
            err = er
        out[r] = state[r] + h * (1.5 * k1[r] + 0.5 * k2[r])
    return err


@compiled
def clamp_spool(state, s_min, s_max):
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


@compiled
def spool_try(state, u, h, H, h_min, p, sc, sw, trial, s_min, s_max):
    """One try of a 3 x 3 ROS2 substep of size h (of an interval H): (accepted, the next size to try).

    Accepted (error norm <= 1, or h already at ``h_min``): ``state`` takes the
    step, clamped on the stops, and the next size grows from h; rejected: the
    state is left as it was and the next size shrinks.
    """
    err = spool_substep(state, u, h, p, sc, sw, trial)
    if err > 1.0 and h > h_min:
        return False, shrunk_step(h, err, h_min)
    for r in range(3):
        state[r] = trial[r]
    clamp_spool(state, s_min, s_max)
    return True, grown_step(h, err, H)


@compiled
def spool_advance(state, u, H, p, sc, h_sp, sw):
    """Advance one dynamic spool (s, s', h) in ``state`` by H with the command u held, in place.

    Its own adaptive ROS2 substeps (3 x 3, closed-form inverse), error
    against the spool scales ``sc`` (3), end stops projected after each
    substep. ``h_sp[0]`` carries the substep size between calls. ``sw``:
    scratch of length >= 36. Returns the number of substeps.
    """
    trial = sw[33:36]
    s_min = p[L.P_S_MIN]
    s_max = p[L.P_S_MAX]
    t = 0.0
    h = min(h_sp[0], H)
    h_min = H * 1e-9
    steps = 0
    while t < H * (1.0 - 1e-12):
        h = min(h, H - t)
        tried = h
        accepted, h = spool_try(state, u, h, H, h_min, p, sc, sw, trial, s_min, s_max)
        if accepted:
            t += tried
            steps += 1
            # the next call starts from the last size that was not cut short by the end of the interval
            h_sp[0] = tried
    return steps


@compiled
def _saturated_motion(s, v, v_sign, v_sat, s_min, s_max):
    """The linear piece holds: moving the same way faster than the saturation speed, off the stops."""
    return v * v_sign > v_sat and s_min < s < s_max


@compiled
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
            clamp_spool(state, s_min, s_max)
            t += hi
            continue
        h = min(h, rem)
        tried = h
        accepted, h = spool_try(state, u, h, H, h_min, p, sc, sw, trial, s_min, s_max)
        if accepted:
            t += tried
            steps += 1
    return steps
