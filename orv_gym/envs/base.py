"""Shared machinery of the ORVArm and MVSArm envs (the docstrings live in orv_arm.py / mvs_arm.py and _docs.py)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..controller import C_KTH, BaselineController
from ..integrate.fast import METHODS, error_scale
from ..model import layout as L
from ..model.initial import initial_state
from ..params import CONTROLLER_LAWS, PRESETS, ParameterError, SolverParams, SystemParams, preset
from ..tasks import PAPER_RISES_DEG, RISE_PLACEMENTS, ArmTask, placed_task
from ..versions import LATEST_VERSION, VERSIONS
from . import kernel as K
from .buffers import StepBuffers, check_actions, info_template, step_info
from .faults import BURST_PORTS, parse_faults
from .info import RANDOMIZABLE, episode_info
from .observation import ObservationLayout
from .ranges import positive_range
from .settings import ArmActionSpace, env_settings

ACTION_MODES = ("direct", "residual", "threshold")
NOISE_KEYS = ("angle_rad", "pressure_pa")
# The robustness setting of the learned-control results (docs/model.md, section 13): the plant drawn per
# episode within +-10 % (tip mass, pre-charge, valve flow) and +-20 % (bulk modulus, the least known
# parameter), and sensor noise of a 16-bit encoder's count (0.1 mrad, 0.006 deg) and 5 kPa on pressures.
# Robust policies train with it (env kwargs); `evaluate.py --randomized-plants N` scores every policy on it.
ROBUST_RANDOMIZE: dict[str, tuple[float, float]] = {
    "tip_mass": (0.9, 1.1), "precharge_pressure": (0.9, 1.1), "bulk_modulus": (0.8, 1.2), "nominal_flow": (0.9, 1.1),
}
ROBUST_OBS_NOISE: dict[str, float] = {"angle_rad": 1e-4, "pressure_pa": 5e3}
DEFAULT_PREVIEW_S = (0.01, 0.02, 0.05, 0.1)
THRESHOLD_KTH_MIN = 0.4  # the study's lowest k_th
DEFAULT_RENDER_FPS = 50  # frames (one per agent step) per second of video: 20 x slowed at agent_dt = 1 ms


@dataclass(frozen=True)
class RewardWeights:
    """reward = -(tracking * ``|theta_ref - theta|`` dt + energy * supply energy + failure * terminated)."""

    tracking_per_rad_s: float = 100.0
    energy_per_j: float = 1.0e-3
    failure: float = 1.0


class MuscleArmEnv(gym.Env):
    """Base class; see :class:`orv_gym.envs.orv_arm.ORVArmEnv` for the full documentation."""

    # render_fps: the playback rate of the frames (one per agent step), set per env by the render_fps kwarg
    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": DEFAULT_RENDER_FPS}
    valve_type = "orv"

    def __init__(
        self,
        *,
        version: str = LATEST_VERSION,
        units: int = 2,
        preset_name: str | None = None,
        overrides: dict[str, Any] | None = None,
        control_dt: float = 1.0e-3,
        agent_dt: float | None = None,
        dtheta_deg: float | Sequence[float] = (min(PAPER_RISES_DEG), max(PAPER_RISES_DEG)),
        mass_kg: float | Sequence[float] | None = None,
        period_s: float | Sequence[float] = 0.5,
        hold_s: float = 0.0,
        rise_placement: str | None = None,
        kth: float = 1.0,
        controller: str = "corrected",
        action_mode: str = "direct",
        residual_scale_v: float = 2.0,
        reward_tracking: float = RewardWeights.tracking_per_rad_s,
        reward_energy: float = RewardWeights.energy_per_j,
        reward_failure: float = RewardWeights.failure,
        obs_noise: dict[str, float] | None = None,
        randomize: dict[str, Sequence[float]] | None = None,
        preview_s: Sequence[float] = DEFAULT_PREVIEW_S,
        faults: dict[str, Any] | str | None = None,
        solver_substeps: int | None = None,
        solver_tolerance: float = SolverParams.tolerance,
        solver_method: str | None = None,
        render_mode: str | None = None,
        render_fps: float = DEFAULT_RENDER_FPS,
    ) -> None:
        super().__init__()
        if version not in VERSIONS:
            raise ValueError(f"version must be one of {sorted(VERSIONS)}, got {version!r}")
        self.version = VERSIONS[version]
        preset_name = self.version.preset_name if preset_name is None else preset_name
        solver_method = self.version.solver_method if solver_method is None else solver_method
        solver_substeps = self.version.solver_substeps if solver_substeps is None else solver_substeps
        rise_placement = self.version.rise_placement if rise_placement is None else rise_placement
        if rise_placement not in RISE_PLACEMENTS:
            raise ValueError(f"rise_placement must be one of {sorted(RISE_PLACEMENTS)}, got {rise_placement!r}")
        self.rise_placement = rise_placement
        if solver_method in METHODS:
            from .._compile_note import note_if_cold

            note_if_cold(method=METHODS.index(solver_method))
        if action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {action_mode!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        if preset_name not in PRESETS or preset_name == "bench":
            raise ValueError(
                f"preset_name must be one of {sorted(k for k in PRESETS if k != 'bench')}, got {preset_name!r}"
            )
        self.action_mode = action_mode
        self.render_mode = render_mode
        self._mode = {"direct": K.MODE_DIRECT, "residual": K.MODE_RESIDUAL, "threshold": K.MODE_THRESHOLD}[action_mode]

        # --- parameters --------------------------------------------------------
        try:
            self.nominal: SystemParams = preset(
                preset_name, valve_type=self.valve_type, n_units=units, **dict(overrides or {})
            )
        except ParameterError as exc:
            raise ValueError(str(exc)) from None
        self.n_units = self.nominal.n_units
        self.n_spools = self.nominal.n_spools
        self.solver = SolverParams(control_dt_s=float(control_dt), substeps=solver_substeps, tolerance=solver_tolerance,
                                   method=solver_method)
        try:
            self.solver.validate()
        except ParameterError as exc:
            raise ValueError(str(exc)) from None
        self.control_dt = float(control_dt)
        agent_dt = self.control_dt if agent_dt is None else float(agent_dt)
        ratio = agent_dt / self.control_dt
        if not (math.isfinite(ratio) and ratio >= 1.0 - 1e-9 and abs(ratio - round(ratio)) < 1e-6):
            raise ValueError(
                f"agent_dt must be a positive multiple of control_dt={self.control_dt!r}, got {agent_dt!r}"
            )
        self.control_steps_per_action = int(round(ratio))
        self.agent_dt = self.control_steps_per_action * self.control_dt
        if not (isinstance(render_fps, (int, float)) and not isinstance(render_fps, bool)
                and math.isfinite(render_fps) and render_fps > 0):
            raise ValueError(f"render_fps must be a finite number > 0 (frames per second of video), got {render_fps!r}")
        # one frame per agent step, played at render_fps: the video runs render_fps * agent_dt x real time
        self.metadata = {**self.metadata, "render_fps": render_fps}

        # --- task ranges ---------------------------------------------------------
        self.dtheta_range = positive_range("dtheta_deg", dtheta_deg)
        self.mass_range = positive_range("mass_kg", self.version.mass_range_kg if mass_kg is None else mass_kg)
        self.period_range = positive_range("period_s", period_s)
        if not (isinstance(hold_s, (int, float)) and math.isfinite(hold_s) and hold_s >= 0):
            raise ValueError(f"hold_s must be a finite number >= 0, got {hold_s!r}")
        self.hold_s = float(hold_s)
        if self.period_range[0] < 10 * self.control_dt:
            raise ValueError(f"period_s must be at least 10 control periods, got {period_s!r}")
        if not (isinstance(kth, (int, float)) and math.isfinite(kth) and 0.0 < kth <= 1.0):
            raise ValueError(f"kth must be in (0, 1], got {kth!r}")
        self.kth = float(kth)
        if controller not in CONTROLLER_LAWS:
            raise ValueError(f"controller must be one of {CONTROLLER_LAWS}, got {controller!r}")
        self.controller = controller
        if not (isinstance(residual_scale_v, (int, float)) and not isinstance(residual_scale_v, bool)
                and math.isfinite(residual_scale_v) and residual_scale_v > 0):
            raise ValueError(f"residual_scale_v must be > 0, got {residual_scale_v!r}")
        self.residual_scale_v = float(residual_scale_v)
        for name, value in (("reward_tracking", reward_tracking), ("reward_energy", reward_energy),
                            ("reward_failure", reward_failure)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        self.reward_weights = RewardWeights(float(reward_tracking), float(reward_energy), float(reward_failure))
        self.obs_noise = {k: 0.0 for k in NOISE_KEYS}
        if obs_noise is not None and not isinstance(obs_noise, dict):
            raise ValueError(f"obs_noise must be a dict like {{'angle_rad': std}}, got {obs_noise!r}")
        if randomize is not None and not isinstance(randomize, dict):
            raise ValueError(f"randomize must be a dict like {{'tip_mass': (0.9, 1.1)}}, got {randomize!r}")
        for key, value in (obs_noise or {}).items():
            if key not in NOISE_KEYS:
                raise ValueError(f"unknown obs_noise key {key!r}; known: {list(NOISE_KEYS)}")
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"obs_noise[{key!r}] must be a standard deviation >= 0, got {value!r}")
            self.obs_noise[key] = float(value)
        self._noise_on = any(v > 0 for v in self.obs_noise.values())
        self._bias = None
        self.randomize: dict[str, tuple[float, float]] = {}
        for key, value in (randomize or {}).items():
            if key not in RANDOMIZABLE:
                raise ValueError(f"unknown randomize key {key!r}; known: {sorted(RANDOMIZABLE)}")
            self.randomize[key] = positive_range(f"randomize[{key!r}]", value)
        self.faults = parse_faults(faults, self.n_units)
        self._skip = self.faults.muscle_skip and self.valve_type == "mvs" and self.faults.muscle_unit is not None
        self._noise_on = self._noise_on or self.faults.any_sensor_bias
        self.preview_s = np.asarray(preview_s, dtype=float)
        if self.preview_s.ndim != 1 or not np.all(np.isfinite(self.preview_s)) or np.any(self.preview_s <= 0):
            raise ValueError(f"preview_s must be a list of positive times, got {preview_s!r}")

        # the hardest corners of the task ranges must be feasible: fail at make time
        for rise in self.dtheta_range:
            for mass in self.mass_range:
                task = placed_task(rise, mass, self.rise_placement, self.period_range[0])
                try:
                    initial_state(task.apply(self.nominal), task.initial_angle_rad)
                except ParameterError as exc:
                    raise ValueError(f"task range not feasible (dtheta_deg={rise}, mass_kg={mass}): {exc}") from None

        # --- spaces ---------------------------------------------------------------
        lo_v, hi_v = L.input_limits(self.nominal)
        self._u_lo, self._u_hi = lo_v, hi_v
        if action_mode == "direct":
            shape = (self.n_spools,)
        elif action_mode == "residual":
            shape = (self.n_spools,)
        else:
            shape = (1,)
        # the action space carries the settings a policy is trained for (saved with every SB3 model)
        self.action_space = ArmActionSpace(-1.0, 1.0, shape=shape, dtype=np.float32,
                                           env_settings=env_settings(action_mode, self.agent_dt, controller, kth))
        self.obs_layout = ObservationLayout(self.n_units, self.n_spools, len(self.preview_s))
        obs_lo, obs_hi = self._observation_bounds()
        self._obs_lo, self._obs_hi = obs_lo.astype(np.float64), obs_hi.astype(np.float64)
        self.observation_space = spaces.Box(obs_lo, obs_hi, dtype=np.float32)
        self.max_episode_seconds = self.period_range[1] + self.hold_s
        self._max_agent_steps = int(math.ceil(round(self.max_episode_seconds / self.agent_dt, 6)))

        # --- run-time buffers (allocated once, one float64 block; reset fills them) ----
        self._obs_size = self.observation_space.shape[0]
        self._last_obs = np.zeros(self._obs_size, dtype=np.float32)
        self._supply_scale = self.nominal.power.precharge_pressure_pa
        self._h_max = self.control_dt / self.solver.substeps
        self._buffers = StepBuffers(
            self.n_units, self.n_spools, self.control_steps_per_action + 1, mode=self._mode,
            residual_scale=self.residual_scale_v, kth_min=THRESHOLD_KTH_MIN, dt=self.control_dt, h_max=self._h_max,
            noise_on=self._noise_on, supply_scale=self._supply_scale, preview=self.preview_s,
            obs_lo=self._obs_lo, obs_hi=self._obs_hi, method=METHODS.index(self.solver.method),
        )
        self._C = self._buffers.shared
        self.bind_block(self._buffers.block)
        self._noise_std = np.array([self.obs_noise["angle_rad"], self.obs_noise["pressure_pa"]]
                                   + [self.obs_noise["pressure_pa"]] * self.n_units)
        self._k = 0
        self._steps = 0
        self._needs_reset = True
        self._done = False
        self._renderer = None
        self.plant: SystemParams | None = None
        self.task: ArmTask | None = None
        self._info_template: dict[str, Any] = {}  # every info's start: the episode's constant entries (reset)

    # ------------------------------------------------------------------ spaces
    def _observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        s_lo, s_hi = L.spool_limits(self.nominal)
        w = self.nominal.valve.rated_stroke_m
        return self.obs_layout.bounds(s_lo / w - 0.5, s_hi / w + 0.5)

    # ------------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        options = dict(options or {})
        unknown = set(options) - {"dtheta_deg", "mass_kg", "period_s"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; known: ['dtheta_deg', 'mass_kg', 'period_s']")
        rise = self._draw(rng, "dtheta_deg", options, self.dtheta_range)
        mass = self._draw(rng, "mass_kg", options, self.mass_range)
        period = self._draw(rng, "period_s", options, self.period_range)
        self.task = task = placed_task(rise, mass, self.rise_placement, period, self.hold_s)
        try:
            model = task.apply(self.nominal)
        except ParameterError as exc:
            raise ValueError(str(exc)) from None
        factors = {key: float(rng.uniform(lo, hi)) for key, (lo, hi) in self.randomize.items()}
        overrides = {}
        for key, factor in factors.items():
            name = RANDOMIZABLE[key]
            group, field = name.split(".")
            overrides[name] = getattr(getattr(model, group), field) * factor
        fault_draws = self._draw_faults(rng, model, overrides)
        plant = model.with_overrides(**overrides).validate() if overrides else model
        self.plant, self.model, self.randomization = plant, model, factors
        self._p_plant[:] = L.pack_params(plant)
        self._p_model[:] = L.pack_params(model) if overrides else self._p_plant
        self._arm_faults(plant, fault_draws)
        self._scale[:] = error_scale(self._p_plant, self.solver.tolerance, self.solver.method)
        self._h_first[0] = np.inf
        self._controller = BaselineController(
            model, self.version.baseline_settings(self.kth, self.controller), self.control_dt,
            task.initial_angle_rad, task.rise_rad, period,
        )
        if self._skip:
            self._controller.skip_unit(self.faults.muscle_unit, fault_draws["muscle_onset_s"])
        # the controller's packed parameters and state: the kernel's own copies from here on
        self._cp[:] = self._controller.packed_settings
        self._cs[:] = self._controller.state
        known_failed = self.faults.muscle_unit if (self._skip and fault_draws.get("muscle_onset_s") == 0.0) else None
        try:
            y0, _ = initial_state(plant, task.initial_angle_rad, skipped_unit=known_failed)
        except ParameterError as exc:
            raise ValueError(str(exc)) from None
        self._y[:] = y0
        self._quad[:] = 0.0
        self._task[:] = (task.initial_angle_rad, task.rise_rad, period, task.duration_s, mass)
        self._err[:] = 0.0
        self._k = 0
        self._steps = 0
        self._total_steps = int(round(task.duration_s / self.control_dt))
        self._needs_reset = False
        self._done = False
        self._draw_noise(1)
        obs = self._observation()
        self._sig[:] = 0.0
        self._fill_initial_signals()
        self._info_template = info_template(episode_info(task, factors, fault_draws, self._skip))
        info = self._info()
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _draw_faults(self, rng, model: SystemParams, overrides: dict[str, float]) -> dict[str, Any]:
        """Draw this episode's faults (only those configured touch ``np_random``); plant overrides in place."""
        f = self.faults
        draws: dict[str, Any] = {}

        def pick(bounds):
            lo, hi = bounds
            return lo if lo == hi else float(rng.uniform(lo, hi))

        if f.muscle_unit is not None:
            draws["muscle_unit"] = f.muscle_unit + 1
            draws["muscle_kind"] = f.muscle_kind
            draws["muscle_onset_s"] = pick(f.muscle_onset)
        if f.any_sensor_bias:
            draws["angle_bias_rad"] = pick(f.angle_bias)
            draws["pressure_bias_pa"] = pick(f.pressure_bias)
            self._bias = np.array([draws["angle_bias_rad"]] + [draws["pressure_bias_pa"]] * (self.n_units + 1))
        if f.supply_droop is not None:
            draws["supply_droop"] = pick(f.supply_droop)
            base = overrides.get("power.precharge_pressure_pa", model.power.precharge_pressure_pa)
            overrides["power.precharge_pressure_pa"] = base * draws["supply_droop"]
        if f.flow_factor is not None:
            draws["valve_flow_factor"] = pick(f.flow_factor)
            base = overrides.get("valve.nominal_flow_m3_s", model.valve.nominal_flow_m3_s)
            overrides["valve.nominal_flow_m3_s"] = base * draws["valve_flow_factor"]
        if f.hysteresis_factor is not None:
            draws["valve_hysteresis_factor"] = pick(f.hysteresis_factor)
            overrides["valve.hysteresis_fraction"] = model.valve.hysteresis_fraction * draws["valve_hysteresis_factor"]
        if f.payload_factor is not None:
            draws["payload_factor"] = pick(f.payload_factor)
            draws["payload_time_s"] = pick(f.payload_time)
        return draws

    def _arm_faults(self, plant: SystemParams, draws: dict[str, Any]) -> None:
        """Write the muscle fault and the payload step into the plant vector (the kernel starts them)."""
        p = self._p_plant
        f = self.faults
        if f.muscle_unit is not None:
            port = plant.valve.flow_coefficient * plant.valve.rated_stroke_m
            coeff = port * (BURST_PORTS if f.muscle_kind == "burst" else f.muscle_size)
            p[L.P_FAULT_UNIT] = f.muscle_unit
            p[L.P_FAULT_COEFF] = coeff
            p[L.P_FAULT_ONSET] = draws["muscle_onset_s"]
            if draws["muscle_onset_s"] == 0.0:
                p[L.P_LEAK0 + f.muscle_unit] = coeff
                p[L.P_FAULT_ONSET] = math.inf
        if f.payload_factor is not None:
            stepped = plant.with_overrides(**{"arm.tip_mass_kg": plant.arm.tip_mass_kg * draws["payload_factor"]})
            p[L.P_PAYLOAD_TIME] = draws["payload_time_s"]
            p[L.P_PAYLOAD_GRAV] = stepped.arm.gravity_torque_nm
            p[L.P_PAYLOAD_INERTIA] = stepped.arm.inertia_kgm2

    @staticmethod
    def _draw(rng, name, options, bounds) -> float:
        if name in options:
            value = options[name]
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"reset option {name} must be a finite number > 0, got {value!r}")
            return float(value)
        lo, hi = bounds
        return lo if lo == hi else float(rng.uniform(lo, hi))

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step(), and again after an episode ends")
        a = check_actions(action, self.action_space.shape)
        m = self.prepare_step()
        obs = np.empty(self._obs_size, dtype=np.float32)
        status = K.KERNELS[int(self._C[K.C_METHOD])].env_step(self._F, self._C, a, obs, m, self._k)
        return self.finish_step(status, obs)

    # ------------------------------------------------------------------ step interface (shared with envs/vector.py)
    @property
    def buffers(self) -> StepBuffers:
        """This env's run-time block and its layout (``buffers.block``, ``buffers.offsets``, ``buffers.shared``)."""
        return self._buffers

    def bind_block(self, block: np.ndarray) -> None:
        """Point every run-time array of this env at ``block`` (a row of the batched env's stack).

        The block's contents are kept: it receives this env's current values first.
        """
        if block is not self._buffers.block:
            block[:] = self._buffers.block
        for name, view in self._buffers.views(block).items():
            setattr(self, "_" + name, view)
        self._buffers.block = self._F = block

    def end_episode(self) -> None:
        """Mark the episode as over (the batched env's ``max_episode_steps``): the next step needs a reset."""
        self._needs_reset = True

    def prepare_step(self) -> int:
        """Check that a step is allowed, draw its sensor noise; the number of control periods it will run."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step(), and again after an episode ends")
        m = min(self.control_steps_per_action, self._total_steps - self._k)
        if self._noise_on:
            self._draw_noise(m + 1)
        return m

    @property
    def control_instant(self) -> int:
        """The control instant the next step starts from."""
        return self._k

    def finish_step(self, status: int, obs: np.ndarray, want_info: bool = True):
        """Bookkeeping after the compiled step (the batched env builds its infos batched: ``want_info=False``)."""
        sig = self._sig
        self._k += int(sig[K.SIG_CONTROL_STEPS])
        self._steps += 1
        terminated = status != 0
        truncated = (not terminated) and self._k >= self._total_steps
        if status >= 2:
            obs = self._last_obs.copy()  # the state is not finite: repeat the last observation
        else:
            self._last_obs[:] = obs
        w = self.reward_weights
        reward = -(w.tracking_per_rad_s * float(sig[K.SIG_STEP_IAE]) + w.energy_per_j * float(sig[K.SIG_E_SUPPLY]))
        if terminated:
            reward -= w.failure
        if not math.isfinite(reward):
            reward = -w.failure
        info = self._info() if want_info else None
        if terminated or truncated:
            self._needs_reset = True
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ pieces
    def _draw_noise(self, rows: int) -> None:
        if not self._noise_on:
            return
        stride = self.n_units + 2
        draws = self.np_random.standard_normal((rows, stride)) * self._noise_std
        if self._bias is not None:
            draws += self._bias
        self._noise[: rows * stride] = draws.ravel()

    def _observation(self) -> np.ndarray:
        obs = np.empty(self._obs_size, dtype=np.float32)
        K.observe(self._F, self._C, self._k * self.control_dt, obs)
        self._last_obs[:] = obs
        return obs

    def _fill_initial_signals(self) -> None:
        from ..model.system import muscle_pressures

        supply = muscle_pressures(self._y, self._p_plant, self._p_true)
        ref = self._task[0]
        s = self._sig
        s[K.SIG_ANGLE] = self._y[0]
        s[K.SIG_RATE] = self._y[1]
        s[K.SIG_REFERENCE] = ref
        s[K.SIG_SUPPLY] = supply
        s[K.SIG_KTH] = self._cp[C_KTH]
        s[K.SIG_RECRUITMENT] = round(float(self._last_obs[self.obs_layout.recruitment]) * self.n_units)
        n, ns = self.n_units, self.n_spools
        s[K.N_SIG:K.N_SIG + n] = self._p_true
        s[K.N_SIG + n:K.N_SIG + n + ns] = self._y[L.state_slices(n, ns)["spool"]]

    def _info(self) -> dict[str, Any]:
        """This instant's info: the step entries (status_code included) and the episode's constant ones."""
        return step_info(self._sig, self._k * self.control_dt, self.n_units, self.n_spools, self._info_template)

    # ------------------------------------------------------------------ render
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from .rendering import ArmRenderer

        if self._renderer is None:
            self._renderer = ArmRenderer(self.nominal, human=self.render_mode == "human")
        frame = self._renderer.draw(self._y, self.plant or self.nominal, self._task, self._k * self.control_dt)
        if self.render_mode == "rgb_array":
            return frame
        self._renderer.show(frame, 1.0 / self.metadata["render_fps"])
        return None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_renderer"] = None  # figures do not pickle; a new one is made on demand
        # the run-time arrays are views into one block: pickle the block, rebuild the views on load
        for name in K.FIELDS:
            state.pop("_" + name, None)
        state.pop("_F", None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.bind_block(self._buffers.block)
