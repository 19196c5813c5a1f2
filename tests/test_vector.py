"""The batched environments: equal to separate envs bit for bit, the VectorEnv contract, the SB3 adapter."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from helpers import IDS, MVS, ORV, assert_same

import orv_gym  # noqa: F401
from orv_gym.envs.sb3 import BatchedVecEnv
from orv_gym.envs.vector import MuscleArmVectorEnv
from orv_gym.tasks import UNITS3_MASS_RANGE_KG

KW = {"obs_noise": {"angle_rad": 1e-4, "pressure_pa": 500.0}, "randomize": {"tip_mass": (0.9, 1.1)}}


def _separate_rollout(env_id, n, seed, actions, **kwargs):
    """N gym.make envs with Gymnasium's NEXT_STEP autoreset done by hand."""
    envs = [gym.make(env_id, **kwargs) for _ in range(n)]
    obs0 = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(envs)])
    pending = [False] * n
    out = []
    for a in actions:
        row = []
        for i, env in enumerate(envs):
            if pending[i]:
                o, info = env.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, info = env.step(a[i])
            pending[i] = te or tr
            row.append((o, r, te, tr, info))
        out.append(row)
    return obs0, out


def _matching_steps(venv, env_id, seed, actions, kwargs):
    """Step ``venv`` (reset with ``seed``) through ``actions`` beside separate envs on the same seeds; at every step
    its observations, rewards, flags and every info entry equal theirs. Yields (terminated, truncated)."""
    obs, _ = venv.reset(seed=seed)
    obs0, expected = _separate_rollout(env_id, venv.num_envs, seed, actions, **kwargs)
    assert np.array_equal(obs, obs0)
    for k, a in enumerate(actions):
        obs, rew, term, trunc, info = venv.step(a)
        for i, (o, r, te, tr, inf) in enumerate(expected[k]):
            assert np.array_equal(obs[i], o), (k, i)
            assert rew[i] == r and term[i] == te and trunc[i] == tr, (k, i)
            for key, value in inf.items():  # every info entry (a reset's where the sub-env was reset)
                assert info[f"_{key}"][i], (k, i, key)
                assert_same(info[key][i], value, f"step {k}, env {i}: {key}")
        yield term, trunc


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("mode", ["direct", "residual", "threshold"])
@pytest.mark.parametrize("units", [2, 3])
def test_batched_equals_separate_envs_bit_for_bit(env_id, mode, units):
    n, steps = 3, 230
    kwargs = {"action_mode": mode, "agent_dt": 0.005, **KW}
    if units == 3:  # a bundle of three on its task's masses, where the third muscle is recruited too
        kwargs.update(units=3, mass_kg=UNITS3_MASS_RANGE_KG)
    venv = gym.make_vec(env_id, num_envs=n, **kwargs)
    assert isinstance(venv, MuscleArmVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    rng = np.random.default_rng(1)
    actions = (0.2 * rng.uniform(-1, 1, (steps,) + venv.action_space.shape)).astype(np.float32)
    steps_seen = _matching_steps(venv, env_id, 11, actions, kwargs)
    ends = sum(int(np.count_nonzero(term | trunc)) for term, trunc in steps_seen)
    assert ends >= n  # several episodes, so autoresets were exercised


@pytest.mark.parametrize("env_id", IDS)
def test_batched_terminations_equal_separate_envs(env_id):
    """Full-vent actions on half the arms end their episodes (failure reward) while the others go on."""
    n, steps = 4, 220  # the venting arms leave the window after about 195 steps
    kwargs = {"action_mode": "direct", "dtheta_deg": 45.0, "mass_kg": 2.2}
    venv = gym.make_vec(env_id, num_envs=n, **kwargs)
    actions = np.zeros((steps, n) + venv.single_action_space.shape, np.float32)
    actions[:, ::2] = -1.0  # sub-envs 0 and 2 vent and fall out of the muscle window
    terminations = 0
    for term, _ in _matching_steps(venv, env_id, 3, actions, kwargs):
        terminations += int(term.sum())
        assert not term[1::2].any()
    assert terminations >= 2


def test_vector_api_shapes_dtypes_and_seeding():
    venv = gym.make_vec(MVS, num_envs=4)
    obs, info = venv.reset(seed=0)
    assert obs.shape == (4,) + venv.single_observation_space.shape and obs.dtype == np.float32
    assert venv.action_space.shape == (4, 2)
    assert info["task_dtheta_deg"].shape == (4,)
    obs2, rew, term, trunc, info = venv.step(np.zeros((4, 2), np.float32))
    assert rew.shape == (4,) and term.dtype == bool and trunc.dtype == bool
    assert venv.observation_space.contains(obs2)
    again, _ = venv.reset(seed=0)
    assert np.array_equal(again, obs)
    other, _ = venv.reset(seed=1)
    assert not np.array_equal(other, obs)
    # per-env seeds: sub-env i of seed s is a single env seeded s + i
    single = gym.make(MVS)
    assert np.array_equal(single.reset(seed=2)[0], venv.reset(seed=[2, 3, 4, 5])[0][0])


def test_same_step_autoreset_reports_the_final_observation():
    venv = gym.make_vec(ORV, num_envs=2, autoreset_mode=AutoresetMode.SAME_STEP,
                        action_mode="residual", agent_dt=0.005, dtheta_deg=20.0, mass_kg=2.2)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    venv.reset(seed=0)
    for _ in range(100):
        obs, rew, term, trunc, info = venv.step(np.zeros((2, 1), np.float32))
    assert trunc.all()
    assert info["_final_obs"].all()
    final = info["final_obs"]
    assert final.shape[0] == 2
    assert not np.array_equal(final[0], obs[0])  # obs is already the next episode's first


@pytest.mark.parametrize("bad,match", [
    (np.zeros((3, 1), np.float32), "shape"),
    (np.array([[np.nan], [0.0]], np.float32), "finite"),
    (np.array([[np.inf], [0.0]], np.float32), "finite"),
])
def test_bad_actions_are_rejected(bad, match):
    venv = gym.make_vec(ORV, num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        venv.step(bad)


def test_step_before_reset_and_bad_num_envs():
    venv = gym.make_vec(ORV, num_envs=2)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((2, 1), np.float32))
    with pytest.raises(ValueError, match="num_envs"):
        MuscleArmVectorEnv(0)


def test_sb3_adapter_matches_the_vector_env_and_trains():
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import VecMonitor

    kwargs = {"action_mode": "residual", "agent_dt": 0.005, "dtheta_deg": 20.0, "mass_kg": 2.2}
    adapter = BatchedVecEnv(ORV, 2, kwargs)
    adapter.seed(3)
    obs = adapter.reset()
    ref = gym.make_vec(ORV, num_envs=2, **kwargs)
    ref_obs, _ = ref.reset(seed=3)
    assert np.array_equal(obs, ref_obs)
    for _ in range(100):
        obs, rew, dones, infos = adapter.step(np.zeros((2, 1), np.float32))
    assert dones.all()
    assert infos[0]["TimeLimit.truncated"] is True
    assert infos[0]["terminal_observation"].shape == obs.shape[1:]
    model = SAC("MlpPolicy", VecMonitor(adapter), learning_starts=20, buffer_size=500, batch_size=16,
                policy_kwargs={"net_arch": [8, 8]}, seed=0)
    model.learn(60)
    assert model.num_timesteps >= 60


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("mode", ["direct", "residual"])
def test_parallel_kernel_equals_serial_bit_for_bit(env_id, mode):
    n, steps = 5, 120
    kwargs = {"action_mode": mode, "agent_dt": 0.002, **KW}
    serial = gym.make_vec(env_id, num_envs=n, parallel=False, **kwargs)
    parallel = gym.make_vec(env_id, num_envs=n, parallel=True, **kwargs)
    assert serial.parallel is False and parallel.parallel is True
    rng = np.random.default_rng(2)
    actions = rng.uniform(-1, 1, (steps,) + serial.action_space.shape).astype(np.float32)
    a, _ = serial.reset(seed=5)
    b, _ = parallel.reset(seed=5)
    assert np.array_equal(a, b)
    for k in range(steps):
        ra = serial.step(actions[k])
        rb = parallel.step(actions[k])
        for x, y in zip(ra[:4], rb[:4]):
            assert np.array_equal(x, y), k
        assert np.array_equal(ra[4]["angle_rad"], rb[4]["angle_rad"])
        assert not serial.uses_parallel and parallel.uses_parallel
    assert np.array_equal(serial._F, parallel._F)


@pytest.mark.parametrize("threads", [2, 3, 8])
def test_threaded_batch_splits_rows_into_blocks_and_equals_the_serial_kernel(monkeypatch, threads):
    """Any number of row blocks (more threads than rows too), inactive rows left alone, one compiled kernel."""
    from orv_gym.envs import kernel as K

    monkeypatch.setattr(K, "THREADS", threads)
    monkeypatch.setattr(K, "_pool", {})  # a pool of the patched size
    n = 5
    venvs = [gym.make_vec(ORV, num_envs=n, parallel=p, action_mode="direct", agent_dt=0.002) for p in (False, True)]
    for venv in venvs:
        venv.reset(seed=3)
    kernels = K.KERNELS[int(venvs[0]._C[K.C_METHOD])]
    rng = np.random.default_rng(4)
    active = np.array([True, False, True, True, False])
    for _ in range(20):
        actions = rng.uniform(-1, 1, (n,) + venvs[0].single_action_space.shape)
        outs = []
        for venv, step in zip(venvs, (kernels.step_batch, kernels.step_batch_parallel)):
            for i, env in enumerate(venv.envs):
                if active[i]:
                    venv._m[i] = env.prepare_step()
                    venv._k0[i] = env.control_instant
            step(active, venv._F, venv._C, actions, venv._obs, venv._m, venv._k0, venv._status)
            outs.append((venv._F.copy(), venv._obs.copy(), venv._status.copy()))
            for i, env in enumerate(venv.envs):
                if active[i]:
                    env.finish_step(int(venv._status[i]), venv._obs[i], want_info=False)
        for x, y in zip(*outs):
            assert np.array_equal(x, y)
    assert len(kernels.step_batch.signatures) == 1  # row blocks are C-contiguous: the same compiled kernel


def test_threaded_batch_works_in_a_forked_child():
    """A pool made before a fork has no threads in the child: the child makes its own."""
    import os

    venv = gym.make_vec(ORV, num_envs=4, parallel=True)
    venv.reset(seed=0)
    zero = np.zeros(venv.action_space.shape, np.float32)
    venv.step(zero)  # the parent's pool now exists
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: step, report, leave without running the parent's cleanup
        try:
            obs = venv.step(zero)[0]
            os.write(write, b"ok" if np.all(np.isfinite(obs)) else b"nan")
        finally:
            os._exit(0)
    os.close(write)
    _, status = os.waitpid(pid, 0)
    assert os.read(read, 16) == b"ok" and status == 0


def test_kernel_choice_by_batch_size_and_measurement():
    from orv_gym.envs.vector import PARALLEL_MIN_ENVS, PROBE_CALLS

    small = gym.make_vec("orv_gym/ORVArm-v1", num_envs=max(1, PARALLEL_MIN_ENVS - 1))
    large = gym.make_vec("orv_gym/ORVArm-v1", num_envs=PARALLEL_MIN_ENVS)
    forced = gym.make_vec("orv_gym/ORVArm-v1", num_envs=PARALLEL_MIN_ENVS, parallel=False)
    for venv in (small, large, forced):
        venv.reset(seed=0)
    used = []
    for _ in range(2 * (PROBE_CALLS + 1)):  # one untimed call of each kernel, then PROBE_CALLS timed ones each
        zero = np.zeros(large.action_space.shape, np.float32)
        r_large, r_forced = large.step(zero), forced.step(zero)
        small.step(np.zeros(small.action_space.shape, np.float32))
        used.append(large.uses_parallel)
        assert np.array_equal(r_large[0], r_forced[0])  # whichever kernel: the same results
    assert not small.uses_parallel and not forced.uses_parallel
    assert used[:-1] == [k % 2 == 1 for k in range(2 * PROBE_CALLS + 1)]  # the probe alternates


def test_sub_env_buffers_are_rows_of_the_stack():
    venv = gym.make_vec("orv_gym/MVSArm-v1", num_envs=3)
    venv.reset(seed=0)
    for i, env in enumerate(venv.envs):
        assert np.shares_memory(env.buffers.block, venv._F[i])
        assert np.shares_memory(env._y, venv._F[i]) and np.shares_memory(env._p_plant, venv._F[i])
