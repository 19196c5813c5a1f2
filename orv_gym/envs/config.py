"""The envs' configuration: what the keyword arguments of ``gym.make(id, **kwargs)`` say, validated once.

:class:`EnvConfig` is a frozen dataclass with one field per keyword argument
of ``ORVArmEnv`` / ``MVSArmEnv`` (and ``valve_type``, which the env class
fixes). Building one checks every value, with an error naming the setting and
the bad value, resolves the version's defaults (:meth:`EnvConfig.version_defaults`)
and builds what the checks need anyway (the nominal plant, the solver settings,
the parsed faults), so the env's constructor only reads it. The env keeps its
config as ``env.unwrapped.config``::

    config = env.unwrapped.config
    clone = gym.make(config.env_id, **config.as_kwargs())  # the same env
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar, cast

import numpy as np

from ..model.initial import initial_state
from ..params import CONTROLLER_LAWS, PRESETS, ParameterError, SolverParams, SystemParams, preset
from ..tasks import PAPER_RISES_DEG, RISE_PLACEMENTS, placed_task
from ..versions import LATEST_VERSION, VERSIONS, env_id
from .faults import FaultConfig, parse_faults
from .info import RANDOMIZABLE
from .ranges import positive_range

VALVE_TYPES = ("orv", "mvs")
ACTION_MODES = ("direct", "residual", "threshold")
RENDER_MODES = ["rgb_array", "human"]  # a list, as Gymnasium's ``metadata["render_modes"]``
NOISE_KEYS = ("angle_rad", "pressure_pa")
DEFAULT_PREVIEW_S = (0.01, 0.02, 0.05, 0.1)
DEFAULT_RENDER_FPS = 50  # frames (one per agent step) per second of video: 20 x slowed at agent_dt = 1 ms
KTH_FROM_TABLE = "table"  # kth=: each episode's k_th from the shipped per-task table (residual mode)
MIN_PERIOD_CONTROL_STEPS = 10  # the shortest rise period, in control periods
# the presets an env may use: "bench" is the simulator benchmark's plant, not a task's
ENV_PRESETS = sorted(name for name in PRESETS if name != "bench")


@dataclass(frozen=True)
class RewardWeights:
    """reward = -(tracking * ``|theta_ref - theta|`` dt + energy * supply energy + failure * terminated)."""

    tracking_per_rad_s: float = 100.0
    energy_per_j: float = 1.0e-3
    failure: float = 1.0


def _is_real(value: Any) -> bool:
    """A real number (numpy's included), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _is_finite_at_least(value: Any, minimum: float) -> bool:
    return _is_real(value) and math.isfinite(value) and value >= minimum


def _is_choice(value: Any, known: Any) -> bool:
    return isinstance(value, str) and value in known


@dataclass(frozen=True)
class EnvConfig:
    """One env's settings: the keyword arguments of ``gym.make(id, **kwargs)``, validated and resolved.

    The fields are the env's keyword arguments (the env docstring's Arguments
    section says what each means), plus ``valve_type`` ("orv" | "mvs"), which
    the env class fixes. A field left ``None`` takes the version's value
    (:meth:`version_defaults`: the preset, the solver's method and substeps,
    the rise placement, the task's masses) or, for ``agent_dt``,
    ``control_dt``. Once built, a config holds every value resolved and in one
    form: ``agent_dt`` the multiple of ``control_dt`` the env runs,
    ``dtheta_deg``, ``mass_kg``, ``period_s`` and every ``randomize`` entry a
    ``(low, high)`` tuple of floats, ``obs_noise`` both keys, ``preview_s`` a
    tuple, ``overrides`` a dict; so ``EnvConfig(**config.as_kwargs())`` (and
    ``gym.make(config.env_id, **config.as_kwargs())``) gives an equal config.
    A bad value raises ``ValueError`` naming the setting and the value.

    What the checks build is kept, not compared: ``nominal`` (the nominal
    plant), ``solver`` (the fast solver's settings), ``fault_config`` (the
    parsed ``faults``).

    Frozen, but its dicts are plain dicts (so that it pickles): do not change
    them in place. ``dataclasses.replace`` keeps the resolved fields, so to
    change ``version`` pass the version-dependent ones again (or ``None``).
    """

    valve_type: str = "orv"
    version: str = LATEST_VERSION
    units: int = 2
    preset_name: str | None = None
    overrides: dict[str, Any] | None = None
    control_dt: float = 1.0e-3
    agent_dt: float | None = None
    dtheta_deg: float | Sequence[float] = (min(PAPER_RISES_DEG), max(PAPER_RISES_DEG))
    mass_kg: float | Sequence[float] | None = None
    period_s: float | Sequence[float] = 0.5
    hold_s: float = 0.0
    rise_placement: str | None = None
    kth: float | str = 1.0
    controller: str = "corrected"
    action_mode: str = "direct"
    residual_scale_v: float = 2.0
    reward_tracking: float = RewardWeights.tracking_per_rad_s
    reward_energy: float = RewardWeights.energy_per_j
    reward_failure: float = RewardWeights.failure
    obs_noise: dict[str, float] | None = None
    randomize: dict[str, Sequence[float]] | None = None
    preview_s: Sequence[float] = DEFAULT_PREVIEW_S
    faults: dict[str, Any] | str | None = None
    solver_substeps: int | None = None
    solver_tolerance: float = SolverParams.tolerance
    solver_method: str | None = None
    render_mode: str | None = None
    render_fps: float = DEFAULT_RENDER_FPS
    # built by the checks (not keyword arguments, not compared)
    nominal: SystemParams = field(init=False, repr=False, compare=False)
    solver: SolverParams = field(init=False, repr=False, compare=False)
    fault_config: FaultConfig = field(init=False, repr=False, compare=False)

    #: the fields the env class fixes rather than a keyword argument
    CLASS_FIELDS: ClassVar[tuple[str, ...]] = ("valve_type",)
    __hash__ = None  # type: ignore[assignment]  # it holds dicts: compared by value, not hashed

    # ------------------------------------------------------------------ construction
    @classmethod
    def keyword_names(cls) -> tuple[str, ...]:
        """The env's keyword arguments, in order: the fields but ``valve_type``."""
        return tuple(f.name for f in fields(cls) if f.init and f.name not in cls.CLASS_FIELDS)

    @classmethod
    def from_kwargs(cls, valve_type: str, owner: str = "the env", **kwargs: Any) -> EnvConfig:
        """The config of ``owner`` (a name for the error message) of ``valve_type`` made with ``kwargs``.

        An unknown keyword is a ``TypeError`` naming it, as for any Python call.
        """
        names = cls.keyword_names()
        unknown = [key for key in kwargs if key not in names]
        if unknown:
            raise TypeError(f"{owner} got an unexpected keyword argument {unknown[0]!r}; "
                            f"its keyword arguments: {', '.join(names)}")
        return cls(valve_type=valve_type, **kwargs)

    @staticmethod
    def version_defaults(version: str) -> dict[str, Any]:
        """The values ``version`` gives the fields left ``None`` (but ``agent_dt``): the one place they resolve."""
        if not _is_choice(version, VERSIONS):
            raise ValueError(f"version must be one of {sorted(VERSIONS)}, got {version!r}")
        v = VERSIONS[version]
        return {"preset_name": v.preset_name, "solver_method": v.solver_method, "solver_substeps": v.solver_substeps,
                "rise_placement": v.rise_placement, "mass_kg": v.mass_range_kg}

    def _set(self, name: str, value: Any) -> None:
        object.__setattr__(self, name, value)  # frozen: the checks store the resolved form once, here

    def __post_init__(self) -> None:
        if not _is_choice(self.valve_type, VALVE_TYPES):
            raise ValueError(f"valve_type must be one of {VALVE_TYPES}, got {self.valve_type!r}")
        for name, value in self.version_defaults(self.version).items():
            if getattr(self, name) is None:
                self._set(name, value)
        self._check_choices()
        self._build_plant_and_solver()
        self._check_periods()
        self._check_task()
        self._check_baseline_and_rewards()
        self._check_noise_and_randomization()
        self._set("fault_config", parse_faults(self.faults, self.nominal.n_units))
        self._set("faults", _copied(self.faults))
        self._check_preview()
        self._check_feasible()

    # ------------------------------------------------------------------ the checks, in order
    def _check_choices(self) -> None:
        if not _is_choice(self.rise_placement, RISE_PLACEMENTS):
            raise ValueError(f"rise_placement must be one of {sorted(RISE_PLACEMENTS)}, got {self.rise_placement!r}")
        if not _is_choice(self.action_mode, ACTION_MODES):
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {self.action_mode!r}")
        if self.render_mode is not None and not _is_choice(self.render_mode, RENDER_MODES):
            raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {self.render_mode!r}")
        if not _is_choice(self.preset_name, ENV_PRESETS):
            raise ValueError(f"preset_name must be one of {ENV_PRESETS}, got {self.preset_name!r}")

    def _build_plant_and_solver(self) -> None:
        overrides = {} if self.overrides is None else self.overrides
        if not isinstance(overrides, dict):
            raise ValueError(f"overrides must be a dict of dotted parameter names, got {overrides!r}")
        self._set("overrides", dict(overrides))
        try:
            nominal = preset(cast(str, self.preset_name), valve_type=self.valve_type, n_units=self.units, **overrides)
        except ParameterError as exc:
            raise ValueError(str(exc)) from None
        self._set("nominal", nominal)
        if not _is_real(self.control_dt):
            raise ValueError(f"control_dt must be a finite number > 0, got {self.control_dt!r}")
        self._set("control_dt", float(self.control_dt))
        # substeps and method are resolved (version_defaults), not yet checked: SolverParams.validate does that
        solver = SolverParams(control_dt_s=self.control_dt, substeps=cast(int, self.solver_substeps),
                              tolerance=self.solver_tolerance, method=cast(str, self.solver_method))
        try:
            solver.validate()
        except ParameterError as exc:
            raise ValueError(str(exc)) from None
        self._set("solver", solver)

    def _check_periods(self) -> None:
        agent_dt: Any = self.control_dt if self.agent_dt is None else self.agent_dt
        if _is_real(agent_dt):
            agent_dt = float(agent_dt)
        ratio = agent_dt / self.control_dt if isinstance(agent_dt, float) else math.nan
        if not (math.isfinite(ratio) and ratio >= 1.0 - 1e-9 and abs(ratio - round(ratio)) < 1e-6):
            raise ValueError(
                f"agent_dt must be a positive multiple of control_dt={self.control_dt!r}, got {agent_dt!r}"
            )
        # the agent period the env runs: a whole number of control periods
        self._set("agent_dt", int(round(ratio)) * self.control_dt)
        if not (_is_real(self.render_fps) and math.isfinite(self.render_fps) and self.render_fps > 0):
            raise ValueError(f"render_fps must be a finite number > 0 (frames per second of video), "
                             f"got {self.render_fps!r}")

    def _check_task(self) -> None:
        period_s = self.period_s
        for name in ("dtheta_deg", "mass_kg", "period_s"):
            self._set(name, positive_range(name, getattr(self, name)))
        if not _is_finite_at_least(self.hold_s, 0.0):
            raise ValueError(f"hold_s must be a finite number >= 0, got {self.hold_s!r}")
        self._set("hold_s", float(self.hold_s))
        if self.period_range[0] < MIN_PERIOD_CONTROL_STEPS * self.control_dt:
            raise ValueError(f"period_s must be at least {MIN_PERIOD_CONTROL_STEPS} control periods, got {period_s!r}")

    def _check_baseline_and_rewards(self) -> None:
        if self.kth == KTH_FROM_TABLE:
            # the baseline under a residual policy takes each episode's k_th from the shipped per-task table;
            # in threshold mode the action is k_th, and the direct mode runs no baseline
            if self.action_mode != "residual":
                raise ValueError(f"kth={KTH_FROM_TABLE!r} needs action_mode='residual', got {self.action_mode!r}")
        elif not (_is_real(self.kth) and math.isfinite(float(self.kth)) and 0.0 < float(self.kth) <= 1.0):
            raise ValueError(f"kth must be in (0, 1] or {KTH_FROM_TABLE!r}, got {self.kth!r}")
        else:
            self._set("kth", float(self.kth))
        if not _is_choice(self.controller, CONTROLLER_LAWS):
            raise ValueError(f"controller must be one of {CONTROLLER_LAWS}, got {self.controller!r}")
        if not (_is_real(self.residual_scale_v) and math.isfinite(self.residual_scale_v) and self.residual_scale_v > 0):
            raise ValueError(f"residual_scale_v must be > 0, got {self.residual_scale_v!r}")
        self._set("residual_scale_v", float(self.residual_scale_v))
        for name in ("reward_tracking", "reward_energy", "reward_failure"):
            value = getattr(self, name)
            if not _is_finite_at_least(value, 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
            self._set(name, float(value))

    def _check_noise_and_randomization(self) -> None:
        if self.obs_noise is not None and not isinstance(self.obs_noise, dict):
            raise ValueError(f"obs_noise must be a dict like {{'angle_rad': std}}, got {self.obs_noise!r}")
        if self.randomize is not None and not isinstance(self.randomize, dict):
            raise ValueError(f"randomize must be a dict like {{'tip_mass': (0.9, 1.1)}}, got {self.randomize!r}")
        noise = {key: 0.0 for key in NOISE_KEYS}
        for key, value in (self.obs_noise or {}).items():
            if key not in NOISE_KEYS:
                raise ValueError(f"unknown obs_noise key {key!r}; known: {list(NOISE_KEYS)}")
            if not _is_finite_at_least(value, 0.0):
                raise ValueError(f"obs_noise[{key!r}] must be a standard deviation >= 0, got {value!r}")
            noise[key] = float(value)
        self._set("obs_noise", noise)
        randomize: dict[str, tuple[float, float]] = {}
        for key, factors in (self.randomize or {}).items():
            if key not in RANDOMIZABLE:
                raise ValueError(f"unknown randomize key {key!r}; known: {sorted(RANDOMIZABLE)}")
            randomize[key] = positive_range(f"randomize[{key!r}]", factors)
        self._set("randomize", randomize)

    def _check_preview(self) -> None:
        try:
            preview = np.asarray(self.preview_s, dtype=float)
        except (TypeError, ValueError):
            preview = np.full(1, math.nan)  # not numbers: refused below with the value given
        if preview.ndim != 1 or not np.all(np.isfinite(preview)) or np.any(preview <= 0):
            raise ValueError(f"preview_s must be a list of positive times, got {self.preview_s!r}")
        self._set("preview_s", tuple(float(d) for d in preview))

    def _check_feasible(self) -> None:
        """The hardest corners of the task ranges must be feasible: fail at make time, not at some reset."""
        for rise in self.dtheta_range:
            for mass in self.mass_range:
                task = placed_task(rise, mass, cast(str, self.rise_placement), self.period_range[0])
                try:
                    initial_state(task.apply(self.nominal), task.initial_angle_rad)
                except ParameterError as exc:
                    raise ValueError(f"task range not feasible (dtheta_deg={rise}, mass_kg={mass}): {exc}") from None

    # ------------------------------------------------------------------ reading it
    def as_kwargs(self) -> dict[str, Any]:
        """The keyword arguments that make this env again (every one, resolved; the dicts copied)."""
        return {name: _copied(getattr(self, name)) for name in self.keyword_names()}

    @property
    def env_id(self) -> str:
        """The registered id of this config's valve at its version."""
        return env_id(self.valve_type, self.version)

    @property
    def dtheta_range(self) -> tuple[float, float]:
        """The rises drawn per episode, (low, high) in degrees."""
        return self._range("dtheta_deg")

    @property
    def mass_range(self) -> tuple[float, float]:
        """The tip masses drawn per episode, (low, high) in kg."""
        return self._range("mass_kg")

    @property
    def period_range(self) -> tuple[float, float]:
        """The rise periods drawn per episode, (low, high) in s."""
        return self._range("period_s")

    def _range(self, name: str) -> tuple[float, float]:
        lo, hi = getattr(self, name)
        return lo, hi

    @property
    def control_steps_per_action(self) -> int:
        """Control periods per agent step."""
        return int(round(cast(float, self.agent_dt) / self.control_dt))

    @property
    def reward_weights(self) -> RewardWeights:
        return RewardWeights(self.reward_tracking, self.reward_energy, self.reward_failure)


def _copied(value: Any) -> Any:
    """A copy of a (nested) dict setting, so that a config's dicts are its own; anything else as it is."""
    if isinstance(value, dict):
        return {key: _copied(item) for key, item in value.items()}
    return value
