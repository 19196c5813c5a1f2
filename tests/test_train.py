"""orv-train (orv_gym.cli.train, orv_gym.training): smoke training per algorithm, resume, atomic saves, errors."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest
from helpers import MVS, ORV

from orv_gym import training
from orv_gym.atomic_files import atomic_save
from orv_gym.cli import train
from orv_gym.tasks import VALIDATION_CONDITIONS

TINY = """
default:
  sac: {learning_starts: 50, buffer_size: 2000, batch_size: 32, policy_kwargs: {net_arch: [16, 16]},
        env_kwargs: {action_mode: residual, agent_dt: 0.005}}
  td3: {learning_starts: 50, buffer_size: 2000, batch_size: 32, policy_kwargs: {net_arch: [16, 16]},
        env_kwargs: {action_mode: residual, agent_dt: 0.005}}
  ppo: {n_steps: 64, batch_size: 32, n_epochs: 1, normalize: true, policy_kwargs: {net_arch: [16, 16]},
        env_kwargs: {action_mode: residual, agent_dt: 0.005}}
"""


@pytest.fixture()
def tiny_hyperparams(tmp_path):
    path = tmp_path / "tiny.yml"
    path.write_text(TINY)
    return path


def run(tmp_path, hp, algo, env=ORV, steps=200, extra=()):
    out = tmp_path / f"run_{algo}"
    code = train.main([
        "--env", env, "--algo", algo, "--timesteps", str(steps), "--hyperparams", str(hp),
        "--out", str(out), "--eval-freq", "100", "--save-freq", "100", "--no-progress", *extra,
    ])
    return code, out


@pytest.mark.parametrize("algo,env", [("sac", ORV), ("td3", MVS),
                                      ("ppo", ORV)])
def test_smoke_training_writes_a_complete_run_folder(tmp_path, tiny_hyperparams, algo, env):
    code, out = run(tmp_path, tiny_hyperparams, algo, env)
    assert code == 0
    config = json.loads((out / "config.json").read_text())
    assert config["algo"] == algo and config["env_id"] == env
    assert config["env_kwargs"] == {"action_mode": "residual", "agent_dt": 0.005}
    assert {"numpy", "torch", "stable_baselines3", "gymnasium"} <= set(config["versions"])
    for name in ("model.zip", "best_model.zip"):
        assert zipfile.is_zipfile(out / name)
    latest = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert zipfile.is_zipfile(out / "checkpoints" / latest["model"])
    if algo == "ppo":
        assert (out / "vecnormalize.pkl").is_file()
    else:
        assert (out / "checkpoints" / "replay_buffer.pkl").is_file()
    assert any((out / "tb").rglob("events.out.tfevents.*"))
    assert not list(out.rglob("*.tmp")) and not list(out.rglob(".*.zip"))  # no temp files left
    # the learning curve in the study's metrics: one entry per evaluation, one value per evaluation episode
    tracking = json.loads((out / "eval" / "tracking.json").read_text())
    assert tracking["timesteps"] == [100, 200]
    n_conditions = len(VALIDATION_CONDITIONS)  # the periodic evaluation's conditions
    assert [len(v) for v in tracking["iae"]] == [n_conditions, n_conditions]
    assert all(v > 0 for e in tracking["iae"] for v in e) and all(0 < v < 1 for e in tracking["efficiency"] for v in e)


def test_threshold_mode_training_produces_a_valid_model(tmp_path, tiny_hyperparams):
    """The learned k_th schedule: PPO in the threshold action mode, a few hundred steps, then used."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    code, out = run(tmp_path, tiny_hyperparams, "ppo", steps=256, extra=("--env-kwargs", "action_mode=threshold"))
    assert code == 0
    config = json.loads((out / "config.json").read_text())
    assert config["env_kwargs"]["action_mode"] == "threshold"
    env = gym.make(ORV, **config["env_kwargs"])
    model = PPO.load(out / "model.zip", env=env, device="cpu")  # the saved action space matches the env's
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (1,) and np.isfinite(action).all()
    _, _, _, _, info = env.step(action)
    assert 0.4 - 1e-9 <= info["kth"] <= 1.0 + 1e-9  # the action is the baseline's k_th, mapped onto [0.4, 1]


def test_resume_continues_from_the_last_checkpoint(tmp_path, tiny_hyperparams):
    code, out = run(tmp_path, tiny_hyperparams, "sac", steps=200)
    assert code == 0
    assert train.main(["--resume", str(out), "--timesteps", "300", "--no-progress"]) == 0
    latest = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert latest["timesteps"] == 300
    # the resumed run's curve continues the first one's
    assert json.loads((out / "eval" / "tracking.json").read_text())["timesteps"] == [100, 200, 300]
    from stable_baselines3 import SAC

    assert SAC.load(out / "model.zip", device="cpu").num_timesteps == 300


def test_a_second_run_into_the_same_folder_is_refused(tmp_path, tiny_hyperparams, capsys):
    assert run(tmp_path, tiny_hyperparams, "sac", steps=100)[0] == 0
    assert run(tmp_path, tiny_hyperparams, "sac", steps=100)[0] == 2
    assert "already holds a run" in capsys.readouterr().err


@pytest.mark.parametrize("argv,message", [
    (["--env", "orv_gym/Nope-v0"], "unknown env id"),
    (["--algo", "dqn2"], "unknown algorithm"),
    (["--env-kwargs", "units=1"], "units"),
    (["--env-kwargs", "{not json"], "not valid JSON"),
])
def test_clear_errors(tmp_path, tiny_hyperparams, capsys, argv, message):
    code = train.main(["--hyperparams", str(tiny_hyperparams), "--out", str(tmp_path / "x"), "--timesteps", "10",
                       "--no-progress", *argv])
    assert code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x" / "config.json").exists()


def test_a_hyperparameter_the_algorithm_does_not_take_is_named(tmp_path, capsys):
    hp = tmp_path / "bad.yml"
    hp.write_text("default:\n  sac: {n_epochs: 64}\n")
    code = train.main(["--algo", "sac", "--hyperparams", str(hp), "--out", str(tmp_path / "x"), "--timesteps", "10",
                       "--no-progress"])
    assert code == 2
    assert "n_epochs" in capsys.readouterr().err


def test_resume_without_a_checkpoint_is_refused(tmp_path, capsys):
    assert train.main(["--resume", str(tmp_path / "nothing")]) == 2
    assert "no config.json" in capsys.readouterr().err


def test_env_kwargs_parsing():
    assert training.parse_env_kwargs('{"units": 3}') == {"units": 3}
    parsed = training.parse_env_kwargs("units=3,action_mode=direct,kth=0.9")
    assert parsed == {"units": 3, "action_mode": "direct", "kth": 0.9}
    with pytest.raises(training.TrainingError, match="key=value"):
        training.parse_env_kwargs("units")


def test_atomic_save_leaves_the_old_file_when_the_save_fails(tmp_path):
    target = tmp_path / "model.zip"
    target.write_bytes(b"old")

    def failing(path):
        with open(path, "wb") as fh:
            fh.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_save(target, failing)
    assert target.read_bytes() == b"old"
    assert list(tmp_path.iterdir()) == [target]
