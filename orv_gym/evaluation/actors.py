"""Actors (obs -> action), the same loop for every policy, and the envs they act in.

A learned model's action space carries the env settings it was trained with
(:mod:`orv_gym.envs.settings`); loading it for an env with another
``action_mode``, ``agent_dt``, ``controller`` or ``kth`` is refused, naming
the setting.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..text import one_line
from .conditions import Condition, EvaluationError
from .model_loading import load_model
from .policy_spec import PolicySpec, evaluation_env_kwargs

Actor = Callable[[np.ndarray, bool], np.ndarray]  # (observation, first step of the episode) -> action


def make_env(env_id: str, kwargs: dict[str, Any], conditions: Sequence[Condition]):
    """The env of a roll-out: its task ranges span ``conditions`` (each is then set per reset)."""
    import gymnasium as gym

    def span(values):
        lo, hi = min(values), max(values)
        return lo if lo == hi else (lo, hi)

    return gym.make(
        env_id,
        max_episode_steps=10**9,  # the roll-out stops at the end of the rise itself
        disable_env_checker=True,
        dtheta_deg=span([c.dtheta_deg for c in conditions]),
        mass_kg=span([c.mass_kg for c in conditions]),
        period_s=span([c.period_s for c in conditions]),
        **kwargs,
    )


def check_policy(spec: PolicySpec, valves: Sequence[str], conditions: Sequence[Condition],
                 keep_randomization: bool = False) -> list[str]:
    """Build the envs and (for a learned policy) load the model once; raise EvaluationError if anything fails.

    Returns the valves the policy is evaluated on.
    """
    use = spec.valves(valves)
    for valve in use:
        env_id, kwargs = evaluation_env_kwargs(spec, valve, keep_randomization)
        try:
            env = make_env(env_id, kwargs, conditions)
            for c in conditions:
                env.reset(seed=0, options={"dtheta_deg": c.dtheta_deg, "mass_kg": c.mass_kg, "period_s": c.period_s})
            env.step(np.zeros(env.action_space.shape, dtype=np.float32))  # loads the step kernel before workers fork
        except Exception as exc:  # noqa: BLE001 - anything the env refuses is reported, naming the policy
            raise EvaluationError(f"policy {spec.source!r} on {env_id}: the environment refused its settings: "
                                  f"{one_line(exc)}") from None
        if spec.kind in ("learned", "table"):
            act = make_actor(spec, env)  # raises EvaluationError naming the path or the table
            del act
        env.close()
    return use


def _baseline_actor(spec: PolicySpec, env) -> Actor:
    if env.unwrapped.action_mode == "direct":
        from ..baseline_policy import BaselinePolicy

        policy = BaselinePolicy.from_env(env)
        memory: dict[str, Any] = {"state": None}

        def act(obs: np.ndarray, first: bool) -> np.ndarray:
            action, memory["state"] = policy.predict(
                obs, state=None if first else memory["state"], episode_start=np.array([first]), deterministic=True
            )
            return action

        return act
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    return lambda obs, first: zero


class TableActor:
    """The per-task k_th table's actor (a threshold action per step); ``kth_for`` names its k_th for a condition."""

    def __init__(self, spec: PolicySpec, env) -> None:
        from ..yardsticks.table import KthTablePolicy, TableError

        try:
            self.policy = KthTablePolicy.from_env(env, spec.table_path, spec.energy_weight)
        except TableError as exc:
            raise EvaluationError(f"policy {spec.label!r}: {exc}") from None

    def kth_for(self, condition: Condition) -> float:
        return self.policy.kth_for(condition.dtheta_deg, condition.mass_kg)

    def __call__(self, obs: np.ndarray, first: bool) -> np.ndarray:
        return self.policy.predict(obs)[0]


def _learned_actor(spec: PolicySpec, env) -> Actor:
    from stable_baselines3.common.utils import check_for_correct_spaces

    from ..envs.settings import mismatch, settings_of

    model = load_model(spec)
    differs = mismatch(settings_of(model.action_space), settings_of(env.action_space))
    if differs:
        raise EvaluationError(
            f"policy path {spec.model_path!r}: the model was trained in another env setting than "
            f"{spec.env_id} with env_kwargs {spec.env_kwargs}: {differs}"
        )
    try:
        check_for_correct_spaces(env, model.observation_space, model.action_space)
    except ValueError as exc:
        obs_shape, act_shape = env.observation_space.shape, env.action_space.shape
        m_obs = getattr(model.observation_space, "shape", None)
        m_act = getattr(model.action_space, "shape", None)
        raise EvaluationError(
            f"policy path {spec.model_path!r}: the model's spaces (observation {m_obs}, action {m_act}) do not "
            f"match {spec.env_id} with its config.json env_kwargs (observation {obs_shape}, action {act_shape}): "
            f"{one_line(exc)}"
        ) from None
    normalize = None
    if spec.vecnormalize_path:
        try:
            from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

            venv = DummyVecEnv([lambda: env])  # only carries the spaces: never stepped
            vn = VecNormalize.load(spec.vecnormalize_path, venv)
        except Exception as exc:  # noqa: BLE001
            raise EvaluationError(
                f"policy path {spec.vecnormalize_path!r}: cannot load the VecNormalize statistics: {one_line(exc)}"
            ) from None
        vn.training = False
        vn.norm_reward = False
        normalize = vn.normalize_obs
    memory: dict[str, Any] = {"state": None}

    def act(obs: np.ndarray, first: bool) -> np.ndarray:
        o = normalize(obs) if normalize is not None else obs
        action, memory["state"] = model.predict(
            o, state=None if first else memory["state"], episode_start=np.array([first]), deterministic=True
        )
        return action

    return act


# the actor of each spec kind ("baseline" | "learned" | "table")
_ACTORS: dict[str, Callable[[PolicySpec, Any], Actor]] = {"baseline": _baseline_actor, "learned": _learned_actor,
                                                          "table": TableActor}


def make_actor(spec: PolicySpec, env) -> Actor:
    """The actor of ``spec`` in ``env`` (a learned model loaded and checked against the env's spaces)."""
    return _ACTORS[spec.kind](spec, env)
