"""Batched environments: N arms stepped in one compiled call.

``gym.make_vec("orv_gym/ORVArm-v0", num_envs=N)`` returns
:class:`ORVArmVectorEnv` (``MVSArmVectorEnv`` for the MVS). Each sub-env is
a full :class:`~orv_gym.envs.base.MuscleArmEnv` (its own task, parameters,
randomization and ``np_random``), so resets and everything per episode are
exactly the single env's; only the per-step work — action scaling, baseline,
physics, observation — runs for all arms in one call of
:func:`step_batch`, on the sub-envs' buffers, which are rows of stacked
arrays. The results equal N separate ``gym.make`` environments seeded
``seed, seed + 1, ...`` bit for bit (tested), with Gymnasium's autoreset
semantics (``metadata["autoreset_mode"]``, default ``NEXT_STEP``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numba import njit

from ..model.layout import STATUS_NAMES
from . import kernel as K
from .base import THRESHOLD_KTH_MIN, MuscleArmEnv
from .mvs_arm import MVSArmEnv
from .orv_arm import ORVArmEnv

# per-sub-env arrays that live in stacked storage: (attribute, allocated per episode in reset)
_STACKED = (
    ("_y", False), ("_quad", False), ("_h_first", False), ("_u", False), ("_action_v", False),
    ("_p_meas", False), ("_p_true", False), ("_sig", False), ("_err", False), ("_task", False),
    ("_noise", False), ("_ws", False), ("_jac", False), ("_wrr", False), ("_piv", False), ("_wss", False),
    ("_p_plant", True), ("_p_model", True), ("_cp", True), ("_cs", True), ("_scale", True),
)


@njit(cache=True)
def step_batch(
    active, y, quad, actions, mode, residual_scale, kth_min, m, k0, dt, task,
    p_plant, p_model, cp, cs, scale, h_first, h_max, ws, jac, wrr, piv, wss,
    noise, noise_on, p_meas, p_true, u, action_v, sig, err, preview, obs, obs_lo, obs_hi, supply_scale,
    status,
):
    """:func:`orv_gym.envs.kernel.env_step` for every active sub-env (row i of each array)."""
    for i in range(y.shape[0]):
        if active[i]:
            status[i] = K.env_step(
                y[i], quad[i], actions[i], mode, residual_scale, kth_min, m[i], k0[i], dt, task[i],
                p_plant[i], p_model[i], cp[i], cs[i], scale[i], h_first[i], h_max, ws[i], jac[i], wrr[i],
                piv[i], wss[i], noise[i], noise_on, p_meas[i], p_true[i], u[i], action_v[i], sig[i], err[i],
                preview, obs[i], obs_lo, obs_hi, supply_scale,
            )


class MuscleArmVectorEnv(VectorEnv):
    """N independent arms, one compiled step call; the single env's kwargs apply to every arm."""

    env_class: type[MuscleArmEnv] = ORVArmEnv

    def __init__(
        self,
        num_envs: int = 1,
        *,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        max_episode_steps: int | None = None,
        **env_kwargs: Any,
    ) -> None:
        if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        self.num_envs = int(num_envs)
        self.envs = [self.env_class(**env_kwargs) for _ in range(self.num_envs)]
        first = self.envs[0]
        self.render_mode = first.render_mode
        self.metadata = {**first.metadata, "autoreset_mode": self.autoreset_mode}
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.max_episode_steps = max_episode_steps
        self._obs = np.zeros((self.num_envs,) + first.observation_space.shape, dtype=np.float32)
        self._status = np.zeros(self.num_envs, dtype=np.int64)
        self._m = np.zeros(self.num_envs, dtype=np.int64)
        self._k0 = np.zeros(self.num_envs, dtype=np.int64)
        self._elapsed = np.zeros(self.num_envs, dtype=np.int64)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._stack: dict[str, np.ndarray] = {}
        for name, per_episode in _STACKED:
            if per_episode:
                continue  # made by the first reset (their shapes are known then)
            rows = [getattr(env, name) for env in self.envs]
            self._stack[name] = np.stack(rows)
            for i, env in enumerate(self.envs):
                setattr(env, name, self._stack[name][i])
        self._reset_done = False

    # ------------------------------------------------------------------ reset
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"reset got {len(seeds)} seeds for {self.num_envs} envs")
        mask = None
        if options and "reset_mask" in options:
            options = dict(options)
            mask = np.asarray(options.pop("reset_mask"), dtype=bool)
        infos: dict[str, Any] = {}
        for i in range(len(self.envs)):
            if mask is not None and not mask[i]:
                continue
            obs, info = self._reset_one(i, seed=seeds[i], options=options)
            self._obs[i] = obs
            infos = self._add_info(infos, info, i)
        self._autoreset[:] = False if mask is None else (self._autoreset & ~mask)
        self._reset_done = True
        return self._obs.copy(), infos

    def _reset_one(self, i: int, seed=None, options=None):
        env = self.envs[i]
        obs, info = env.reset(seed=seed, options=options)
        # reset built new per-episode arrays: copy them into the stacked rows and rebind
        for name, per_episode in _STACKED:
            if per_episode:
                value = getattr(env, name)
                if name not in self._stack:
                    self._stack[name] = np.zeros((self.num_envs,) + value.shape, dtype=value.dtype)
                store = self._stack[name]
                if store[i].shape != value.shape:
                    raise RuntimeError(f"sub-env {i}: {name} changed shape on reset")
                store[i] = value
                setattr(env, name, store[i])
        self._elapsed[i] = 0
        return obs, info

    # ------------------------------------------------------------------ step
    def step(self, actions):
        if not self._reset_done or len(self._stack) < len(_STACKED):
            raise RuntimeError("call reset() (of every sub-env) before step()")
        raw = np.asarray(actions)
        if raw.dtype.kind not in "biuf":
            raise ValueError(f"actions must be a real number array, got dtype {raw.dtype}: {actions!r}")
        a = raw.astype(np.float64, copy=False)
        expected = self.action_space.shape
        if a.shape != expected:
            raise ValueError(f"actions must have shape {expected}, got shape {a.shape}")
        if not math.isfinite(float(a.sum())) and not np.all(np.isfinite(a)):
            bad = sorted(set(np.nonzero(~np.isfinite(a))[0].tolist()))
            raise ValueError(f"actions must be finite (no NaN or inf); non-finite in sub-env(s) {bad}")
        a = np.ascontiguousarray(a)
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        active = np.ones(self.num_envs, dtype=bool)
        env0 = self.envs[0]
        reset_infos: list[tuple[int, dict]] = []
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            for i in np.nonzero(self._autoreset)[0]:
                obs, info = self._reset_one(int(i))
                self._obs[i] = obs
                reset_infos.append((int(i), info))
                active[i] = False
        elif self.autoreset_mode == AutoresetMode.DISABLED and np.any(self._autoreset):
            waiting = np.nonzero(self._autoreset)[0].tolist()
            raise RuntimeError(f"sub-env(s) {waiting} need a reset (autoreset disabled)")
        for i, env in enumerate(self.envs):
            if not active[i]:
                continue
            if env._needs_reset:
                raise RuntimeError(f"sub-env {i} must be reset before stepping")
            self._m[i] = min(env.control_steps_per_action, env._total_steps - env._k)
            self._k0[i] = env._k
            if env._noise_on:
                env._draw_noise(int(self._m[i]) + 1)
        st = self._stack
        step_batch(
            active, st["_y"], st["_quad"], a, env0._mode, env0.residual_scale_v, THRESHOLD_KTH_MIN,
            self._m, self._k0, env0.control_dt, st["_task"], st["_p_plant"], st["_p_model"], st["_cp"],
            st["_cs"], st["_scale"], st["_h_first"], env0._h_max, st["_ws"], st["_jac"], st["_wrr"],
            st["_piv"], st["_wss"], st["_noise"], env0._noise_on, st["_p_meas"], st["_p_true"], st["_u"],
            st["_action_v"], st["_sig"], st["_err"], env0.preview_s, self._obs, env0._obs_lo, env0._obs_hi,
            env0._supply_scale, self._status,
        )
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        finals: list[tuple[int, np.ndarray, dict]] = []
        for i, env in enumerate(self.envs):
            if not active[i]:
                continue
            self._elapsed[i] += 1
            limit_hit = self.max_episode_steps is not None and self._elapsed[i] >= self.max_episode_steps
            # the final info of a same-step reset is needed as a dict; every other info is built batched below
            obs_i, rewards[i], terminated[i], truncated[i], info = env._finish_step(
                int(self._status[i]), self._obs[i], want_info=same_step
            )
            self._obs[i] = obs_i
            if limit_hit:
                truncated[i] = truncated[i] or not terminated[i]
                env._needs_reset = True
            if same_step and (terminated[i] or truncated[i]):
                finals.append((i, obs_i.copy(), info))
        infos = self._batched_info(active)
        for i, obs_i, info in finals:
            infos = self._add_info(infos, {"final_obs": obs_i, "final_info": info}, i)
            obs_r, info_r = self._reset_one(i)
            self._obs[i] = obs_r
            infos = self._add_info(infos, info_r, i)
        for i, info in reset_infos:
            infos = self._add_info(infos, info, i)
        self._autoreset = terminated | truncated
        return self._obs.copy(), rewards, terminated, truncated, infos

    def _batched_info(self, active: np.ndarray) -> dict[str, Any]:
        """The single env's step info for every active sub-env, as Gymnasium batches it (with _key masks)."""
        sig = self._stack["_sig"]
        env0 = self.envs[0]
        n, ns = env0.n_units, env0.n_spools
        base = K.N_SIG
        values = {
            "time_s": np.array([env._k * env.control_dt for env in self.envs]),
            "angle_rad": sig[:, K.SIG_ANGLE].copy(),
            "rate_rad_s": sig[:, K.SIG_RATE].copy(),
            "reference_rad": sig[:, K.SIG_REFERENCE].copy(),
            "error_rad": sig[:, K.SIG_REFERENCE] - sig[:, K.SIG_ANGLE],
            "supply_pressure_pa": sig[:, K.SIG_SUPPLY].copy(),
            "muscle_pressures_pa": sig[:, base:base + n].copy(),
            "spool_m": sig[:, base + n:base + n + ns].copy(),
            "valve_command_v": sig[:, base + n + ns:base + n + 2 * ns].copy(),
            "recruitment_state": sig[:, K.SIG_RECRUITMENT].astype(np.int64),
            "priming": sig[:, K.SIG_PRIMING].astype(bool),
            "kth": sig[:, K.SIG_KTH].copy(),
            "step_iae_rad_s": sig[:, K.SIG_STEP_IAE].copy(),
            "work_j": sig[:, K.SIG_WORK].copy(),
            "energy_in_j": sig[:, K.SIG_E_IN].copy(),
            "energy_supply_j": sig[:, K.SIG_E_SUPPLY].copy(),
            "control_steps": sig[:, K.SIG_CONTROL_STEPS].astype(np.int64),
            "status": np.array([STATUS_NAMES[int(s)] for s in self._status], dtype=object),
        }
        infos: dict[str, Any] = {}
        for key, value in values.items():
            if not active.all():
                value = value.copy()
                value[~active] = 0 if value.dtype != object else None
            infos[key] = value
            infos[f"_{key}"] = active.copy()
        return infos

    def render(self):
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs):
        for env in self.envs:
            env.close()

    def call(self, name: str, *args, **kwargs) -> tuple:
        results = []
        for env in self.envs:
            attr = getattr(env, name)
            results.append(attr(*args, **kwargs) if callable(attr) else attr)
        return tuple(results)

    def get_attr(self, name: str) -> tuple:
        return tuple(getattr(env, name) for env in self.envs)

    def set_attr(self, name: str, values) -> None:
        if not isinstance(values, (list, tuple)):
            values = [values] * self.num_envs
        for env, value in zip(self.envs, values, strict=True):
            setattr(env, name, value)


class ORVArmVectorEnv(MuscleArmVectorEnv):
    env_class = ORVArmEnv


class MVSArmVectorEnv(MuscleArmVectorEnv):
    env_class = MVSArmEnv


def make_orv_vector(num_envs: int = 1, **kwargs) -> ORVArmVectorEnv:
    """``vector_entry_point`` of orv_gym/ORVArm-v0."""
    return ORVArmVectorEnv(num_envs, **kwargs)


def make_mvs_vector(num_envs: int = 1, **kwargs) -> MVSArmVectorEnv:
    """``vector_entry_point`` of orv_gym/MVSArm-v0."""
    return MVSArmVectorEnv(num_envs, **kwargs)
