"""Orifice law, port openings and spool dynamics, spec section 3.

Openings are in metres of port opening; flows in m^3/s. The orifice law is
``Q = c_v * opening * g(dp)`` with ``g(dp) = sgn(dp) sqrt|dp|`` above the
transition pressure ``dp_tr`` and an odd cubic below it that matches value and
slope at ``dp_tr`` (laminar transition; docs/model.md).
"""

from __future__ import annotations

import math

from ..compiled import compiled


@compiled
def orifice_g(dp, dp_tr):
    """sgn(dp) sqrt|dp|, laminar (odd cubic) below dp_tr; C1 at the junction."""
    adp = abs(dp)
    if adp >= dp_tr:
        return math.copysign(math.sqrt(adp), dp)
    r = dp / dp_tr
    return 0.25 * math.sqrt(dp_tr) * r * (5.0 - r * r)


@compiled
def orifice_g_slope(dp, dp_tr):
    """dg/d(dp)."""
    adp = abs(dp)
    if adp >= dp_tr:
        return 0.5 / math.sqrt(adp)
    r = dp / dp_tr
    return 0.25 / math.sqrt(dp_tr) * (5.0 - 3.0 * r * r)


@compiled
def clip_opening(z, width):
    """clip(z, 0, width) and its derivative dz."""
    if z <= 0.0:
        return 0.0, 0.0
    if z >= width:
        return width, 0.0
    return z, 1.0


@compiled
def orv_port_openings(spool, port_index, width):
    """(supply opening, d/ds, reservoir opening, d/ds) of ORV port ``port_index`` (0-based).

    Port k starts at a_k = 2 k w (0-based k): S_k = clip(s - a_k, 0, w),
    R_k = clip(a_k - s, 0, w).
    """
    start = 2.0 * port_index * width
    supply, dsupply = clip_opening(spool - start, width)
    vent, dvent = clip_opening(start - spool, width)
    return supply, dsupply, vent, -dvent


@compiled
def mvs_openings(spool, width):
    """(supply opening, d/ds, reservoir opening, d/ds) of a critically lapped MVS valve."""
    supply, dsupply = clip_opening(spool, width)
    vent, dvent = clip_opening(-spool, width)
    return supply, dsupply, vent, -dvent


@compiled
def crossflow_opening(open_i, open_j, rule):
    """Opening that connects two ports open to the same chamber (rule 1 max, 2 min, 3 series, 0 none).

    ``series``: the two openings as orifices in series, ``x_i x_j / sqrt(x_i^2 + x_j^2)`` (the flow
    of two orifices in series at one pressure drop). Returns (opening, d opening / d open_i,
    d opening / d open_j).
    """
    if rule == 0 or rule == 4 or open_i <= 0.0 or open_j <= 0.0:
        return 0.0, 0.0, 0.0
    if rule == 1:
        if open_i >= open_j:
            return open_i, 1.0, 0.0
        return open_j, 0.0, 1.0
    if rule == 3:
        norm2 = open_i * open_i + open_j * open_j
        root = math.sqrt(norm2)
        cube = norm2 * root
        return open_i * open_j / root, open_j ** 3 / cube, open_i ** 3 / cube
    if open_i <= open_j:
        return open_i, 1.0, 0.0
    return open_j, 0.0, 1.0


@compiled
def gallery_pressure(source_conductance, source_pressure, conductances, pressures, count, dp_tr):
    """Pressure of a valve gallery (one chamber) fed from ``source_pressure`` through one orifice.

    The gallery connects ``count`` ports, port ``k`` through conductance ``conductances[k]``
    (``c_v`` times its opening) to a muscle at ``pressures[k]``; mass balance with no gallery
    volume: ``c_src g(P_src - P) = sum_k c_k g(P - P_k)``. The left side falls and the right side
    rises with ``P``, so the root is unique and lies between the extreme pressures; safeguarded
    Newton (bisection when a step leaves the bracket), to 1e-9 of the bracket.
    """
    lo = source_pressure
    hi = source_pressure
    total = 0.0
    for k in range(count):
        total += conductances[k]
        if conductances[k] > 0.0:
            lo = min(lo, pressures[k])
            hi = max(hi, pressures[k])
    if total <= 0.0 or hi - lo <= 0.0:
        return source_pressure
    tol = 1e-9 * (hi - lo)
    x = source_pressure
    for _ in range(100):
        f = source_conductance * orifice_g(source_pressure - x, dp_tr)
        df = -source_conductance * orifice_g_slope(source_pressure - x, dp_tr)
        for k in range(count):
            if conductances[k] > 0.0:
                f -= conductances[k] * orifice_g(x - pressures[k], dp_tr)
                df -= conductances[k] * orifice_g_slope(x - pressures[k], dp_tr)
        if f > 0.0:
            lo = x
        else:
            hi = x
        step = -f / df if df < 0.0 else 0.0
        nxt = x + step
        if not (lo < nxt < hi) or df >= 0.0:
            nxt = 0.5 * (lo + hi)
        if abs(nxt - x) <= tol or hi - lo <= tol:
            return nxt
        x = nxt
    return x


@compiled
def spool_acceleration(spool, velocity, hysteresis, command_v, wv, dv, kv_pct, x_max, f_hs):
    """x'' from (1/w^2) x'' + (2 D / w) x' + x + f_hs x_max h = K_v u x_max / 100.

    ``hysteresis`` is what stands for sgn(x'): see :func:`hysteresis_sign`.
    """
    target = kv_pct * command_v / 100.0 * x_max
    return wv * wv * (target - spool - f_hs * x_max * hysteresis) - 2.0 * dv * wv * velocity


# |x'| / v_h beyond which the tanh model's hysteresis term is exactly +-1 (tanh(20) = 1 - 8e-18,
# 1 in float64): there the spool equation is linear with a constant forcing
TANH_SATURATION = 20.0


@compiled
def hysteresis_sign(velocity, hysteresis, dahl, velocity_scale):
    """What stands for sgn(x') in the spool equation, and its derivative in x'.

    tanh model: tanh(x' / v_h), smooth, zero at rest (a regularized sgn);
    Dahl model: the hysteresis state h itself.
    """
    if dahl:
        return hysteresis, 0.0
    z = velocity / velocity_scale
    if abs(z) > TANH_SATURATION:
        return math.copysign(1.0, z), 0.0
    t = math.tanh(z)
    return t, (1.0 - t * t) / velocity_scale


@compiled
def dahl_rate(velocity, hysteresis, travel):
    """Dahl model dh/dt = (x'/delta) (1 - h sgn(x')): h -> sgn(x') after ~delta of travel."""
    return (velocity - abs(velocity) * hysteresis) / travel


@compiled
def spool_linear_response(spool, velocity, equilibrium, wv, dv, tau):
    """Exact (spool, velocity) after ``tau`` of x'' = wv^2 (equilibrium - x) - 2 dv wv x'.

    The spool equation with its hysteresis term held at +-1 (saturated) and the
    command held: a linear oscillator about ``equilibrium`` = K_v u x_max / 100
    - f_hs x_max sgn(x'). With A = [[0, 1], [-wv^2, -2 dv wv]], half trace
    mu = -dv wv and delta^2 = mu^2 - det A = wv^2 (dv^2 - 1),
    exp(A tau) = e^(mu tau) [C I + S (A - mu I)] with C = cosh(delta tau),
    S = sinh(delta tau) / delta (over-damped), cos / sin for delta^2 < 0
    (under-damped), C = 1, S = tau at critical damping (the default).
    """
    e0 = spool - equilibrium
    d2 = wv * wv * (dv * dv - 1.0)
    if d2 > 0.0:
        d = math.sqrt(d2)
        c = math.cosh(d * tau)
        sn = math.sinh(d * tau) / d
    elif d2 < 0.0:
        d = math.sqrt(-d2)
        c = math.cos(d * tau)
        sn = math.sin(d * tau) / d
    else:
        c = 1.0
        sn = tau
    decay = math.exp(-dv * wv * tau)
    e1 = decay * (c * e0 + sn * (dv * wv * e0 + velocity))
    v1 = decay * (c * velocity - sn * (wv * wv * e0 + dv * wv * velocity))
    return equilibrium + e1, v1
