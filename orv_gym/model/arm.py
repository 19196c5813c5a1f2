"""Arm plant, spec section 4: I q'' + c q' = F_bundle r_p - tau_load(q), x_b = x_b0 + r_p q."""

from __future__ import annotations

import math

from ..compiled import compiled


@compiled
def load_torque(angle, gravity_amplitude, hanging):
    """tau_load = (m g l_a + m_a g l_a / 2) cos(theta); a constant weight for the hanging load."""
    if hanging:
        return gravity_amplitude
    return gravity_amplitude * math.cos(angle)


@compiled
def load_torque_slope(angle, gravity_amplitude, hanging):
    if hanging:
        return 0.0
    return -gravity_amplitude * math.sin(angle)


@compiled
def bundle_contraction(angle, offset, lever):
    """x_b = x_b0 + r_p theta (the offset form of docs/model.md)."""
    return offset + lever * angle
