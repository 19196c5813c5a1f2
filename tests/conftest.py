"""Shared fixtures (helpers without state are in helpers.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory):
    """``tiny_model(env_id, **env_kwargs)``: the path of a PPO model trained for 64 steps there (cached per setting)."""
    cache: dict[str, Path] = {}

    def make(env_id: str = "orv_gym/ORVArm-v0", **env_kwargs) -> Path:
        key = json.dumps([env_id, env_kwargs], sort_keys=True)
        if key not in cache:
            gym = pytest.importorskip("gymnasium")
            sb3 = pytest.importorskip("stable_baselines3")
            env = gym.make(env_id, **env_kwargs)
            model = sb3.PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu",
                            policy_kwargs={"net_arch": [8]})
            model.learn(64)
            path = tmp_path_factory.mktemp("model") / "model.zip"
            model.save(path)
            cache[key] = path
        return cache[key]

    return make


@pytest.fixture(scope="session")
def tiny_threshold_model(tiny_model) -> Path:
    """A threshold-mode ORVArm-v0 model at the shipped 5 ms agent period."""
    return tiny_model("orv_gym/ORVArm-v0", action_mode="threshold", agent_dt=0.005)
