"""Issue 11: the tools RL researchers already use (RL Zoo, Gymnasium make_vec and video, packaging, threads,
the fixed info layout that TorchRL and the vector envs batch)."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from helpers import INFO_SPEC, MODES, MVS, NOISE, ORV, RANDOMIZE, assert_info_layout, assert_same, info_layout

import orv_gym
from orv_gym import training
from orv_gym.baseline_policy import BaselinePolicy
from orv_gym.cli import evaluate, train
from orv_gym.envs.info import (
    EPISODE_KEYS,
    FAULT_NEUTRAL,
    MUSCLE_FAULT_KINDS,
    RANDOMIZATION_KEYS,
    STATUS_NAMES,
    status_name,
)
from orv_gym.envs.settings import ArmActionSpace, mismatch, settings_of
from orv_gym.evaluation import EvaluationError, parse_policy
from orv_gym.evaluation.policies import check_policy

REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / "orv_gym" / "hyperparams"
RESIDUAL_5MS = {"action_mode": "residual", "agent_dt": 0.005}


# ---------------------------------------------------------------------------- 1. one hyperparameter format


def test_shipped_hyperparams_are_one_zoo_file_per_algorithm_with_the_old_values():
    assert sorted(p.name for p in SHIPPED.glob("*.yml")) == ["ppo.yml", "sac.yml", "td3.yml", "tqc.yml"]
    for path in SHIPPED.glob("*.yml"):
        table = yaml.safe_load(path.read_text())
        assert "default" in table, path
        # PPO's defaults are the learned-control results' (the learned k_th schedule), the others residual
        mode = "threshold" if path.name == "ppo.yml" else "residual"
        for entry in table.values():  # env id -> params, no algorithm level (the Zoo's KeyError 'n_timesteps')
            assert "n_timesteps" in entry and entry["env_kwargs"]["action_mode"] == mode, path
            assert entry["env_kwargs"]["agent_dt"] == 0.005
    sac = training.load_hyperparams(None, ORV, "sac")
    assert (sac["n_timesteps"], sac["batch_size"], sac["tau"], sac["policy_kwargs"]) == (150000, 256, 0.01,
                                                                                      {"net_arch": [128, 128]})
    assert training.load_hyperparams(None, MVS, "sac")["env_kwargs"] == {**RESIDUAL_5MS, "kth": 0.6}
    ppo = training.load_hyperparams(None, ORV, "ppo")
    assert ppo["normalize"] == {"norm_obs": True, "norm_reward": False, "gamma": 0.98}  # obs only, as before
    assert (ppo["n_envs"], ppo["n_steps"], ppo["policy_kwargs"]["log_std_init"]) == (8, 512, -1.0)
    assert ppo["env_kwargs"] == {"action_mode": "threshold", "agent_dt": 0.005, "reward_energy": 0.003}


def test_train_reads_a_zoo_file_a_folder_and_the_old_nested_layout(tmp_path):
    zoo = tmp_path / "sac.yml"
    zoo.write_text("default: {n_timesteps: 10, env_kwargs: {agent_dt: 0.002}, learning_starts: 5}\n"
                   f"{MVS}: {{n_timesteps: 20, policy_kwargs: \"dict(net_arch=[8, 8], activation_fn=nn.ReLU)\"}}\n")
    assert training.load_hyperparams(zoo, ORV, "sac")["env_kwargs"] == {"agent_dt": 0.002}
    mvs = training.load_hyperparams(zoo, MVS, "sac")
    assert mvs["policy_kwargs"] == {"net_arch": [8, 8], "activation_fn": "ReLU"}  # the Zoo's string, not eval'd
    assert training.load_hyperparams(tmp_path, ORV, "sac")["n_timesteps"] == 10  # folder -> <algo>.yml
    with pytest.raises(training.TrainingError, match="no td3.yml"):
        training.load_hyperparams(tmp_path, ORV, "td3")
    legacy = tmp_path / "old.yml"
    legacy.write_text("default:\n  sac: {n_timesteps: 7}\n")
    assert training.load_hyperparams(legacy, ORV, "sac") == {"n_timesteps": 7}
    bad = tmp_path / "bad.yml"
    bad.write_text("default: {policy_kwargs: \"dict(net_arch=__import__('os'))\"}\n")
    with pytest.raises(training.TrainingError, match="must be a literal"):
        training.load_hyperparams(bad, ORV, "sac")


@pytest.fixture(scope="module")
def zoo_run(tmp_path_factory):
    """``rl_zoo3.train`` on the shipped sac.yml, tiny budget (n_timesteps overridden), eval env in the run's kwargs."""
    logs = tmp_path_factory.mktemp("zoo")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "sac", "--env", ORV, "--gym-packages", "orv_gym",
           "--conf-file", str(SHIPPED / "sac.yml"), "-n", "300", "--eval-freq", "150", "--eval-episodes", "1",
           "--seed", "0", "-f", str(logs), "--hyperparams", "learning_starts:100", "buffer_size:1000",
           "batch_size:32", "policy_kwargs:dict(net_arch=[16, 16])",
           "--eval-env-kwargs", "action_mode:'residual'", "agent_dt:0.005"]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return logs / "sac" / "orv_gym-ORVArm-v1_1"


def test_rl_zoo_trains_from_the_shipped_file_with_its_env_kwargs(zoo_run):
    from orv_gym.evaluation.policies import zoo_yaml

    config = zoo_yaml(zoo_run / "orv_gym-ORVArm-v1" / "config.yml")
    assert config["env_kwargs"] == RESIDUAL_5MS and config["gamma"] == 0.98  # from sac.yml
    from stable_baselines3 import SAC

    model = SAC.load(zoo_run / "orv_gym-ORVArm-v1.zip", device="cpu")
    assert settings_of(model.action_space) == {**RESIDUAL_5MS, "controller": "corrected", "kth": 1.0}


# ---------------------------------------------------------------------------- 2. evaluate.py on Zoo run folders


def test_evaluate_scores_a_zoo_run_folder_exactly_like_our_own_run(zoo_run, tmp_path):
    ours = tmp_path / "ours"
    ours.mkdir()
    shutil.copy(zoo_run / "orv_gym-ORVArm-v1.zip", ours / "model.zip")
    (ours / "config.json").write_text(json.dumps({"algo": "sac", "env_id": ORV, "env_kwargs": RESIDUAL_5MS}))
    zoo_model = parse_policy(str(zoo_run / "orv_gym-ORVArm-v1.zip"))
    assert (zoo_model.algo, zoo_model.env_id, zoo_model.env_kwargs) == ("sac", ORV, RESIDUAL_5MS)
    assert parse_policy(str(zoo_run)).model_path == str(zoo_run / "best_model.zip")  # like ours: best first
    rows = {}
    for name, policy in (("zoo", zoo_run / "orv_gym-ORVArm-v1.zip"), ("ours", ours)):
        out = tmp_path / f"eval_{name}"
        code = evaluate.main(["--policies", str(policy), "--valves", "orv", "--grid", "reference", "--out",
                              str(out), "--workers", "1", "--no-progress"])
        assert code == 0
        lines = (out / "results.csv").read_text().splitlines()
        header = lines[0].split(",")
        learned = [dict(zip(header, line.split(","))) for line in lines[1:] if not line.startswith("baseline")]
        rows[name] = learned[0]
    assert rows["zoo"]["iae"] == rows["ours"]["iae"] and rows["zoo"]["efficiency"] == rows["ours"]["efficiency"]


def test_a_zoo_folder_with_vecnormalize_and_cli_env_kwargs_is_read(tmp_path):
    run = tmp_path / "logs" / "ppo" / "orv_gym-MVSArm-v1_3"
    params = run / "orv_gym-MVSArm-v1"
    params.mkdir(parents=True)
    (params / "args.yml").write_text(yaml.dump({"algo": "ppo", "env": MVS, "env_kwargs": {"agent_dt": 0.002}}))
    (params / "config.yml").write_text("!!python/object/apply:collections.OrderedDict\n- - - n_timesteps\n"
                                       "    - 1000\n  - - train_freq\n    - !!python/tuple [1, step]\n")
    (params / "vecnormalize.pkl").write_bytes(b"x")
    with pytest.raises(EvaluationError, match="neither best_model.zip nor orv_gym-MVSArm-v1.zip"):
        parse_policy(str(run))
    (run / "orv_gym-MVSArm-v1.zip").write_bytes(b"x")
    spec = parse_policy(str(run))
    assert (spec.algo, spec.env_id, spec.env_kwargs) == ("ppo", MVS, {"agent_dt": 0.002})
    assert spec.vecnormalize_path == str(params / "vecnormalize.pkl") and spec.label == "orv_gym-MVSArm-v1_3"


# ---------------------------------------------------------------------------- 3. the model carries its env settings


def test_the_action_space_carries_the_settings_and_compares_by_them():
    residual = gym.make(ORV, action_mode="residual", agent_dt=0.005, kth=0.9, controller="study").action_space
    assert settings_of(residual) == {**RESIDUAL_5MS, "kth": 0.9, "controller": "study"}
    assert settings_of(gym.make(ORV).action_space) == {"action_mode": "direct", "agent_dt": 0.001}
    direct = gym.make(ORV, agent_dt=0.005).action_space
    assert residual.shape == direct.shape and residual != direct
    assert residual == gym.make(ORV, action_mode="residual", agent_dt=0.005).action_space  # kth, law: not compared
    assert pickle.loads(pickle.dumps(residual)) == residual
    plain = gym.spaces.Box(-1.0, 1.0, residual.shape, np.float32)  # a model saved before: compared as a Box
    assert plain == residual and residual == plain
    assert "action_mode='residual'" in repr(residual)
    assert mismatch({"agent_dt": 0.005}, {"agent_dt": 0.001}) == "agent_dt 0.005 (trained) != 0.001 (env)"
    assert isinstance(gym.make_vec(ORV, num_envs=2).single_action_space, ArmActionSpace)


def test_sb3_load_into_an_env_with_other_settings_is_refused(tmp_path):
    from stable_baselines3 import SAC

    env = gym.make(ORV, **RESIDUAL_5MS)
    SAC("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, buffer_size=10, device="cpu").save(tmp_path / "m.zip")
    SAC.load(tmp_path / "m.zip", env=gym.make(ORV, **RESIDUAL_5MS), device="cpu")
    for other in ({"action_mode": "direct", "agent_dt": 0.005}, {**RESIDUAL_5MS, "agent_dt": 0.001}):
        with pytest.raises(ValueError, match="Action spaces do not match"):
            SAC.load(tmp_path / "m.zip", env=gym.make(ORV, **other), device="cpu")
    # the baseline's kth / law are carried (checked by orv_gym's loaders) but let vector envs mix baselines
    SAC.load(tmp_path / "m.zip", env=gym.make(ORV, **RESIDUAL_5MS, kth=0.8), device="cpu")
    venv = gym.vector.SyncVectorEnv([lambda: gym.make(ORV, action_mode="residual"),
                                     lambda: gym.make(ORV, action_mode="residual", kth=0.8, controller="study")])
    venv.close()
    with pytest.raises(RuntimeError, match="action space"):
        gym.vector.SyncVectorEnv([lambda: gym.make(ORV, action_mode="residual"), lambda: gym.make(ORV)])


def test_evaluate_refuses_a_run_whose_model_does_not_match_its_config(tmp_path):
    from stable_baselines3 import SAC

    run = tmp_path / "run"
    run.mkdir()
    env = gym.make(ORV, **RESIDUAL_5MS)
    SAC("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, buffer_size=10, device="cpu").save(run / "model.zip")
    from orv_gym.evaluation.conditions import Condition

    for env_kwargs, bad in (({"agent_dt": 0.005}, "action_mode 'residual' (trained) != 'direct' (env)"),
                            ({**RESIDUAL_5MS, "kth": 0.8}, "kth 1.0 (trained) != 0.8 (env)"),
                            ({**RESIDUAL_5MS, "controller": "study"}, "controller 'corrected' (trained) != 'study'")):
        (run / "config.json").write_text(json.dumps({"algo": "sac", "env_id": ORV, "env_kwargs": env_kwargs}))
        with pytest.raises(EvaluationError) as info:
            check_policy(parse_policy(str(run)), ["orv"], [Condition(20.0, 2.2, 0.5)])
        message = str(info.value)
        assert "\n" not in message and bad in message


def test_baseline_policy_refuses_an_env_it_was_not_built_for():
    policy = BaselinePolicy.from_env(gym.make(MVS))
    policy.check_env(gym.make(MVS))
    assert policy.env_settings == {"action_mode": "direct", "agent_dt": 0.001}
    for kwargs, bad in (({"agent_dt": 0.005}, "agent_dt 0.001 (trained) != 0.005 (env)"),
                        ({"action_mode": "residual"}, "action_mode 'direct'"),
                        ({"units": 3}, "units 2")):
        with pytest.raises(ValueError, match="BaselinePolicy was built for another env") as info:
            policy.check_env(gym.make(MVS, **kwargs))
        assert bad in str(info.value) and "\n" not in str(info.value)


def test_rl_zoo_record_video_refuses_the_default_env_for_a_residual_run(zoo_run):
    code = ("import orv_gym, runpy, sys; sys.argv[0] = 'record_video'; "
            "runpy.run_module('rl_zoo3.record_video', run_name='__main__')")
    proc = subprocess.run([sys.executable, "-c", code, "--algo", "sac", "--env", ORV, "-f",
                           str(zoo_run.parents[1]), "--exp-id", "1", "-n", "10", "-o", str(zoo_run / "video")],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0
    assert "Action spaces do not match" in proc.stderr and "action_mode='direct'" in proc.stderr


def test_rl_zoo_enjoy_runs_a_zoo_run_in_its_env_kwargs(zoo_run):
    proc = subprocess.run([sys.executable, "-m", "rl_zoo3.enjoy", "--algo", "sac", "--env", ORV, "--gym-packages",
                           "orv_gym", "-f", str(zoo_run.parents[1]), "--exp-id", "1", "-n", "150", "--no-render"],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Mean episode length: 100.00" in proc.stdout  # 0.5 s at the run's 5 ms agent period


# ---------------------------------------------------------------------------- 4. gym.make_vec


def test_make_vec_batched_takes_env_kwargs_and_autoreset_mode_as_plain_kwargs():
    from gymnasium.vector import AutoresetMode

    from orv_gym.envs.vector import ORVArmVectorEnv

    venv = gym.make_vec(ORV, num_envs=3, action_mode="residual", agent_dt=0.005, autoreset_mode="SameStep")
    assert isinstance(venv, ORVArmVectorEnv) and venv.num_envs == 3
    assert venv.autoreset_mode == AutoresetMode.SAME_STEP and venv.envs[0].agent_dt == 0.005
    venv.close()
    with pytest.raises(gym.error.Error, match="vector_kwargs"):
        gym.make_vec(ORV, num_envs=2, vector_kwargs={"autoreset_mode": "SameStep"})
    with pytest.raises(gym.error.Error, match="wrappers"):
        gym.make_vec(ORV, num_envs=2, wrappers=[gym.wrappers.ClipAction])


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_sync_and_async_take_vector_kwargs_and_wrappers(mode):
    from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv

    venv = gym.make_vec(ORV, num_envs=2, vectorization_mode=mode, wrappers=[gym.wrappers.ClipAction],
                        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP}, action_mode="residual")
    try:
        assert isinstance(venv, SyncVectorEnv if mode == "sync" else AsyncVectorEnv)
        assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
        obs, _ = venv.reset(seed=0)
        obs, reward, *_ = venv.step(np.full((2, 1), 5.0, dtype=np.float32))  # clipped by the wrapper
        assert obs.shape[0] == 2 and np.all(np.isfinite(reward))
        if mode == "sync":
            assert isinstance(venv.envs[0], gym.wrappers.ClipAction)
    finally:
        venv.close()


def test_env_docstring_and_docs_state_the_make_vec_calls():
    doc = orv_gym.envs.ORVArmEnv.__doc__
    page = (REPO / "docs" / "environments.md").read_text()
    for text in (doc, page):
        assert 'vectorization_mode="sync"' in text and "autoreset_mode=" in text and "vector_kwargs" in text


# ---------------------------------------------------------------------------- 5. video a person can watch


def test_render_fps_is_the_playback_rate_and_is_documented():
    from orv_gym.envs.base import DEFAULT_RENDER_FPS

    assert gym.make(ORV).metadata["render_fps"] == DEFAULT_RENDER_FPS == 50
    assert gym.make(ORV, agent_dt=0.005, render_fps=200).metadata["render_fps"] == 200  # real time at 5 ms
    with pytest.raises(ValueError, match="render_fps must be a finite number > 0.*got 0"):
        gym.make(ORV, render_fps=0)
    env = gym.make(ORV, agent_dt=0.005, render_mode="rgb_array")
    env.reset(seed=0)
    frames = [env.render()]
    done = False
    while not done:
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        frames.append(env.render())
        done = terminated or truncated
    assert len(frames) == 101 and frames[0].shape == (400, 600, 3)  # 0.5 s: 2.0 s of video at 50 fps
    assert "render_fps" in orv_gym.envs.ORVArmEnv.__doc__
    assert "render_fps" in (REPO / "docs" / "environments.md").read_text()


# ---------------------------------------------------------------------------- 6. packaging


def test_the_wheel_installs_only_the_orv_gym_import_name():
    from setuptools import find_packages

    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    packages = find_packages(where=str(REPO), include=config["packages"]["find"]["include"])
    assert "orv_gym" in packages and {p.split(".")[0] for p in packages} == {"orv_gym"}
    assert config["package-data"]["orv_gym"] == ["hyperparams/*.yml"]


def test_agents_imports_keep_working_from_a_checkout():
    proc = subprocess.run([sys.executable, "-c", "from agents.baseline import BaselinePolicy; "
                           "import orv_gym.baseline_policy as b; assert BaselinePolicy is b.BaselinePolicy"],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


# ---------------------------------------------------------------------------- 7. torch threads


def test_train_uses_one_torch_thread_unless_told(tmp_path):
    import torch

    before = torch.get_num_threads()
    hp = tmp_path / "ppo.yml"
    hp.write_text("default: {n_steps: 16, batch_size: 16, n_epochs: 1, policy_kwargs: {net_arch: [8]}}\n")
    try:
        for flag, expected in (([], 1), (["--torch-threads", "2"], 2)):
            torch.set_num_threads(3)
            code = train.main(["--algo", "ppo", "--timesteps", "16", "--hyperparams", str(hp), "--eval-freq", "0",
                               "--save-freq", "0", "--out", str(tmp_path / f"run{expected}"), "--no-progress", *flag])
            assert code == 0 and torch.get_num_threads() == expected
    finally:
        torch.set_num_threads(before)


# ---------------------------------------------------------------------------- 8. first use


def test_the_compile_note_is_printed_once_and_only_for_a_cold_cache(tmp_path, monkeypatch, capsys):
    from orv_gym import _compile_note
    from orv_gym.integrate.fast import METHODS
    from orv_gym.versions import LATEST_VERSION, VERSIONS

    env = gym.make(ORV)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    default = METHODS.index(VERSIONS[LATEST_VERSION].solver_method)
    assert not _compile_note.cache_is_cold(default)  # this process has compiled / loaded the kernel
    monkeypatch.setattr(_compile_note, "_state", {"done": False})
    monkeypatch.setattr(_compile_note, "cache_is_cold", lambda method=0: True)
    assert _compile_note.note_if_cold() and not _compile_note.note_if_cold()
    err = capsys.readouterr().err
    assert err.count("compiling the simulation with numba") == 1 and err.count("\n") == 1
    probe = "from orv_gym._compile_note import cache_is_cold; print(cache_is_cold())"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}  # an empty cache: cold, without compiling anything
    out = subprocess.run([sys.executable, "-c", probe], cwd=REPO, env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.stdout.strip() == "True", out.stderr


# ---------------------------------------------------------------------------- 9. --study paper writes to --out


def test_study_output_goes_to_out_unless_update_docs(tmp_path, monkeypatch):
    seen = {}

    def fake_write_study(rows, trajectories, bench, folder, *args, **kwargs):
        seen["folder"] = folder
        return []

    monkeypatch.setattr(evaluate.evaluation, "write_study", fake_write_study)
    monkeypatch.setattr(evaluate.evaluation, "run_jobs", lambda jobs, **kw: ([], [None]))
    monkeypatch.chdir(tmp_path)
    args = ["--study", "paper", "--dtheta", "20", "--mass", "2.2", "--workers", "1", "--no-progress", "--out", "o"]
    assert evaluate.main(args) == 0 and seen["folder"] == Path("o")
    assert evaluate.main(args + ["--update-docs"]) == 0 and seen["folder"] == Path("docs")
    with pytest.raises(SystemExit):
        evaluate.main(["--update-docs", "--out", "o"])


def test_record_video_writes_a_video_at_render_fps(tmp_path):
    pytest.importorskip("moviepy")  # installed with the test extra (rl_zoo3 -> moviepy)
    from moviepy import VideoFileClip

    env = gym.wrappers.RecordVideo(gym.make(ORV, agent_dt=0.005, render_mode="rgb_array"), str(tmp_path),
                                   episode_trigger=lambda episode: True, disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        *_, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        done = terminated or truncated
    env.close()
    (video,) = tmp_path.glob("*.mp4")
    clip = VideoFileClip(str(video))
    try:
        assert clip.fps == 50 and clip.duration == pytest.approx(101 / 50, abs=0.05)  # 0.5 s at 0.25 x real time
    finally:
        clip.close()


# ---------------------------------------------------------------------------- 10. one fixed info (TorchRL, vector envs)

# every fault at once, each drawn from a range; with randomization and sensor noise
ALL_FAULTS = {
    "muscle": {"unit": 2, "kind": "leak", "size": 0.1, "onset_s": (0.05, 0.3)},
    "payload": {"factor": (0.8, 1.2), "time_s": (0.1, 0.4)},
    "sensor_bias": {"angle_rad": (-0.005, 0.005), "pressure_pa": (0.0, 5e3)},
    "supply_droop": (0.85, 0.95),
    "valve": {"flow_factor": (0.5, 1.0), "hysteresis_factor": (1.0, 2.0)},
}
DISTURBED = {"faults": ALL_FAULTS, "randomize": RANDOMIZE, "obs_noise": NOISE}
CONFIGS = {"plain": {}, "disturbed": DISTURBED, "burst_skip": {"faults": "burst_unit1"}}


def _episode_part(info, i=None):
    return {key: info[key] if i is None else info[key][i] for key in EPISODE_KEYS}


@pytest.mark.parametrize("config", sorted(CONFIGS))
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("env_id", [ORV, MVS])
def test_info_has_the_same_keys_and_types_at_reset_and_every_step(env_id, mode, config):
    """Two episodes (random actions, some end in a failure): the documented layout at every call, the
    episode entries fixed all episode, neutral without disturbances, drawn with them."""
    env = gym.make(env_id, action_mode=mode, agent_dt=0.005, **CONFIGS[config])
    n_spools = 1 if env_id == ORV else 2
    rng = np.random.default_rng(5)
    for seed in (3, None):
        _, info = env.reset(seed=seed)
        assert_info_layout(info, 2, n_spools, where="reset")
        episode = _episode_part(info)
        assert info["status_code"] == 0 and info["time_s"] == 0.0
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            assert_info_layout(info, 2, n_spools, where=f"step at {info['time_s']}")
            assert_same(_episode_part(info), episode)
            assert (info["status_code"] != 0) == terminated and status_name(info["status_code"]) in STATUS_NAMES
            done = terminated or truncated
        if config == "plain":
            assert all(info[key] == 1.0 for key in RANDOMIZATION_KEYS)
            assert all(info[key] == neutral for key, neutral in FAULT_NEUTRAL.items())
        elif config == "disturbed":
            assert all(info[key] != 1.0 for key in RANDOMIZATION_KEYS)  # drawn from ranges around 1
            drawn = [key for key, neutral in FAULT_NEUTRAL.items() if info[key] != neutral]
            assert set(drawn) == set(FAULT_NEUTRAL) - {"fault_muscle_skip"}, drawn
        else:
            assert (info["fault_muscle_unit"], MUSCLE_FAULT_KINDS[info["fault_muscle_kind"]]) == (1, "burst")
            assert info["fault_muscle_skip"] == (env_id == MVS)  # the ORV cannot skip
    env.close()


@pytest.mark.parametrize("autoreset", ["NextStep", "SameStep"])
@pytest.mark.parametrize("env_id", [ORV, MVS])
def test_batched_info_has_the_same_keys_and_types_at_reset_and_every_step(env_id, autoreset):
    """The batched env: Gymnasium's batch arrays (n rows, every _key mask set) across autoresets;
    its SB3 adapter's per-env infos keep the single env's layout."""
    from orv_gym.envs.sb3 import BatchedVecEnv

    n, n_spools = 3, 1 if env_id == ORV else 2
    venv = gym.make_vec(env_id, num_envs=n, autoreset_mode=autoreset, action_mode="residual", agent_dt=0.005,
                        **DISTURBED)
    _, infos = venv.reset(seed=0)
    assert_info_layout(infos, 2, n_spools, batch=n, where="reset")
    assert infos["priming"].dtype == np.bool_ and infos["fault_muscle_skip"].dtype == np.bool_  # not object arrays
    rng = np.random.default_rng(0)
    finals = 0
    for k in range(230):  # past two episode ends
        actions = rng.uniform(-0.5, 0.5, venv.action_space.shape).astype(np.float32)
        _, _, terminated, truncated, infos = venv.step(actions)
        assert_info_layout(infos, 2, n_spools, batch=n, where=f"step {k}")
        if "final_info" in infos:
            final = infos["final_info"]
            finals += int(final["_time_s"].sum())
            ended = terminated | truncated
            assert np.array_equal(final["_time_s"], ended)
            assert {key: dtype for key, (dtype, _) in info_layout(final).items()} == {
                key: dtype for key, (dtype, _) in INFO_SPEC.items()}  # typed arrays, also for the bools
    assert finals >= n if autoreset == "SameStep" else finals == 0
    venv.close()
    sb3 = BatchedVecEnv(env_id, n, {"action_mode": "residual", "agent_dt": 0.005, **DISTURBED})
    sb3.reset()
    for info in sb3.reset_infos:
        assert_info_layout(info, 2, n_spools, where="sb3 reset")
    for _ in range(101):
        _, _, dones, step_infos = sb3.step(np.zeros((n, *sb3.action_space.shape), np.float32))
        for info in step_infos:
            info = {key: value for key, value in info.items() if key not in ("terminal_observation",
                                                                             "TimeLimit.truncated")}
            assert_info_layout(info, 2, n_spools, where="sb3 step")
    sb3.close()


def test_info_tables_and_docs_name_every_key():
    from orv_gym.envs import INFO_KEYS

    assert tuple(INFO_SPEC) == INFO_KEYS
    assert STATUS_NAMES == ("ok", "muscle_strain_out_of_range", "non_finite_state")
    doc = orv_gym.envs.ORVArmEnv.__doc__
    for key in INFO_KEYS:
        assert f"`{key}`" in doc, key
    for name in STATUS_NAMES + MUSCLE_FAULT_KINDS[1:]:
        assert name in doc, name
