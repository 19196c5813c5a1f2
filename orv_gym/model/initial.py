"""Initial plant state (spec section 2, 'Initial state')."""

from __future__ import annotations

import math

import numpy as np

from ..params import ParameterError, SystemParams
from . import layout as L
from .muscle import active_area, volume


def initial_state(
    params: SystemParams,
    initial_angle: float,
    prescribed_spool_velocity: float | None = None,
    skipped_unit: int | None = None,
) -> tuple[np.ndarray, int]:
    """State at rest holding the arm at ``initial_angle``; returns (y0, initial recruitment state).

    Muscle 1 holds the static load; if it cannot at the supply pressure, the
    lowest recruitment state that can, with the lower muscles at supply
    pressure. Inactive muscles are taut at zero pressure. Spools sit where the
    initial recruitment state puts them; the pump runs in steady state at the
    pre-charge pressure (the accumulator is full, the relief passes the pump flow).

    For the bench (hanging load on its stop, prescribed spool) every muscle is
    taut at zero pressure and the spool starts where no port sees supply.

    ``skipped_unit`` (0-based, MVS only): a unit known to have failed from the
    start: it holds nothing and its valve vents; the others recruit in order.
    """
    params.validate()
    mu, arm, pw, va = params.muscle, params.arm, params.power, params.valve
    n, ns = params.n_units, params.n_spools
    w = va.rated_stroke_m
    sl = L.state_slices(n, ns)
    y = np.zeros(L.state_size(n, ns))
    hanging = arm.plant == "hanging_load"
    q0 = 0.0 if hanging else float(initial_angle)
    params.check_angle_range(q0, q0)
    xb = arm.bundle_offset_m + arm.lever_m * q0
    args = (mu.rest_length_m, mu.rest_radius_m, mu.a, mu.b)
    Vb = volume(xb, *args)
    Ab = active_area(xb, *args)
    supply = pw.precharge_pressure_pa

    if skipped_unit is not None and (params.valve_type != "mvs" or not 0 <= skipped_unit < n):
        raise ParameterError(f"skipped_unit must be an MVS unit in 0..{n - 1}, got {skipped_unit!r}")
    order = [j for j in range(n) if j != skipped_unit]  # physical units in recruitment order
    n_order = len(order)
    pressures = np.zeros(n)
    k0 = 1
    if not hanging:
        needed = arm.gravity_torque_nm * math.cos(q0) / arm.lever_m / Ab
        if needed > n_order * supply:
            raise ParameterError(
                f"the muscles cannot hold the arm at {math.degrees(q0):.2f} deg: it needs "
                f"{needed / 1e3:.0f} kPa in total, {n_order} units at {supply / 1e3:.0f} kPa give "
                f"{n_order * supply / 1e3:.0f} kPa (tip_mass_kg={arm.tip_mass_kg!r})"
            )
        k0 = min(int(needed // supply) + 1, n_order)
        for logical in range(k0 - 1):
            pressures[order[logical]] = supply
        pressures[order[k0 - 1]] = needed - (k0 - 1) * supply
    y[0] = q0
    y[sl["fluid_volume"]] = Vb * np.exp(pressures / mu.bulk_modulus_pa)

    spool = y[sl["spool"]]
    velocity = y[sl["spool_velocity"]]
    hyst = y[sl["hysteresis"]]
    if prescribed_spool_velocity is not None:
        spool[:] = 0.0
        velocity[:] = prescribed_spool_velocity
    elif params.valve_type == "orv":
        spool[0] = 2 * (k0 - 1) * w
    else:
        # where +-10 V settles: the full stroke with the regularized sgn (no
        # offset at rest), short of it by f_hs with the Dahl model
        dahl = va.hysteresis_model == "dahl"
        full = (1.0 - va.hysteresis_fraction) * w if dahl else w
        for logical, j in enumerate(order):
            if logical < k0 - 1:
                spool[j], hyst[j] = full, (1.0 if dahl else 0.0)
            elif logical > k0 - 1:
                spool[j], hyst[j] = -full, (-1.0 if dahl else 0.0)
        if skipped_unit is not None:
            spool[skipped_unit], hyst[skipped_unit] = -full, (-1.0 if dahl else 0.0)
    y[sl["gas_volume"]] = pw.initial_gas_volume_m3
    if pw.supply == "pump":
        speed, current = pw.steady_pump_state(pw.precharge_pressure_pa)
        y[sl["pump_speed"]] = speed
        y[sl["motor_current"]] = current
    return y, k0
