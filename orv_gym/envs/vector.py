"""Batched environments: N arms stepped in one compiled call.

``gym.make_vec("orv_gym/ORVArm-v1", num_envs=N)`` (any registered version) returns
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

import time
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import kernel as K
from .base import MuscleArmEnv
from .buffers import check_actions, step_info_batch
from .info import EPISODE_DTYPES, INFO_KEYS
from .mvs_arm import MVSArmEnv
from .orv_arm import ORVArmEnv

# Batches below PARALLEL_MIN_ENVS sub-envs always use the serial kernel
# (K.step_batch); from it on (parallel=None, the default) the env measures:
# every PROBE_PERIOD steps it times PROBE_CALLS steps with each kernel,
# alternating (after one untimed call of each), and uses the one faster per
# stepped sub-env until the next probe (per sub-env: when all episodes have
# one length, the probe's first call can be the step that autoresets all). The parallel
# kernel (K.step_batch_parallel: the serial kernel on one block of rows per
# core, in threads that release the GIL) pays only if the cores are free: on a
# loaded machine a thread that waits for a core stalls every call.
# Both give the same results bit for bit, so the choice never changes them.
# Threshold: where the parallel kernel won at every larger N in
# benchmarks/bench_vector.py ("threshold" section of bench_vector.json:
# N = 32 with random direct actions, 64 in residual mode, on a loaded machine;
# the crossover moves with the load, which is why the probe decides above it).
PARALLEL_MIN_ENVS = 32
PROBE_PERIOD = 500
PROBE_CALLS = 4
# (info key, its batch mask's key) in the info's order, formatted once
_KEYS_AND_MASKS = tuple((key, f"_{key}") for key in INFO_KEYS)
# dtype -> the episode entries of that dtype, in order (EpisodeColumns keeps one block per dtype)
_EPISODE_GROUPS: dict[np.dtype, tuple[str, ...]] = {}
for _key, _dtype in EPISODE_DTYPES.items():
    _EPISODE_GROUPS[_dtype] = _EPISODE_GROUPS.get(_dtype, ()) + (_key,)


class EpisodeColumns:
    """The sub-envs' episode info entries (task, randomization, faults), set at each sub-env's reset.

    One 2-D block per dtype, a row per key and a column per sub-env, so that a step's info copies three
    blocks instead of one array per key.
    """

    def __init__(self, num_envs: int) -> None:
        self.blocks = {dtype: np.zeros((len(keys), num_envs), dtype=dtype) for dtype, keys in _EPISODE_GROUPS.items()}

    def set_row(self, i: int, info: dict[str, Any]) -> None:
        """Sub-env ``i``'s entries from its reset info."""
        for dtype, keys in _EPISODE_GROUPS.items():
            block = self.blocks[dtype]
            for j, key in enumerate(keys):
                block[j, i] = info[key]

    def arrays(self) -> dict[str, np.ndarray]:
        """key -> a fresh array over the sub-envs (rows of new copies: what a caller changes stays theirs)."""
        out: dict[str, np.ndarray] = {}
        for dtype, keys in _EPISODE_GROUPS.items():
            out.update(zip(keys, self.blocks[dtype].copy()))
        return out


def step_batch(active, F, C, actions, obs, m, k0, status, parallel=False):
    """Step the active rows of the stacked blocks F (serial or parallel kernel; identical results)."""
    kernels = K.KERNELS[int(C[K.C_METHOD])]
    if parallel:
        kernels.step_batch_parallel(active, F, C, actions, obs, m, k0, status)
    else:
        kernels.step_batch(active, F, C, actions, obs, m, k0, status)


class MuscleArmVectorEnv(VectorEnv):
    """N independent arms, one compiled step call; the single env's kwargs apply to every arm.

    ``parallel``: step the arms in threads, a block of rows per core (True), one after another
    (False), or choose (None: serial below ``PARALLEL_MIN_ENVS`` arms, from
    there on whichever kernel measures faster, re-measured every
    ``PROBE_PERIOD`` steps). Either way the results are the same bit for bit;
    ``uses_parallel`` tells which kernel the last step used.
    """

    env_class: type[MuscleArmEnv] = ORVArmEnv

    def __init__(
        self,
        num_envs: int = 1,
        *,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        max_episode_steps: int | None = None,
        parallel: bool | None = None,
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
        self._active = np.ones(self.num_envs, dtype=bool)
        self.parallel = None if parallel is None else bool(parallel)
        self.uses_parallel = bool(parallel)
        self._calls = 0
        self._probe_s = [0.0, 0.0]
        self._probe_rows = [0, 0]
        # every sub-env's run-time arrays live in one block: stack the blocks, rebind the sub-envs to the rows
        self._F = np.stack([env.buffers.block for env in self.envs])
        self._last_obs = np.zeros_like(self._obs)
        for i, env in enumerate(self.envs):
            env.bind_block(self._F[i])
            env.bind_last_observation(self._last_obs[i])
        self._total_steps = np.zeros(self.num_envs, dtype=np.int64)  # each sub-env's episode length (its reset)
        self._weights_of: list[Any] = []  # the sub-envs' reward weights the arrays below were built from
        self._weights = np.zeros((3, self.num_envs))
        self._C = first.buffers.shared
        self._sig = slice(*first.buffers.offsets["sig"])
        self._episode = EpisodeColumns(self.num_envs)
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
        obs, info = self.envs[i].reset(seed=seed, options=options)  # fills its rows of the stacked blocks
        self._elapsed[i] = 0
        self._total_steps[i] = self.envs[i]._total_steps
        self._episode.set_row(i, info)
        return obs, info

    # ------------------------------------------------------------------ step
    def step(self, actions):
        if not self._reset_done:
            raise RuntimeError("call reset() (of every sub-env) before step()")
        a = check_actions(actions, self.action_space.shape, batched=True)
        active = self._active
        active[:] = True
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
        self._prepare_active(active)
        self._step_kernel(active, a)
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        rewards, terminated, truncated = self._finish_active(active)
        finals: list[tuple[int, np.ndarray, dict]] = []
        if same_step:
            for i in np.flatnonzero(terminated | truncated).tolist():
                finals.append((i, self._obs[i].copy(), self.envs[i]._info()))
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

    def _prepare_active(self, active: np.ndarray) -> None:
        """The single env's ``prepare_step`` for every active sub-env, batched: control periods and start instants.

        Same checks, the same ``m`` and ``k0``, and the same sensor-noise draws (each from its sub-env's
        ``np_random``, in sub-env order) as N calls of it, without a Python call per sub-env.
        """
        envs = self.envs
        rows = np.flatnonzero(active).tolist()
        for i in rows:
            if envs[i]._needs_reset:
                raise RuntimeError(f"sub-env {i} must be reset before stepping")
        self._k0[:] = [env._k for env in envs]
        np.minimum(envs[0].control_steps_per_action, self._total_steps - self._k0, out=self._m)
        if envs[0]._noise_on:
            m = self._m.tolist()
            for i in rows:
                envs[i]._draw_noise(m[i] + 1)

    def _reward_weights(self) -> np.ndarray:
        """Rows (tracking, energy, failure) of the sub-envs' reward weights (rebuilt when one was replaced)."""
        current = [env.reward_weights for env in self.envs]
        if len(current) != len(self._weights_of) or any(a is not b for a, b in zip(current, self._weights_of)):
            self._weights = np.array([[w.tracking_per_rad_s for w in current], [w.energy_per_j for w in current],
                                      [w.failure for w in current]])
            self._weights_of = current
        return self._weights

    def _finish_active(self, active: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The single env's ``finish_step`` for every active sub-env, batched: (rewards, terminated, truncated).

        The same bookkeeping (control instant, step count, the last observation kept or repeated) and the
        same rewards bit for bit: the same float64 operations in the same order, on arrays. Inactive rows
        (reset in this call) get zeros and ``False``.
        """
        envs = self.envs
        sig = self._F[:, self._sig]
        status = self._status
        k_new = self._k0 + sig[:, K.SIG_CONTROL_STEPS].astype(np.int64)
        terminated = active & (status != 0)
        truncated = active & ~terminated & (k_new >= self._total_steps)
        not_finite = active & (status >= 2)
        kept = active & ~not_finite
        self._last_obs[kept] = self._obs[kept]
        self._obs[not_finite] = self._last_obs[not_finite]  # the state is not finite: repeat the last observation
        track, energy, failure = self._reward_weights()
        with np.errstate(all="ignore"):  # a non-finite state's signals: the single env's Python floats do not warn
            rewards = -(track * sig[:, K.SIG_STEP_IAE] + energy * sig[:, K.SIG_E_SUPPLY])
        rewards[terminated] -= failure[terminated]
        bad = ~np.isfinite(rewards)
        rewards[bad] = -failure[bad]
        rewards[~active] = 0.0
        k_list = k_new.tolist()
        for i in np.flatnonzero(active).tolist():
            env = envs[i]
            env._k = k_list[i]
            env._steps += 1
        self._elapsed[active] += 1
        if self.max_episode_steps is not None:
            limit_hit = active & (self._elapsed >= self.max_episode_steps)
            truncated |= limit_hit & ~terminated
        else:
            limit_hit = np.zeros_like(active)
        for i in np.flatnonzero(terminated | truncated | limit_hit).tolist():
            envs[i].end_episode()
        if envs[0].render_mode == "human":
            for i in np.flatnonzero(active).tolist():
                envs[i].render()
        return rewards, terminated, truncated

    def _step_kernel(self, active: np.ndarray, actions: np.ndarray) -> None:
        """One call of the serial or the parallel kernel (see ``parallel``), timing it while probing."""
        args = (active, self._F, self._C, actions, self._obs, self._m, self._k0, self._status)
        if self.parallel is not None or self.num_envs < PARALLEL_MIN_ENVS:
            self.uses_parallel = bool(self.parallel)
            step_batch(*args, parallel=self.uses_parallel)
            return
        c = self._calls % PROBE_PERIOD
        self._calls += 1
        if c >= 2 * (PROBE_CALLS + 1):
            step_batch(*args, parallel=self.uses_parallel)
            return
        par = c % 2 == 1
        t0 = time.perf_counter()
        step_batch(*args, parallel=par)
        if c >= 2:  # the first call of each kernel is not timed: it may start the thread pool
            self._probe_s[par] += time.perf_counter() - t0
            self._probe_rows[par] += int(np.count_nonzero(active))
        self.uses_parallel = par
        if c == 2 * PROBE_CALLS + 1:
            serial_s, parallel_s = self._probe_s
            serial_rows, parallel_rows = self._probe_rows
            if serial_rows and parallel_rows:
                # per stepped row: a call that steps few rows (the sub-envs' autoresets) is cheap either way
                self.uses_parallel = parallel_s / parallel_rows < serial_s / serial_rows
            self._probe_s = [0.0, 0.0]
            self._probe_rows = [0, 0]

    def _batched_info(self, active: np.ndarray) -> dict[str, Any]:
        """The single env's step info for every active sub-env, as Gymnasium batches it (with _key masks).

        The inactive rows (sub-envs reset in this call) are zeros here; their reset infos fill them.
        """
        env0 = self.envs[0]
        times = [env.control_instant * env.control_dt for env in self.envs]
        values = step_info_batch(self._F[:, self._sig], times, env0.n_units, env0.n_spools)
        values.update(self._episode.arrays())
        # the _key masks: rows of one block (one fill instead of a copy of `active` per key), each its own memory
        masks = np.empty((len(_KEYS_AND_MASKS), self.num_envs), dtype=np.bool_)
        masks[:] = active
        infos: dict[str, Any] = {}
        inactive = None if active.all() else ~active
        for (key, mask_key), mask in zip(_KEYS_AND_MASKS, masks):
            value = values[key]
            if inactive is not None:
                value[inactive] = 0
            infos[key] = value
            infos[mask_key] = mask
        return infos

    def _add_info(self, vector_infos: dict[str, Any], env_info: dict[str, Any], env_num: int) -> dict[str, Any]:
        """Gymnasium's batching of one sub-env's info, with its ``np.bool_`` entries batched as bool arrays.

        Gymnasium types the batch array for Python scalars and ``np.number`` only, so an ``np.bool_``
        (``priming``, ``fault_muscle_skip``) would start an object array (at reset, in ``final_info``).
        """
        # as Python bools they make bool arrays (same values, same key order)
        env_info = {key: bool(value) if isinstance(value, np.bool_) else value for key, value in env_info.items()}
        return super()._add_info(vector_infos, env_info, env_num)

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
    """``vector_entry_point`` of every registered version of orv_gym/ORVArm."""
    return ORVArmVectorEnv(num_envs, **kwargs)


def make_mvs_vector(num_envs: int = 1, **kwargs) -> MVSArmVectorEnv:
    """``vector_entry_point`` of every registered version of orv_gym/MVSArm."""
    return MVSArmVectorEnv(num_envs, **kwargs)
