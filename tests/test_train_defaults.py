"""A bare ``python train.py`` trains the README's recipe: PPO, the learned k_th schedule, batched, on ORVArm-v1.

The defaults are resolved (orv_gym.training.run.resolve_config), not trained: test_reward_scale.py trains the
recipe's pipeline for a few hundred steps.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
import yaml

from orv_gym import ENV_IDS
from orv_gym.cli.train import build_parser
from orv_gym.training.config import HYPERPARAMS_DIR
from orv_gym.training.run import resolve_config
from orv_gym.versions import LATEST_VERSION, parse_env_id

REPO = Path(__file__).resolve().parents[1]


def _resolve(argv: list[str]):
    return resolve_config(build_parser().parse_args(argv))


@pytest.fixture
def bare(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the default run folder, runs/<env>_<algo>_<seed>, is relative
    return _resolve([])


def _shipped_ppo() -> dict:
    """ppo.yml's entry for the latest ORV env, read here with yaml alone (the YAML anchor merged)."""
    return yaml.safe_load((HYPERPARAMS_DIR / "ppo.yml").read_text())[ENV_IDS["orv"]]


def test_the_bare_command_trains_ppo_in_threshold_mode_batched_on_the_latest_orv(bare):
    cls, config = bare
    assert (cls.__name__, config.algo) == ("PPO", "ppo")
    assert config.env_id == ENV_IDS["orv"] == "orv_gym/ORVArm-v1"
    assert parse_env_id(config.env_id) == ("orv", LATEST_VERSION)
    assert config.vec_env == "batched"
    assert config.env_kwargs["action_mode"] == "threshold"  # the learned k_th schedule
    assert Path(config.hyperparams_file) == HYPERPARAMS_DIR / "ppo.yml"
    assert Path(config.out) == Path("runs/ORVArm-v1_ppo_0")


def test_the_bare_command_takes_the_shipped_hyperparameters(bare):
    _, config = bare
    shipped = _shipped_ppo()
    assert config.timesteps == shipped["n_timesteps"] == 500000
    assert config.n_envs == shipped["n_envs"] == 8
    assert config.env_kwargs == shipped["env_kwargs"]
    assert config.policy == shipped["policy"]
    assert config.normalize == {**shipped["normalize"], "gamma": shipped["gamma"]}  # the Zoo's reading
    assert config.vec_env_wrapper == shipped["vec_env_wrapper"]  # the per-task normalized tracking reward
    run_keys = {"n_timesteps", "n_envs", "env_kwargs", "policy", "normalize", "vec_env_wrapper"}
    assert config.algo_kwargs == {k: v for k, v in shipped.items() if k not in run_keys}


def test_the_bare_command_is_the_readmes_recipe(bare, tmp_path):
    readme = (REPO / "README.md").read_text()
    commands = re.findall(r"^python train\.py .*$", readme, flags=re.M)
    assert commands, "the README shows no train.py command"
    recipe = shlex.split(commands[0])[2:]
    _, from_readme = _resolve(recipe)
    _, config = bare
    differs = {k for k, v in config.to_json().items() if from_readme.to_json()[k] != v}
    assert differs <= {"out", "started"}, differs  # the README names its run folder


def test_the_bare_command_builds_one_batched_env_of_eight_threshold_arms(bare):
    from orv_gym.envs.sb3 import BatchedVecEnv
    from orv_gym.training import make_vec_env

    _, config = bare
    env = make_vec_env(config.env_id, config.n_envs, config.seed, config.env_kwargs, config.vec_env)
    try:
        assert isinstance(env.venv, BatchedVecEnv) and env.num_envs == 8
        assert env.action_space.shape == (1,)  # one number: the priming threshold
    finally:
        env.close()


@pytest.mark.parametrize("flags, algo, mode", [
    (["--algo", "sac"], "sac", "residual"),
    (["--algo", "td3"], "td3", "residual"),
    (["--env-kwargs", "action_mode=residual"], "ppo", "residual"),
    (["--env-kwargs", "action_mode=direct"], "ppo", "direct"),
])
def test_other_algorithms_and_modes_are_one_flag_away(tmp_path, monkeypatch, flags, algo, mode):
    monkeypatch.chdir(tmp_path)
    cls, config = _resolve(flags)
    assert (config.algo, cls.__name__.lower(), config.env_kwargs["action_mode"]) == (algo, algo, mode)
    assert config.env_id == ENV_IDS["orv"] and config.vec_env == "batched"
    assert _resolve(flags + ["--vec-env", "dummy"])[1].vec_env == "dummy"


def test_the_help_states_the_defaults(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "python train.py # the README's recipe" in text
    assert "default: ppo" in text and "batched (all envs in one compiled call; the default)" in text
