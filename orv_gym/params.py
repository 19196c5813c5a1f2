"""Parameter dataclasses, named presets and validation.

Every physical value is SI (Pa gauge, m, s, rad, kg) with the unit in its name.
Defaults are the study's Table 1 (spec section 9); values the study does not
give are ours and are explained in ``docs/model.md``.

Data flows one way: these dataclasses are validated here, packed into a flat
float vector by :func:`orv_gym.model.layout.pack_params` and only then seen by
the compiled model.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field, fields, replace
from typing import Any, Literal

LPM = 1.0e-3 / 60.0  # one litre per minute in m^3/s
GRAVITY = 9.81
# The model refuses bundle strains this close to the ideal muscle's window ends
# (the braid limit, where V -> 0, and the maximum contraction, where A_eff -> 0).
STRAIN_MARGIN = 1.0e-3

ValveType = Literal["orv", "mvs"]
CrossflowRule = Literal["max", "min", "series", "none", "gallery"]
CROSSFLOW_RULES = ("max", "min", "series", "none", "gallery")
InertiaModel = Literal["rigid", "tip_gravity_only"]


class ParameterError(ValueError):
    """A parameter set that the model refuses, with the offending name and value."""


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _is_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _positive(obj: Any, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not _is_real(value) or not math.isfinite(value) or value <= 0:
            raise ParameterError(
                f"{type(obj).__name__}.{name} must be a finite number > 0, got {value!r}"
            )


def _non_negative(obj: Any, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not _is_real(value) or not math.isfinite(value) or value < 0:
            raise ParameterError(
                f"{type(obj).__name__}.{name} must be a finite number >= 0, got {value!r}"
            )


@dataclass(frozen=True)
class MuscleParams:
    """Ideal McKibben muscle (Tondu & Lopez), spec section 2."""

    rest_length_m: float = 0.1778
    rest_radius_m: float = 0.0064
    rest_braid_angle_rad: float = math.radians(29.67)
    bulk_modulus_pa: float = 2.15e9  # fluid, constant

    def validate(self) -> None:
        _positive(self, "rest_length_m", "rest_radius_m", "bulk_modulus_pa")
        angle = self.rest_braid_angle_rad
        # a > b (a contraction window exists) needs tan^2(alpha0) < 2, i.e. alpha0 < 54.7 deg
        if not (_is_real(angle) and 0.0 < angle < math.atan(math.sqrt(2.0))):
            raise ParameterError(
                "MuscleParams.rest_braid_angle_rad must be in (0, 0.9553) rad "
                f"(below the 54.7 deg neutral angle), got {angle!r}"
            )

    @property
    def a(self) -> float:
        return 3.0 / math.tan(self.rest_braid_angle_rad) ** 2

    @property
    def b(self) -> float:
        return 1.0 / math.sin(self.rest_braid_angle_rad) ** 2

    @property
    def max_contraction_strain(self) -> float:
        """Strain where the active area vanishes, ``1 - sqrt(b/a)``."""
        return 1.0 - math.sqrt(self.b / self.a)

    @property
    def min_contraction_strain(self) -> float:
        """Strain (negative: extension) where the braid straightens and V = 0."""
        return 1.0 - 1.0 / math.cos(self.rest_braid_angle_rad)


@dataclass(frozen=True)
class ValveParams:
    """Spool valves (ORV and MVS share sizing and spool dynamics), spec section 3."""

    nominal_flow_m3_s: float = 63.0 * LPM
    # Calibrated to the ORV's 2 deg recruitment dip (docs/model.md, section 11): with Q_N = 63 l/min
    # this flow coefficient is that of 18.6 l/min at 3.5 MPa; preset "g761" keeps the G761 reading.
    nominal_pressure_drop_pa: float = 40e6
    rated_stroke_m: float = 10.82e-3  # = port width = land width (critically lapped)
    gain_pct_stroke_per_volt: float = 10.0  # K_v
    natural_frequency_rad_s: float = 2.0 * math.pi * 1800.0
    damping_ratio: float = 1.0
    hysteresis_fraction: float = 0.03  # f_hs, of rated stroke
    # How sgn(x') in the spool equation is made well-posed (docs/model.md):
    # "tanh": f_hs tanh(x' / v_h) with v_h = hysteresis_velocity_fraction * x_max * w_v;
    # "dahl": a Dahl hysteresis state that reverses over hysteresis_travel_fraction of stroke.
    hysteresis_model: Literal["tanh", "dahl"] = "tanh"
    hysteresis_velocity_fraction: float = 1.0e-3
    hysteresis_travel_fraction: float = 0.005
    # Below this pressure drop the orifice law turns laminar (C1 blend).
    transition_pressure_pa: float = 1.0e3
    # How ports open to one chamber exchange fluid (docs/model.md section 3): "max" (the study's eq. 4),
    # "min", "series" (direct port-to-port orifices), "none", or "gallery": no direct path; every valve's
    # supply and return galleries are chambers at one pressure, fed and drained through an orifice of
    # gallery_port_widths port widths (the MVS's valves too, each its own).
    crossflow_rule: CrossflowRule = "min"  # calibrated (docs/model.md)
    gallery_port_widths: float = 1.0
    # If set, replaces Q_N / sqrt(dp_N/2) / x_max (used by the bench scenario).
    flow_coefficient_override: float | None = None

    def validate(self) -> None:
        _positive(
            self,
            "nominal_flow_m3_s",
            "nominal_pressure_drop_pa",
            "rated_stroke_m",
            "gain_pct_stroke_per_volt",
            "natural_frequency_rad_s",
            "damping_ratio",
            "hysteresis_travel_fraction",
            "hysteresis_velocity_fraction",
            "transition_pressure_pa",
        )
        if self.hysteresis_model not in ("tanh", "dahl"):
            raise ParameterError(
                f"ValveParams.hysteresis_model must be 'tanh' or 'dahl', got {self.hysteresis_model!r}"
            )
        _non_negative(self, "hysteresis_fraction")
        if self.hysteresis_fraction >= 0.5:
            raise ParameterError(
                f"ValveParams.hysteresis_fraction must be < 0.5, got {self.hysteresis_fraction!r}"
            )
        if self.crossflow_rule not in CROSSFLOW_RULES:
            raise ParameterError(
                f"ValveParams.crossflow_rule must be one of {CROSSFLOW_RULES}, got {self.crossflow_rule!r}"
            )
        _positive(self, "gallery_port_widths")
        if self.flow_coefficient_override is not None:
            _positive(self, "flow_coefficient_override")

    @property
    def flow_coefficient(self) -> float:
        """c_v in m^3/s per (m of opening * sqrt(Pa))."""
        if self.flow_coefficient_override is not None:
            return self.flow_coefficient_override
        return (
            self.nominal_flow_m3_s
            / math.sqrt(self.nominal_pressure_drop_pa / 2.0)
            / self.rated_stroke_m
        )


@dataclass(frozen=True)
class ArmParams:
    """1-DOF arm (pulley, arm, tip mass), spec section 4.

    ``plant = "hanging_load"`` turns it into the bench rig of spec section 8: a
    mass ``tip_mass_kg`` hanging on the bundle, coordinate = bundle contraction
    in m, resting on a stop at zero contraction.
    """

    pulley_mass_kg: float = 1.0
    pulley_radius_m: float = 0.05
    arm_mass_kg: float = 0.5
    arm_length_m: float = 1.0
    tip_mass_kg: float = 2.2
    damping_nms_per_rad: float = 0.029
    bundle_offset_m: float = 0.014  # x_b0, calibrated (docs/model.md)
    inertia_model: InertiaModel = "tip_gravity_only"
    inertia_override_kgm2: float | None = None
    plant: Literal["arm", "hanging_load"] = "arm"
    gravity_m_s2: float = GRAVITY

    def validate(self) -> None:
        _positive(
            self,
            "pulley_mass_kg",
            "pulley_radius_m",
            "arm_mass_kg",
            "arm_length_m",
            "tip_mass_kg",
            "gravity_m_s2",
        )
        _non_negative(self, "damping_nms_per_rad")
        if not _is_real(self.bundle_offset_m) or not math.isfinite(self.bundle_offset_m):
            raise ParameterError(f"ArmParams.bundle_offset_m must be finite, got {self.bundle_offset_m!r}")
        if self.inertia_model not in ("rigid", "tip_gravity_only"):
            raise ParameterError(
                "ArmParams.inertia_model must be 'rigid' or 'tip_gravity_only', "
                f"got {self.inertia_model!r}"
            )
        if self.plant not in ("arm", "hanging_load"):
            raise ParameterError(f"ArmParams.plant must be 'arm' or 'hanging_load', got {self.plant!r}")
        if self.inertia_override_kgm2 is not None:
            _positive(self, "inertia_override_kgm2")

    @property
    def inertia_kgm2(self) -> float:
        """Moment of inertia about the pivot (kg m^2); kg for the hanging load."""
        if self.plant == "hanging_load":
            return self.tip_mass_kg
        if self.inertia_override_kgm2 is not None:
            return self.inertia_override_kgm2
        base = (
            self.pulley_mass_kg * self.pulley_radius_m**2 / 2.0
            + self.arm_mass_kg * self.arm_length_m**2 / 3.0
        )
        if self.inertia_model == "rigid":
            base += self.tip_mass_kg * self.arm_length_m**2
        return base

    @property
    def gravity_torque_nm(self) -> float:
        """Amplitude of tau_load = amplitude * cos(theta) (N m); N for the hanging load."""
        if self.plant == "hanging_load":
            return self.tip_mass_kg * self.gravity_m_s2
        g = self.gravity_m_s2
        return self.tip_mass_kg * g * self.arm_length_m + self.arm_mass_kg * g * self.arm_length_m / 2.0

    @property
    def lever_m(self) -> float:
        """dx_b / dq: pulley radius for the arm, 1 for the hanging load."""
        return 1.0 if self.plant == "hanging_load" else self.pulley_radius_m


@dataclass(frozen=True)
class PowerUnitParams:
    """Hydraulic power unit: accumulator, motor-pump, relief valve (spec section 5).

    ``supply = "regulated"`` replaces the motor-pump by a pressure regulator
    (the bench's pressurized water column) feeding the gas cushion through a
    linear conductance.
    """

    precharge_pressure_pa: float = 760e3  # P_si
    initial_gas_volume_m3: float = 3.8e-4  # V_si
    atmospheric_pressure_pa: float = 101.325e3
    gas_law: Literal["absolute", "gauge"] = "absolute"
    motor_inductance_h: float = 1.1e-4
    motor_resistance_ohm: float = 0.45
    motor_back_emf_v_s_per_rad: float = 0.017
    motor_torque_nm_per_a: float = 0.017
    motor_voltage_v: float = 10.0
    pump_inertia_kgm2: float = 9.45e-5
    pump_displacement_m3_per_rad: float = 2.0e-7
    relief_set_pressure_pa: float | None = None  # None: = precharge (spec section 5)
    # The relief valve passes the pump's steady flow at the set pressure and
    # cracks this far below it (a proportional relief characteristic).
    relief_override_pa: float = 10e3
    supply: Literal["pump", "regulated"] = "pump"
    regulator_conductance_m3_s_per_pa: float = 8.0e-9

    def validate(self) -> None:
        _positive(
            self,
            "precharge_pressure_pa",
            "initial_gas_volume_m3",
            "motor_inductance_h",
            "motor_resistance_ohm",
            "motor_back_emf_v_s_per_rad",
            "motor_torque_nm_per_a",
            "pump_inertia_kgm2",
            "pump_displacement_m3_per_rad",
            "relief_override_pa",
            "regulator_conductance_m3_s_per_pa",
        )
        _non_negative(self, "atmospheric_pressure_pa", "motor_voltage_v")
        if self.gas_law not in ("absolute", "gauge"):
            raise ParameterError(f"PowerUnitParams.gas_law must be 'absolute' or 'gauge', got {self.gas_law!r}")
        if self.supply not in ("pump", "regulated"):
            raise ParameterError(f"PowerUnitParams.supply must be 'pump' or 'regulated', got {self.supply!r}")
        if self.relief_set_pressure_pa is not None:
            _positive(self, "relief_set_pressure_pa")

    @property
    def relief_pressure_pa(self) -> float:
        return self.precharge_pressure_pa if self.relief_set_pressure_pa is None else self.relief_set_pressure_pa

    def steady_pump_state(self, supply_pressure_pa: float) -> tuple[float, float]:
        """(pump speed rad/s, motor current A) in steady state at a given supply pressure."""
        current = self.pump_displacement_m3_per_rad * supply_pressure_pa / self.motor_torque_nm_per_a
        speed = (self.motor_voltage_v - self.motor_resistance_ohm * current) / self.motor_back_emf_v_s_per_rad
        return max(speed, 0.0), current


CONTROLLER_LAWS = ("corrected", "study")


@dataclass(frozen=True)
class ControllerParams:
    """The study's feedforward + PI baseline with orderly recruitment (spec section 6)."""

    kp_v_per_rad: float = 53.1
    ki_v_per_rad_s: float = 27.2
    kth: float = 1.0  # priming threshold factor in (0, 1]
    # Priming (not given by the study; docs/model.md): open the primed unit
    # this far (fraction of stroke) until its pressure exceeds
    # priming_detect_pa, then hold it near priming_hold_pa.
    priming_fill_fraction: float = 0.1
    priming_detect_pa: float = 10e3
    priming_hold_pa: float = 5e3
    priming_gain_per_pa: float = 2.0e-6  # opening (fraction of stroke) per Pa of hold error
    anti_windup: bool = True
    # "corrected" (default) or "study" (the study's printed law, unchanged);
    # the corrected law's additions act only in recruitment states >= 2, once
    # the recruited unit has turned taut (docs/model.md, section 7).
    law: str = "corrected"
    gain_reference_drop_pa: float = 200e3  # drop the study's PI gains are referred to

    def validate(self) -> None:
        if self.law not in CONTROLLER_LAWS:
            raise ParameterError(f"ControllerParams.law must be one of {CONTROLLER_LAWS}, got {self.law!r}")
        _positive(self, "gain_reference_drop_pa")
        _non_negative(self, "kp_v_per_rad", "ki_v_per_rad_s", "priming_gain_per_pa")
        _positive(self, "priming_fill_fraction", "priming_detect_pa")
        _non_negative(self, "priming_hold_pa")
        if not (_is_real(self.kth) and math.isfinite(self.kth) and 0.0 < self.kth <= 1.0):
            raise ParameterError(f"ControllerParams.kth must be in (0, 1], got {self.kth!r}")
        if self.priming_fill_fraction > 1.0:
            raise ParameterError(
                f"ControllerParams.priming_fill_fraction must be <= 1, got {self.priming_fill_fraction!r}"
            )


# the fast path's loops by name (orv_gym.integrate.fast.METHODS, kept equal by a test)
SOLVER_METHODS = ("ros2", "exact_spool")


@dataclass(frozen=True)
class SolverParams:
    """Fast-path integration settings.

    ``substeps``: the largest substep is ``control_dt_s / substeps``; the
    embedded error estimate refines below it (the spool transient after each
    input change). ``tolerance`` scales the per-state error scales of
    :func:`orv_gym.integrate.fast.error_scale`. ``method``: the fast path's
    loop (``orv_gym.integrate.fast.METHODS``): "exact_spool" (the default, the
    ``-v1`` envs' solver) or "ros2" (the ``-v0`` envs' solver). Defaults chosen by the
    fast-vs-reference agreement study in docs/model.md.
    """

    control_dt_s: float = 1.0e-3
    substeps: int = 6  # the -v1 envs'; v0 (ros2) keeps 4 (orv_gym.versions)
    tolerance: float = 1.0
    method: str = "exact_spool"

    def validate(self) -> None:
        _positive(self, "control_dt_s", "tolerance")
        if not _is_int(self.substeps) or self.substeps < 1:
            raise ParameterError(f"SolverParams.substeps must be an int >= 1, got {self.substeps!r}")
        if self.method not in SOLVER_METHODS:
            raise ParameterError(f"SolverParams.method must be one of {SOLVER_METHODS}, got {self.method!r}")


@dataclass(frozen=True)
class SystemParams:
    """Everything the plant needs: muscles, valves, arm, power unit, and the architecture."""

    valve_type: ValveType = "orv"
    n_units: int = 2
    muscle: MuscleParams = field(default_factory=MuscleParams)
    valve: ValveParams = field(default_factory=ValveParams)
    arm: ArmParams = field(default_factory=ArmParams)
    power: PowerUnitParams = field(default_factory=PowerUnitParams)

    def validate(self) -> SystemParams:
        if self.valve_type not in ("orv", "mvs"):
            raise ParameterError(f"SystemParams.valve_type must be 'orv' or 'mvs', got {self.valve_type!r}")
        if not _is_int(self.n_units) or self.n_units < 2:
            raise ParameterError(f"SystemParams.n_units must be an int >= 2, got {self.n_units!r}")
        if self.n_units > 16:
            raise ParameterError(f"SystemParams.n_units must be <= 16, got {self.n_units!r}")
        groups = (("muscle", MuscleParams), ("valve", ValveParams), ("arm", ArmParams), ("power", PowerUnitParams))
        for name, kind in groups:
            if not isinstance(getattr(self, name), kind):
                raise ParameterError(
                    f"SystemParams.{name} must be a {kind.__name__}, got {getattr(self, name)!r}"
                )
        self.muscle.validate()
        self.valve.validate()
        self.arm.validate()
        self.power.validate()
        return self

    @property
    def n_spools(self) -> int:
        return 1 if self.valve_type == "orv" else self.n_units

    def with_overrides(self, **overrides: Any) -> SystemParams:
        """Replace fields by dotted names, e.g. ``{"arm.tip_mass_kg": 1.0}``."""
        return apply_overrides(self, overrides)

    def bundle_strain(self, angle: float) -> float:
        return (self.arm.bundle_offset_m + self.arm.lever_m * angle) / self.muscle.rest_length_m

    def check_angle_range(self, angle_min_rad: float, angle_max_rad: float) -> None:
        """Refuse an operating range that leaves the ideal muscle's valid window."""
        lo = self.muscle.min_contraction_strain + STRAIN_MARGIN
        hi = self.muscle.max_contraction_strain - STRAIN_MARGIN
        for angle in (angle_min_rad, angle_max_rad):
            eps = self.bundle_strain(angle)
            if not (lo < eps < hi):
                raise ParameterError(
                    f"angle {math.degrees(angle):.2f} deg gives bundle strain {eps:.4f}, outside the "
                    f"ideal muscle's window ({lo:.4f}, {hi:.4f}); check ArmParams.bundle_offset_m="
                    f"{self.arm.bundle_offset_m!r} and the trajectory"
                )


def apply_overrides(obj: Any, overrides: dict[str, Any]) -> Any:
    """Return a copy of a (nested) frozen dataclass with dotted-name fields replaced."""
    nested: dict[str, dict[str, Any]] = {}
    direct: dict[str, Any] = {}
    names = {f.name for f in fields(obj)}
    for key, value in overrides.items():
        head, _, rest = key.partition(".")
        if head not in names:
            raise ParameterError(
                f"unknown parameter {key!r} for {type(obj).__name__}; known: {sorted(names)}"
            )
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            direct[head] = value
    for head, sub in nested.items():
        current = getattr(obj, head)
        if not dataclasses.is_dataclass(current):
            raise ParameterError(f"parameter {head!r} of {type(obj).__name__} has no sub-fields")
        direct[head] = apply_overrides(current, sub)
    return replace(obj, **direct)


# ---------------------------------------------------------------------------
# Presets. The calibration that picks "default" is in docs/model.md and is
# rerun by benchmarks/calibrate.py.


def _preset_default() -> SystemParams:
    return SystemParams()


def _preset_v0() -> SystemParams:
    """The plant of the ``-v0`` envs, frozen: the first release's calibration, every value spelled out.

    Later calibrations change the dataclass defaults (``default``); this preset does not follow them, so
    ``orv_gym/ORVArm-v0`` keeps its dynamics exactly (a test pins its reference-case IAE).
    """
    return SystemParams(
        muscle=MuscleParams(rest_length_m=0.1778, rest_radius_m=0.0064, rest_braid_angle_rad=math.radians(29.67),
                            bulk_modulus_pa=2.15e9),
        valve=ValveParams(nominal_flow_m3_s=63.0 * LPM, nominal_pressure_drop_pa=40e6, rated_stroke_m=10.82e-3,
                          gain_pct_stroke_per_volt=10.0, natural_frequency_rad_s=2.0 * math.pi * 1800.0,
                          damping_ratio=1.0, hysteresis_fraction=0.03, hysteresis_model="tanh",
                          hysteresis_velocity_fraction=1.0e-3, hysteresis_travel_fraction=0.005,
                          transition_pressure_pa=1.0e3, crossflow_rule="min"),
        arm=ArmParams(pulley_mass_kg=1.0, pulley_radius_m=0.05, arm_mass_kg=0.5, arm_length_m=1.0, tip_mass_kg=2.2,
                      damping_nms_per_rad=0.029, bundle_offset_m=0.014, inertia_model="tip_gravity_only"),
        power=PowerUnitParams(precharge_pressure_pa=760e3, initial_gas_volume_m3=3.8e-4,
                              atmospheric_pressure_pa=101.325e3, gas_law="absolute", motor_inductance_h=1.1e-4,
                              motor_resistance_ohm=0.45, motor_back_emf_v_s_per_rad=0.017,
                              motor_torque_nm_per_a=0.017, motor_voltage_v=10.0, pump_inertia_kgm2=9.45e-5,
                              pump_displacement_m3_per_rad=2.0e-7, relief_override_pa=10e3),
    )


def controller_v0() -> ControllerParams:
    """The baseline's design settings of the ``-v0`` envs, frozen like :func:`_preset_v0` (k_th and law aside)."""
    return ControllerParams(kp_v_per_rad=53.1, ki_v_per_rad_s=27.2, priming_fill_fraction=0.1,
                            priming_detect_pa=10e3, priming_hold_pa=5e3, priming_gain_per_pa=2.0e-6,
                            anti_windup=True, gain_reference_drop_pa=200e3)


def _preset_rigid() -> SystemParams:
    return SystemParams(arm=ArmParams(inertia_model="rigid"))


def _preset_g761() -> SystemParams:
    """The previous default: dp_N = 3.5 MPa, the G761 rating per metering land."""
    return SystemParams(valve=ValveParams(nominal_pressure_drop_pa=3.5e6))


def _preset_study_literal() -> SystemParams:
    """The study's printed values where ours differ: dp_N = 350 kPa, max cross-flow, gauge gas law."""
    return SystemParams(
        power=PowerUnitParams(gas_law="gauge"),
        valve=ValveParams(crossflow_rule="max", nominal_pressure_drop_pa=350e3),
    )


def _preset_gallery() -> SystemParams:
    """The physically consistent reading of the ORV's flow: one chamber per valve side, the G761 rating per land.

    No direct port-to-port path (``crossflow_rule="gallery"``, inlet one port width); the ORV's 2 deg dip then
    needs dp_N = 3.1-3.5 MPa (benchmarks/results/findings_readings.md), the G761 family's 3.5 MPa per land.
    """
    return SystemParams(valve=ValveParams(crossflow_rule="gallery", gallery_port_widths=1.0,
                                          nominal_pressure_drop_pa=3.5e6))


def bench_flow_coefficient(
    spool_diameter_m: float = 0.0254, discharge_coefficient: float = 0.611, density_kg_m3: float = 998.0
) -> float:
    """c_v = pi d_v alpha_d sqrt(2 / rho) for the bench valve (spec section 8)."""
    return math.pi * spool_diameter_m * discharge_coefficient * math.sqrt(2.0 / density_kg_m3)


def _preset_bench() -> SystemParams:
    return SystemParams(
        valve_type="orv",
        n_units=2,
        muscle=MuscleParams(
            rest_length_m=0.127,
            rest_radius_m=0.0064,
            rest_braid_angle_rad=math.radians(29.67),
            bulk_modulus_pa=9.89e7,
        ),
        valve=ValveParams(rated_stroke_m=3.0e-3, flow_coefficient_override=bench_flow_coefficient()),
        arm=ArmParams(
            plant="hanging_load",
            tip_mass_kg=11.1 / GRAVITY,
            bundle_offset_m=0.0,
            damping_nms_per_rad=100.0,  # N s/m on the load (about half critical); docs/model.md
        ),
        power=PowerUnitParams(
            supply="regulated",
            precharge_pressure_pa=207e3,
            initial_gas_volume_m3=5.0e-4,
        ),
    )


PRESETS = {
    "default": _preset_default,
    "v0": _preset_v0,
    "rigid": _preset_rigid,
    "g761": _preset_g761,
    "study_literal": _preset_study_literal,
    "gallery": _preset_gallery,
    "bench": _preset_bench,
}


def preset(name: str, **overrides: Any) -> SystemParams:
    """A named parameter set, optionally with dotted-name overrides; validated."""
    try:
        factory = PRESETS[name]
    except KeyError:
        raise ParameterError(f"unknown preset {name!r}; known presets: {sorted(PRESETS)}") from None
    params = factory()
    if overrides:
        params = apply_overrides(params, overrides)
    return params.validate()
