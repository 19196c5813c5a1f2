"""Ideal McKibben muscle (Tondu & Lopez), spec section 2.

Contraction ``x`` is positive when the muscle shortens; strain ``eps = x / l0``.
``fluid_volume`` (the model's muscle state) is the volume the muscle's fluid
would occupy at zero gauge pressure; a muscle is taut when it exceeds the
geometric volume at the bundle contraction and slack otherwise.
"""

from __future__ import annotations

import math

from ..compiled import compiled


@compiled
def active_area(x, l0, r0, a, b):
    """A_eff(x) = pi r0^2 [a (1 - x/l0)^2 - b] = dV/dx (m^2)."""
    z = 1.0 - x / l0
    return math.pi * r0 * r0 * (a * z * z - b)


@compiled
def active_area_slope(x, l0, r0, a, b):
    """dA_eff/dx (m)."""
    z = 1.0 - x / l0
    return -2.0 * math.pi * r0 * r0 * a * z / l0


@compiled
def volume(x, l0, r0, a, b):
    """V(x) = pi r0^2 l0 [b (1 - x/l0) - (a/3) (1 - x/l0)^3] (m^3)."""
    z = 1.0 - x / l0
    return math.pi * r0 * r0 * l0 * (b * z - a / 3.0 * z * z * z)


@compiled
def pressure(fluid_volume, geometric_volume, bulk_modulus):
    """Gauge pressure of a muscle (Pa): K ln(m / V) when taut, 0 when slack.

    d/dt of K ln(m/V) is K (Q - dV/dt) / V, the spec's pressure equation.
    """
    if fluid_volume > geometric_volume:
        return bulk_modulus * math.log(fluid_volume / geometric_volume)
    return 0.0


@compiled
def fluid_volume_at_pressure(pressure_pa, geometric_volume, bulk_modulus):
    """Inverse of :func:`pressure` for a taut muscle."""
    return geometric_volume * math.exp(pressure_pa / bulk_modulus)


def free_contraction(fluid_volume: float, l0: float, r0: float, a: float, b: float) -> float:
    """Contraction x at which an unloaded muscle holds ``fluid_volume`` (V(x) = m).

    Solved by bisection on the monotone branch between the braid limit and the
    maximum contraction; used for display and diagnostics, not in the step loop.
    """
    eps_lo = 1.0 - math.sqrt(3.0 * b / a)  # braid straight, V = 0: (1 - eps) cos(alpha0) = 1
    eps_hi = 1.0 - math.sqrt(b / a)
    lo, hi = eps_lo * l0, eps_hi * l0
    if fluid_volume <= volume(lo, l0, r0, a, b):
        return lo
    if fluid_volume >= volume(hi, l0, r0, a, b):
        return hi
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if volume(mid, l0, r0, a, b) < fluid_volume:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
