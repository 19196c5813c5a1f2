"""Stable-Baselines3 adapter for the batched environments.

SB3 does not take Gymnasium ``VectorEnv``s; :class:`BatchedVecEnv` exposes
:class:`~orv_gym.envs.vector.MuscleArmVectorEnv` as an SB3 ``VecEnv`` with
SB3's conventions: immediate autoreset, the final observation in
``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]``
for truncations. Wrap it in ``VecMonitor`` for episode statistics (train.py
does).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

import orv_gym  # noqa: F401  (registers the ids)

from .vector import MuscleArmVectorEnv


class BatchedVecEnv(VecEnv):
    def __init__(self, env_id: str, num_envs: int, env_kwargs: dict[str, Any] | None = None) -> None:
        venv = gym.make_vec(env_id, num_envs=num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **(env_kwargs or {}))
        if not isinstance(venv, MuscleArmVectorEnv):
            raise ValueError(f"{env_id} has no batched implementation (got {type(venv).__name__})")
        self.venv = venv
        super().__init__(num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self):
        seeds = [s for s in self._seeds] if any(s is not None for s in self._seeds) else None
        options = self._options[0] if self._options and self._options[0] else None
        obs, infos = self.venv.reset(seed=seeds, options=options)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [self._info_at(infos, i) for i in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        dones = terminated | truncated
        out = []
        for i in range(self.num_envs):
            if dones[i]:
                info = dict(infos["final_info"]) if "final_info" in infos else {}
                info = self._info_at(info, i) if info else {}
                info["terminal_observation"] = infos["final_obs"][i]
                info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            else:
                info = self._info_at(infos, i)
            out.append(info)
        return obs, rewards.astype(np.float32), dones, out

    @staticmethod
    def _info_at(infos: dict, i: int) -> dict:
        item = {}
        for key, value in infos.items():
            if key.startswith("_"):
                continue
            mask = infos.get(f"_{key}")
            if mask is not None and not mask[i]:
                continue
            item[key] = value[i] if isinstance(value, np.ndarray) or isinstance(value, list) else value
        return item

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self.venv.envs[i], attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        for i in self._get_indices(indices):
            setattr(self.venv.envs[i], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        return [
            getattr(self.venv.envs[i], method_name)(*method_args, **method_kwargs) for i in self._get_indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [env.render() for env in self.venv.envs]
