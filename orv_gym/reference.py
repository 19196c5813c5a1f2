"""Reference trajectories (known in advance, with derivatives).

``half_cosine``: theta_ref = theta_0 + dtheta (1 - cos(pi t / T)) / 2 for
0 <= t <= T, held at theta_0 + dtheta afterwards (spec section 8).
"""

from __future__ import annotations

import math

from .compiled import compiled


@compiled
def half_cosine(t, initial, rise, period):
    """(theta_ref, theta_ref', theta_ref'') at time t."""
    if t <= 0.0:
        w = math.pi / period
        return initial, 0.0, 0.5 * rise * w * w
    if t >= period:
        return initial + rise, 0.0, 0.0
    w = math.pi / period
    c = math.cos(w * t)
    return initial + 0.5 * rise * (1.0 - c), 0.5 * rise * w * math.sin(w * t), 0.5 * rise * w * w * c
