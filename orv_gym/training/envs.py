"""The training and evaluation environments of a run (SB3 vectorized envs, optional VecNormalize)."""

from __future__ import annotations

import inspect
import warnings
from typing import Any

import gymnasium as gym

from .. import ENV_IDS
from .config import RunConfig, TrainingError, vec_env_wrapper

VEC_ENVS = ("batched", "dummy", "subproc")


class FixedConditions(gym.Wrapper):
    """Cycles through a fixed list of task conditions on every reset (for evaluation)."""

    def __init__(self, env: gym.Env, conditions: list[dict[str, float]]) -> None:
        super().__init__(env)
        if not conditions:
            raise TrainingError("evaluation needs at least one condition")
        self.conditions = list(conditions)
        self._next = 0

    def reset(self, *, seed=None, options=None):
        options = {**self.conditions[self._next % len(self.conditions)], **(options or {})}
        self._next += 1
        return self.env.reset(seed=seed, options=options)


def warm_up(env_id: str, env_kwargs: dict[str, Any]) -> None:
    """Make, reset and step one env here: a bad kwarg fails in this process, and numba compiles (and caches)
    the step once, before any SubprocVecEnv worker starts, instead of in every worker at the same time
    (benchmarks/results/bench_coldstart.json)."""
    import numpy as np

    env = gym.make(env_id, **env_kwargs)
    try:
        env.reset(seed=0)
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    finally:
        env.close()


def make_vec_env(env_id: str, n_envs: int, seed: int, env_kwargs: dict[str, Any], vec_env: str,
                 conditions: list[dict[str, float]] | None = None):
    """``n_envs`` envs of ``env_id`` in one SB3 VecEnv (``vec_env``: dummy, subproc or batched)."""
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if env_id not in gym.registry:
        raise TrainingError(f"unknown env id {env_id!r}; orv_gym registers {list(ENV_IDS.values())}")
    if vec_env not in VEC_ENVS:
        raise TrainingError(f"--vec-env must be one of {list(VEC_ENVS)}, got {vec_env!r}")
    try:
        warm_up(env_id, env_kwargs)  # fail here, with the env's own message, not in a subprocess
    except (TypeError, ValueError) as exc:
        raise TrainingError(f"cannot make {env_id} with env kwargs {env_kwargs}: {exc}") from None
    if vec_env == "batched" and not conditions:
        from stable_baselines3.common.vec_env import VecMonitor

        from ..envs.sb3 import BatchedVecEnv

        venv = BatchedVecEnv(env_id, n_envs, env_kwargs)
        venv.seed(seed)
        return VecMonitor(venv)
    wrapper = (lambda env: FixedConditions(env, conditions)) if conditions else None
    return sb3_make_vec_env(
        env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs,
        vec_env_cls=SubprocVecEnv if vec_env == "subproc" else DummyVecEnv, wrapper_class=wrapper,
    )


def apply_vec_env_wrapper(env, wrapper: Any, env_id: str, env_kwargs: dict[str, Any], where: str):
    """``env`` in the hyperparameters' ``vec_env_wrapper`` (the Zoo's key; None: unchanged)."""
    resolved = vec_env_wrapper(wrapper, where)
    if resolved is None:
        return env
    cls, kwargs = resolved
    if "env_id" in inspect.signature(cls).parameters:  # orv_gym's wrappers are told the env directly
        kwargs = {"env_id": env_id, "env_kwargs": env_kwargs, **kwargs}
    return cls(env, **kwargs)


def build_envs(config: RunConfig):
    """(training env, evaluation env) of a run; the evaluation env cycles through ``config.eval_conditions``."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    env = make_vec_env(config.env_id, config.n_envs, config.seed, config.env_kwargs, config.vec_env)
    eval_env = make_vec_env(config.env_id, 1, config.seed + 10_000, config.env_kwargs, "dummy",
                            conditions=config.eval_conditions)
    if config.vec_env == "batched":
        # the same wrapper type as the training env (EvalCallback warns otherwise); VecMonitor's
        # warning that the per-env Monitors' statistics are overwritten is moot: both count the same episodes
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="The environment is already wrapped with a `Monitor`")
            eval_env = VecMonitor(eval_env)
    # the reward wrapper on both, as the Zoo does (SB3 syncs VecNormalize through wrapper chains of one shape);
    # the periodic evaluation's record (eval/tracking.json) is the env's IAE and efficiency from the infos
    where = f"{config.out}/config.json"
    env = apply_vec_env_wrapper(env, config.vec_env_wrapper, config.env_id, config.env_kwargs, where)
    eval_env = apply_vec_env_wrapper(eval_env, config.vec_env_wrapper, config.env_id, config.env_kwargs, where)
    if config.normalize:
        env = VecNormalize(env, **config.normalize)
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False,
                                **{k: v for k, v in config.normalize.items() if k != "norm_reward"})
    return env, eval_env
