"""Shared machinery of the ORVArm and MVSArm envs (the docstrings live in orv_arm.py / mvs_arm.py and _docs.py)."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .._compile_note import note_if_cold
from ..controller import C_KTH, BaselineController
from ..integrate.fast import METHODS, error_scale
from ..model import layout as L
from ..model.initial import initial_state
from ..params import ParameterError, SystemParams
from ..tasks import ArmTask, placed_task
from ..versions import VERSIONS
from . import kernel as K
from .buffers import StepBuffers, check_actions, info_template, step_info
from .config import DEFAULT_PREVIEW_S as DEFAULT_PREVIEW_S  # read from here by older code; lives with the config
from .config import DEFAULT_RENDER_FPS, KTH_FROM_TABLE, RENDER_MODES, EnvConfig
from .faults import BURST_PORTS
from .info import RANDOMIZABLE, episode_info
from .observation import ObservationLayout
from .settings import ArmActionSpace, env_settings

# The robustness setting of the learned-control results (docs/model.md, section 13): the plant drawn per
# episode within +-10 % (tip mass, pre-charge, valve flow) and +-20 % (bulk modulus, the least known
# parameter), and sensor noise of a 16-bit encoder's count (0.1 mrad, 0.006 deg) and 5 kPa on pressures.
# Robust policies train with it (env kwargs); `evaluate.py --randomized-plants N` scores every policy on it.
ROBUST_RANDOMIZE: dict[str, tuple[float, float]] = {
    "tip_mass": (0.9, 1.1), "precharge_pressure": (0.9, 1.1), "bulk_modulus": (0.8, 1.2), "nominal_flow": (0.9, 1.1),
}
ROBUST_OBS_NOISE: dict[str, float] = {"angle_rad": 1e-4, "pressure_pa": 5e3}
THRESHOLD_KTH_MIN = 0.4  # the study's lowest k_th
_ACTION_MODE_CODES = {"direct": K.MODE_DIRECT, "residual": K.MODE_RESIDUAL, "threshold": K.MODE_THRESHOLD}


class MuscleArmEnv(gym.Env):
    """Base class; see :class:`orv_gym.envs.orv_arm.ORVArmEnv` for the full documentation.

    The keyword arguments are the fields of :class:`orv_gym.envs.config.EnvConfig` (but ``valve_type``, the
    class's own); the validated config is ``self.config``.
    """

    # render_fps: the playback rate of the frames (one per agent step), set per env by the render_fps kwarg
    metadata = {"render_modes": list(RENDER_MODES), "render_fps": DEFAULT_RENDER_FPS}
    valve_type = "orv"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__()
        self.config = config = EnvConfig.from_kwargs(self.valve_type, type(self).__name__, **kwargs)
        note_if_cold(method=METHODS.index(config.solver.method))

        # --- the settings, as attributes (the config's resolved values) ---------------
        self.version = VERSIONS[config.version]
        self.rise_placement = config.rise_placement
        self.action_mode, self.render_mode = config.action_mode, config.render_mode
        self._mode = _ACTION_MODE_CODES[config.action_mode]
        self.nominal: SystemParams = config.nominal
        self.n_units, self.n_spools = self.nominal.n_units, self.nominal.n_spools
        self.solver = config.solver
        self.control_dt, self.agent_dt = config.control_dt, config.agent_dt
        self.control_steps_per_action = config.control_steps_per_action
        # one frame per agent step, played at render_fps: the video runs render_fps * agent_dt x real time
        self.metadata = {**self.metadata, "render_fps": config.render_fps}
        self.dtheta_range, self.mass_range = config.dtheta_range, config.mass_range
        self.period_range, self.hold_s = config.period_range, config.hold_s
        self.kth, self.controller, self.residual_scale_v = config.kth, config.controller, config.residual_scale_v
        self.reward_weights = config.reward_weights
        self.obs_noise = dict(config.obs_noise or {})
        self.randomize: dict[str, tuple[float, float]] = dict(config.randomize or {})
        self.faults = config.fault_config
        self.preview_s = np.asarray(config.preview_s, dtype=float)
        self._skip = self.faults.muscle_skip and self.valve_type == "mvs" and self.faults.muscle_unit is not None
        self._noise_on = any(v > 0 for v in self.obs_noise.values()) or self.faults.any_sensor_bias
        self._bias = None

        # --- spaces ---------------------------------------------------------------
        self._u_lo, self._u_hi = L.input_limits(self.nominal)
        shape = (1,) if self.action_mode == "threshold" else (self.n_spools,)
        # the action space carries the settings a policy is trained for (saved with every SB3 model)
        self.action_space = ArmActionSpace(-1.0, 1.0, shape=shape, dtype=np.float32, env_settings=env_settings(
            self.action_mode, self.agent_dt, self.controller, self.kth))
        self.obs_layout = ObservationLayout(self.n_units, self.n_spools, len(self.preview_s))
        obs_lo, obs_hi = self._observation_bounds()
        self._obs_lo, self._obs_hi = obs_lo.astype(np.float64), obs_hi.astype(np.float64)
        self.observation_space = spaces.Box(obs_lo, obs_hi, dtype=np.float32)
        self.max_episode_seconds = self.period_range[1] + self.hold_s
        self._max_agent_steps = int(math.ceil(round(self.max_episode_seconds / self.agent_dt, 6)))
        self._kth_table = self._load_kth_table() if self.kth == KTH_FROM_TABLE else None
        # its objective on every tuning point, computed once rather than at every reset
        self._kth_objective = None if self._kth_table is None else self._kth_table.objective()
        self._allocate_run_time_state()

    def _load_kth_table(self):
        """The shipped per-task k_th table of this valve and bundle size (``kth="table"``); refuses a mismatch."""
        from ..yardsticks.table import KthTable, shipped_table_path  # the table module imports the envs

        table = KthTable.load(shipped_table_path(self.valve_type, self.n_units))
        table.check_for(self.valve_type, self.n_units, self.version.name)
        return table

    @property
    def episode_kth(self) -> float:
        """The baseline's priming threshold of the current episode (``kth``, or the table's pick for the task)."""
        return float(self._episode_kth)

    def _allocate_run_time_state(self) -> None:
        """The run-time buffers (allocated once, one float64 block; reset fills them) and the episode's state."""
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
        self._env_step = K.KERNELS[int(self._C[K.C_METHOD])].env_step  # the compiled step of this env's loop
        self._noise_std = np.array([self.obs_noise["angle_rad"], self.obs_noise["pressure_pa"]]
                                   + [self.obs_noise["pressure_pa"]] * self.n_units)
        self._k = 0
        self._steps = 0
        self._episode_kth = self.kth if isinstance(self.kth, float) else math.nan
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
        # kth="table": the per-task table's k_th for this task (its own objective, the env's default weights)
        if self._kth_table is None:
            kth = self.kth
        else:
            kth = float(self._kth_table.kth[self._kth_table.choose_index(rise, mass, objective=self._kth_objective)])
        self._episode_kth = kth
        self._controller = BaselineController(
            model, self.version.baseline_settings(kth, self.controller), self.control_dt,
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
        status = self._env_step(self._F, self._C, a, obs, m, self._k)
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

    def bind_last_observation(self, row: np.ndarray) -> None:
        """Keep the last observation in ``row`` (a row of the batched env's stack), its current value copied in."""
        row[:] = self._last_obs
        self._last_obs = row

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
        s = self._sig.tolist()  # one conversion for the bookkeeping, the reward and the info
        self._k += int(s[K.SIG_CONTROL_STEPS])
        self._steps += 1
        terminated = status != 0
        truncated = (not terminated) and self._k >= self._total_steps
        if status >= 2:
            obs = self._last_obs.copy()  # the state is not finite: repeat the last observation
        else:
            self._last_obs[:] = obs
        w = self.reward_weights
        reward = -(w.tracking_per_rad_s * s[K.SIG_STEP_IAE] + w.energy_per_j * s[K.SIG_E_SUPPLY])
        if terminated:
            reward -= w.failure
        if not math.isfinite(reward):
            reward = -w.failure
        info = self._info(s) if want_info else None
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

    def _info(self, signals: list[float] | None = None) -> dict[str, Any]:
        """This instant's info: the step entries (status_code included) and the episode's constant ones.

        ``signals``: the signal vector as a list, if the caller has converted it already.
        """
        return step_info(self._sig, self._k * self.control_dt, self.n_units, self.n_spools, self._info_template,
                         signals)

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
        state.pop("_env_step", None)  # a compiled closure: looked up again on load
        # the run-time arrays are views into one block: pickle the block, rebuild the views on load
        for name in K.FIELDS:
            state.pop("_" + name, None)
        state.pop("_F", None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.bind_block(self._buffers.block)
        self._env_step = K.KERNELS[int(self._C[K.C_METHOD])].env_step
