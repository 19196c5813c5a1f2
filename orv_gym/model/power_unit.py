"""Hydraulic power unit, spec section 5: accumulator, motor-pump, relief valve."""

from __future__ import annotations

from ..compiled import compiled


@compiled
def supply_pressure(gas_volume, precharge, initial_gas_volume, atmospheric, absolute):
    """Isothermal gas: P_s = (P_si + P_atm) V_si / V_gas - P_atm (or the gauge form)."""
    if absolute:
        return (precharge + atmospheric) * initial_gas_volume / gas_volume - atmospheric
    return precharge * initial_gas_volume / gas_volume


@compiled
def supply_pressure_slope(gas_volume, precharge, initial_gas_volume, atmospheric, absolute):
    """dP_s/dV_gas."""
    if absolute:
        return -(precharge + atmospheric) * initial_gas_volume / (gas_volume * gas_volume)
    return -precharge * initial_gas_volume / (gas_volume * gas_volume)


@compiled
def relief_flow(supply_p, crack_pressure, gain):
    """Proportional relief: opens at the crack pressure, passes the pump's flow at the set pressure."""
    if supply_p > crack_pressure:
        return gain * (supply_p - crack_pressure), gain
    return 0.0, 0.0
