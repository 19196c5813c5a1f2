"""The per-condition normalized tracking reward of the training recipe (orv_gym/training/reward_scale.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import ORV

from orv_gym.training.config import TrainingError, vec_env_wrapper
from orv_gym.training.reward_scale import BaselineNormalizedTracking, IAETable, baseline_iae_table

TRAIN_KWARGS = {"action_mode": "threshold", "agent_dt": 0.005, "reward_energy": 0.003}


def table_2x2() -> IAETable:
    return IAETable(np.array([20.0, 40.0]), np.array([1.0, 2.0]), np.array([[1e-4, 1e-2], [1e-3, 1e-1]]))


def test_table_interpolates_in_log_iae_and_holds_its_ends():
    table = table_2x2()
    assert table(20, 1.0) == pytest.approx(1e-4) and table(40, 2.0) == pytest.approx(1e-1)
    assert table(30, 1.0) == pytest.approx(math.sqrt(1e-4 * 1e-3))  # halfway in log along the rise
    assert table(30, 1.5) == pytest.approx((1e-4 * 1e-2 * 1e-3 * 1e-1) ** 0.25)  # the centre: all four
    assert table(10, 0.5) == pytest.approx(1e-4) and table(99, 9.0) == pytest.approx(1e-1)  # outside: the edge
    assert table.geometric_mean == pytest.approx((1e-4 * 1e-2 * 1e-3 * 1e-1) ** 0.25)


def test_table_of_one_fixed_task_is_that_task():
    table = IAETable(np.array([30.0]), np.array([1.5]), np.array([[2e-3]]))
    assert table(30.0, 1.5) == pytest.approx(2e-3) and table(40.0, 2.0) == pytest.approx(2e-3)


def run_pair(env_id, table, actions=40, seed=3):
    """Raw and wrapped rewards of the same episodes (two identical batched envs, same seed, same actions)."""
    from stable_baselines3.common.vec_env import VecMonitor

    from orv_gym.envs.sb3 import BatchedVecEnv

    raw = VecMonitor(BatchedVecEnv(env_id, 2, TRAIN_KWARGS))
    wrapped = BaselineNormalizedTracking(VecMonitor(BatchedVecEnv(env_id, 2, TRAIN_KWARGS)), env_id=env_id,
                                         env_kwargs=TRAIN_KWARGS, table=table)
    rng = np.random.default_rng(seed)
    out = []
    for venv in (raw, wrapped):
        venv.seed(seed)
        venv.reset()
    for _ in range(actions):
        action = rng.uniform(-1, 1, (2, 1)).astype(np.float32)
        _, r_raw, _, infos = raw.step(action)
        _, r_wrapped, _, infos_w = wrapped.step(action)
        out.append((r_raw, r_wrapped, infos, infos_w))
    raw.close()
    wrapped.close()
    return wrapped, out


def test_wrapper_rescales_only_the_tracking_term_by_the_tasks_factor():
    wrapped, steps = run_pair(ORV, table_2x2(), actions=150)  # 150 steps: every env passes an episode end
    assert wrapped.tracking_weight == 100.0
    seen_done = False
    for r_raw, r_wrapped, infos, infos_w in steps:
        for i in range(2):
            assert infos[i]["step_iae_rad_s"] == infos_w[i]["step_iae_rad_s"]  # the same episode underneath
            factor = wrapped.factor(infos[i]["task_dtheta_deg"], infos[i]["task_mass_kg"])
            expected = r_raw[i] - 100.0 * infos[i]["step_iae_rad_s"] * (factor - 1.0)
            # same run, same machine: the only difference is the float32 of SB3's reward arrays (~6e-8 relative)
            assert r_wrapped[i] == pytest.approx(expected, rel=1e-5, abs=1e-9)
            seen_done |= "terminal_observation" in infos[i]
    assert seen_done


def test_factor_is_clipped_and_a_task_at_the_scale_is_unchanged():
    table = table_2x2()
    wrapped, steps = run_pair(ORV, table, actions=1)
    scale = wrapped.iae_scale
    assert wrapped.factor(20, 1.0) == pytest.approx(min(scale / 1e-4, 30.0))
    assert wrapped.factor(40, 2.0) == pytest.approx(max(scale / 1e-1, 0.1))
    flat = IAETable(table.rises_deg, table.masses_kg, np.full((2, 2), 5e-4))
    wrapped, steps = run_pair(ORV, flat, actions=5)
    for r_raw, r_wrapped, _, _ in steps:  # every task at the scale: factor 1, the env's own reward
        np.testing.assert_allclose(r_wrapped, r_raw, rtol=1e-6)


def test_bad_clip_is_refused_with_its_value():
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: gym.make(ORV, **TRAIN_KWARGS)])
    with pytest.raises(TrainingError, match=r"\(2.0, 30.0\)"):
        BaselineNormalizedTracking(venv, env_id=ORV, env_kwargs=TRAIN_KWARGS, clip=(2.0, 30.0), table=table_2x2())
    venv.close()


def test_table_of_a_fixed_task_is_the_best_baseline_over_kth():
    """One task: the table is the lowest IAE over the k_th values, each the baseline's own episode."""
    import gymnasium as gym

    kwargs = {**TRAIN_KWARGS, "dtheta_deg": 22.0, "mass_kg": 1.5}
    table = baseline_iae_table(ORV, kwargs, kths=(0.7, 1.0), points=(3, 3))
    assert table.best_iae.shape == (1, 1)
    iaes = []
    for kth in (0.7, 1.0):
        env = gym.make(ORV, **{**kwargs, "action_mode": "residual", "kth": kth})
        env.reset(seed=0)
        total, done = 0.0, False
        while not done:
            _, _, term, trunc, info = env.step(np.zeros(1, dtype=np.float32))
            total += info["step_iae_rad_s"]
            done = term or trunc
        iaes.append(total)
    assert table(22.0, 1.5) == pytest.approx(min(iaes), rel=1e-12)
    assert iaes[0] > 2 * iaes[1]  # priming needlessly on this easy rise costs accuracy: the reason for the recipe


@pytest.mark.parametrize("value, message", [
    ("numpy.ndarray", "only orv_gym and stable_baselines3"),
    ("orv_gym.training.reward_scale.NoSuchWrapper", "cannot be imported"),
    ("NoDots", "module.Class"),
    (["a.B", "c.D"], "one wrapper"),
])
def test_vec_env_wrapper_entry_errors_name_the_value(value, message):
    with pytest.raises(TrainingError, match=message):
        vec_env_wrapper(value, "ppo.yml")


def test_vec_env_wrapper_entry_reads_the_zoo_forms():
    name = "orv_gym.training.reward_scale.BaselineNormalizedTracking"
    assert vec_env_wrapper(name, "f") == (BaselineNormalizedTracking, {})
    assert vec_env_wrapper([{name: {"clip": [0.2, 10]}}], "f") == (BaselineNormalizedTracking, {"clip": [0.2, 10]})
    assert vec_env_wrapper(None, "f") is None


@pytest.mark.parametrize("vec_env, seeds", [("batched", False), ("dummy", True)])
def test_train_py_runs_the_recipe_with_its_periodic_evaluation_and_resume(tmp_path, vec_env, seeds):
    """train.py reads the Zoo key, wraps the training and evaluation envs alike (VecNormalize syncs through
    them), records it in config.json, and a resumed run rebuilds the same wrapper."""
    import json

    from orv_gym.cli import train

    hp = tmp_path / "ppo.yml"
    hp.write_text("default: {n_steps: 64, batch_size: 32, n_epochs: 1, n_envs: 2, "
                  "normalize: {norm_obs: true, norm_reward: false}, policy_kwargs: {net_arch: [8, 8]}, "
                  "env_kwargs: {action_mode: threshold, agent_dt: 0.005, dtheta_deg: 22.0, mass_kg: 1.5}, "
                  "vec_env_wrapper: orv_gym.training.reward_scale.BaselineNormalizedTracking}\n")
    out = tmp_path / "run"
    argv = ["--env", ORV, "--algo", "ppo", "--timesteps", "256", "--hyperparams", str(hp), "--vec-env", vec_env,
            "--eval-freq", "64", "--save-freq", "128", "--no-progress"]
    argv += ["--seeds", "0", "--out", str(out)] if seeds else ["--out", str(out)]
    assert train.main(argv) == 0
    run = out / "seed_0" if seeds else out
    config = json.loads((run / "config.json").read_text())
    assert config["vec_env_wrapper"] == "orv_gym.training.reward_scale.BaselineNormalizedTracking"
    assert json.loads((run / "eval" / "tracking.json").read_text())["timesteps"]
    if not seeds:
        assert train.main(["--resume", str(run), "--timesteps", "384", "--no-progress"]) == 0


def test_train_py_names_a_bad_wrapper_before_anything_is_written(tmp_path, capsys):
    from orv_gym.cli import train

    hp = tmp_path / "ppo.yml"
    hp.write_text("default: {n_steps: 64, batch_size: 32, vec_env_wrapper: os.system}\n")
    code = train.main(["--env", ORV, "--algo", "ppo", "--hyperparams", str(hp), "--out", str(tmp_path / "x"),
                       "--timesteps", "64", "--no-progress"])
    assert code == 2 and "os.system" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
