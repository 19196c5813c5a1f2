"""Flat layouts shared by Python and the compiled model: parameter, state and quadrature vectors, status codes.

The compiled model sees parameters as one float64 vector and the plant state
as one float64 vector; a step reports one of the ``STATUS_*`` codes
(:data:`STATUS_NAMES` gives their text, for results; the envs' info carries the code, ``status_code``,
named by ``orv_gym.envs.STATUS_NAMES``). The index constants here are module globals, which
numba freezes into the compiled code.

State vector (``n`` muscles, ``ns`` spools: 1 for the ORV, ``n`` for the MVS)::

    [q, q_dot,                 arm angle (rad) and rate, or load contraction (m)
     m_1 .. m_n,               muscle fluid volume at zero pressure (m^3)
     s_1 .. s_ns,              spool positions (m)
     sdot_1 .. sdot_ns,        spool velocities (m/s)
     h_1 .. h_ns,              Dahl hysteresis states (-1 .. 1; constant 0 with tanh)
     V_gas, w_pump, I_motor]   accumulator gas volume, pump speed, motor current

Quadratures (metrics and conservation ledgers) live in a separate vector,
integrated alongside by the same solver, because they never feed back.

Every module imports this one as ``L`` (``from ..model import layout as L``):
the one short alias the package keeps, because the compiled code indexes the
vectors on nearly every line (``p[L.P_K]``, ``y[L.Y_FLUID0 + i]``).
"""

from __future__ import annotations

import numpy as np

from ..params import SystemParams

# --- parameter vector indices ------------------------------------------------
P_N_UNITS = 0
P_VALVE_TYPE = 1  # 0 = ORV, 1 = MVS
P_L0 = 2
P_R0 = 3
P_A = 4  # Tondu a = 3 / tan^2(alpha0)
P_B = 5  # Tondu b = 1 / sin^2(alpha0)
P_K = 6  # bulk modulus
P_EPS_MIN = 7
P_EPS_MAX = 8
P_CV = 9
P_XMAX = 10  # port width = rated stroke
P_KV = 11  # % stroke per volt
P_WV = 12
P_DV = 13
P_FHS = 14
P_HYST_TRAVEL = 15  # m
P_DP_TR = 16
P_XF_RULE = 17  # 0 none, 1 max, 2 min, 3 series, 4 gallery (one chamber)
P_INERTIA = 18
P_DAMPING = 19
P_GRAV_AMP = 20
P_XB0 = 21
P_LEVER = 22
P_PLANT = 23  # 0 arm, 1 hanging load
P_PSI = 24
P_VSI = 25
P_PATM = 26
P_GAS_ABS = 27  # 1 absolute, 0 gauge
P_LM = 28
P_RM = 29
P_KB = 30
P_KM = 31
P_VMOTOR = 32
P_JP = 33
P_DP = 34
P_RELIEF_CRACK = 35
P_RELIEF_GAIN = 36
P_SUPPLY = 37  # 0 pump, 1 regulated
P_REG_GAIN = 38
P_REG_PRESSURE = 39
P_SPOOL_MODE = 40  # 0 second-order dynamics, 1 prescribed velocity
P_S_MIN = 41
P_S_MAX = 42
P_HYST_MODEL = 43  # 0 tanh regularization, 1 Dahl
P_HYST_VELOCITY = 44  # m/s, tanh regularization velocity
N_PARAMS = 45 + 16 + 6 + 2
HYST_TANH = 0
HYST_DAHL = 1
# faults (set by the environments; zero in the nominal model): a leak orifice
# from each muscle to the reservoir, Q_leak = c_leak g(P), with c_leak in
# m^3/(s sqrt(Pa)); a pending leak that starts at a given time; a payload step
P_MAX_UNITS = 16
P_LEAK0 = 45  # .. P_LEAK0 + 15: active leak coefficient per muscle
P_FAULT_ONSET = P_LEAK0 + P_MAX_UNITS  # s; a pending leak starts here (inf: none)
P_FAULT_UNIT = P_FAULT_ONSET + 1
P_FAULT_COEFF = P_FAULT_ONSET + 2
P_PAYLOAD_TIME = P_FAULT_ONSET + 3  # s; the tip mass steps here (inf: never)
P_PAYLOAD_GRAV = P_FAULT_ONSET + 4  # gravity torque amplitude after the step
P_PAYLOAD_INERTIA = P_FAULT_ONSET + 5  # inertia after the step
# the gallery flow model (crossflow_rule "gallery"): conductance of the orifice from the supply into each
# valve's supply gallery and from its return gallery to the reservoir, m^3/(s sqrt(Pa))
P_GALLERY_SUPPLY = P_FAULT_ONSET + 6
P_GALLERY_RETURN = P_FAULT_ONSET + 7

VALVE_ORV = 0
VALVE_MVS = 1
RULE_NONE = 0
RULE_MAX = 1
RULE_MIN = 2
RULE_SERIES = 3
RULE_GALLERY = 4
CROSSFLOW_RULES = {"none": RULE_NONE, "max": RULE_MAX, "min": RULE_MIN, "series": RULE_SERIES,
                   "gallery": RULE_GALLERY}
PLANT_ARM = 0
PLANT_HANGING = 1
SUPPLY_PUMP = 0
SUPPLY_REGULATED = 1
SPOOL_DYNAMIC = 0
SPOOL_PRESCRIBED = 1

# --- status codes of the model, the integrators and the environments' steps --------
STATUS_OK = 0
STATUS_STRAIN_OUT_OF_RANGE = 1  # a muscle left its contraction-strain range (the arm dropped out of it)
STATUS_NON_FINITE = 2  # the state is no longer finite
#: status code -> its name
STATUS_NAMES = {STATUS_OK: "ok", STATUS_STRAIN_OUT_OF_RANGE: "muscle_strain_out_of_range",
                STATUS_NON_FINITE: "non_finite_state"}

# --- state vector positions (see the module docstring; state_slices names them all) --------
Y_ANGLE = 0
Y_RATE = 1
Y_FLUID0 = 2  # the n muscle fluid volumes start here, then the spools: Y_FLUID0 + n

# --- quadrature vector indices ------------------------------------------------
QD_WORK = 0  # W_bundle = int F_bundle x_b' dt (J)
QD_E_IN = 1  # spec's E_in = int P_s sum_i V_i' dt (J)
QD_E_SUPPLY = 2  # int P_s Q_from_supply dt (J): hydraulic energy drawn from the supply
QD_V_SUPPLY = 3  # fluid out of the supply gallery into ports (m^3)
QD_V_VENT = 4  # fluid vented to the reservoir through ports (m^3)
QD_V_PUMP = 5  # fluid pumped / regulated into the accumulator (m^3)
QD_V_RELIEF = 6  # fluid returned by the relief valve (m^3)
QD_E_DAMP = 7  # energy dissipated by arm damping (J)
N_QUAD = 8


def state_size(n_units: int, n_spools: int) -> int:
    return Y_FLUID0 + n_units + 3 * n_spools + 3


def state_slices(n_units: int, n_spools: int) -> dict[str, slice | int]:
    """Named positions in the state vector (for Python-side readers)."""
    m0 = Y_FLUID0
    s0 = m0 + n_units
    v0 = s0 + n_spools
    h0 = v0 + n_spools
    g0 = h0 + n_spools
    return {
        "angle": Y_ANGLE,
        "rate": Y_RATE,
        "fluid_volume": slice(m0, s0),
        "spool": slice(s0, v0),
        "spool_velocity": slice(v0, h0),
        "hysteresis": slice(h0, g0),
        "gas_volume": g0,
        "pump_speed": g0 + 1,
        "motor_current": g0 + 2,
    }


def spool_limits(params: SystemParams) -> tuple[float, float]:
    w = params.valve.rated_stroke_m
    if params.valve_type == "orv":
        return -w, (2 * params.n_units - 1) * w
    return -w, w


def input_limits(params: SystemParams) -> tuple[float, float]:
    """Valve input range in volts (spec 3.3 / 3.4)."""
    if params.valve_type == "orv":
        return -10.0, 10.0 * (2 * params.n_units - 1)
    return -10.0, 10.0


def pack_params(params: SystemParams, spool_mode: int = SPOOL_DYNAMIC) -> np.ndarray:
    """Validated dataclasses -> the flat vector the compiled model reads."""
    params.validate()
    mu, va, arm, pw = params.muscle, params.valve, params.arm, params.power
    p = np.zeros(N_PARAMS)
    p[P_N_UNITS] = params.n_units
    p[P_VALVE_TYPE] = VALVE_ORV if params.valve_type == "orv" else VALVE_MVS
    p[P_L0] = mu.rest_length_m
    p[P_R0] = mu.rest_radius_m
    p[P_A] = mu.a
    p[P_B] = mu.b
    p[P_K] = mu.bulk_modulus_pa
    p[P_EPS_MIN] = mu.min_contraction_strain
    p[P_EPS_MAX] = mu.max_contraction_strain
    p[P_CV] = va.flow_coefficient
    p[P_XMAX] = va.rated_stroke_m
    p[P_KV] = va.gain_pct_stroke_per_volt
    p[P_WV] = va.natural_frequency_rad_s
    p[P_DV] = va.damping_ratio
    p[P_FHS] = va.hysteresis_fraction
    p[P_HYST_TRAVEL] = va.hysteresis_travel_fraction * va.rated_stroke_m
    p[P_HYST_MODEL] = HYST_TANH if va.hysteresis_model == "tanh" else HYST_DAHL
    p[P_HYST_VELOCITY] = va.hysteresis_velocity_fraction * va.rated_stroke_m * va.natural_frequency_rad_s
    p[P_DP_TR] = va.transition_pressure_pa
    p[P_XF_RULE] = CROSSFLOW_RULES[va.crossflow_rule]
    p[P_GALLERY_SUPPLY] = va.flow_coefficient * va.rated_stroke_m * va.gallery_port_widths
    p[P_GALLERY_RETURN] = p[P_GALLERY_SUPPLY]
    p[P_INERTIA] = arm.inertia_kgm2
    p[P_DAMPING] = arm.damping_nms_per_rad
    p[P_GRAV_AMP] = arm.gravity_torque_nm
    p[P_XB0] = arm.bundle_offset_m
    p[P_LEVER] = arm.lever_m
    p[P_PLANT] = PLANT_ARM if arm.plant == "arm" else PLANT_HANGING
    p[P_PSI] = pw.precharge_pressure_pa
    p[P_VSI] = pw.initial_gas_volume_m3
    p[P_PATM] = pw.atmospheric_pressure_pa
    p[P_GAS_ABS] = 1.0 if pw.gas_law == "absolute" else 0.0
    p[P_LM] = pw.motor_inductance_h
    p[P_RM] = pw.motor_resistance_ohm
    p[P_KB] = pw.motor_back_emf_v_s_per_rad
    p[P_KM] = pw.motor_torque_nm_per_a
    p[P_VMOTOR] = pw.motor_voltage_v
    p[P_JP] = pw.pump_inertia_kgm2
    p[P_DP] = pw.pump_displacement_m3_per_rad
    relief = pw.relief_pressure_pa
    steady_speed, _ = pw.steady_pump_state(relief)
    p[P_RELIEF_CRACK] = relief - pw.relief_override_pa
    # passes the pump's steady flow at the set pressure
    p[P_RELIEF_GAIN] = pw.pump_displacement_m3_per_rad * steady_speed / pw.relief_override_pa
    p[P_SUPPLY] = SUPPLY_PUMP if pw.supply == "pump" else SUPPLY_REGULATED
    p[P_REG_GAIN] = pw.regulator_conductance_m3_s_per_pa
    p[P_REG_PRESSURE] = pw.precharge_pressure_pa
    p[P_SPOOL_MODE] = spool_mode
    s_min, s_max = spool_limits(params)
    p[P_S_MIN] = s_min
    p[P_S_MAX] = s_max
    p[P_FAULT_ONSET] = np.inf
    p[P_PAYLOAD_TIME] = np.inf
    return p
