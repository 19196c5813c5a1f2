"""TorchRL reads the envs' info: ``GymEnv`` (one env and ``num_envs``), ``GymWrapper`` of the batched env.

Every info entry must reach the tensordict with its documented dtype and
shape and the plain Gymnasium env's value, at reset (the rollout's root
entries of step 0) and after every step (``("next", key)``). The envs run a
fixed task with a fixed fault and no noise, so nothing is drawn and TorchRL's
own resets (unseeded) give the episodes the plain envs replay. Skipped when
torchrl is not installed (it is in the ``test`` extra).
"""

from __future__ import annotations

import multiprocessing

# importing torchrl sets the start method of the whole session to spawn (unless one is set): fix it to the
# platform's default first, so the other modules' process pools and async vector envs start as they always do
multiprocessing.get_start_method()

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from helpers import IDS, INFO_SPEC, MVS, ORV  # noqa: E402

import orv_gym  # noqa: E402, F401  (registers the ids)

torch = pytest.importorskip("torch")
torchrl_envs = pytest.importorskip("torchrl.envs")

# a fixed task and fixed-valued faults: nothing is drawn from np_random; agent_dt 5 ms: 100 steps an episode
KWARGS = {"dtheta_deg": 30.0, "mass_kg": 1.8, "faults": "leak_unit2", "agent_dt": 0.005}
STEPS = 20
N_SPOOLS = {ORV: 1, MVS: 2}
TORCH_DTYPES = {np.dtype(np.float64): torch.float64, np.dtype(np.int64): torch.int64, np.dtype(np.bool_): torch.bool}


def scripted(actions: np.ndarray):
    """A TorchRL policy that plays ``actions`` (one row per call) in order."""
    rows = iter(torch.as_tensor(actions))

    def policy(td):
        return td.set("action", next(rows))

    return policy


def plain_rollout(env_id: str, n_envs: int | None, actions: np.ndarray, **kwargs):
    """The same actions through plain ``gym.make`` envs, each reset at its episode's end (as TorchRL does).

    Returns, per step, the envs' infos at its start (the reset's or the last step's) and after it.
    """
    envs = [gym.make(env_id, **kwargs) for _ in range(n_envs or 1)]
    current = [env.reset(seed=0)[1] for env in envs]
    before, after = [], []
    for row in actions:
        before.append(current)
        stepped, following = [], []
        for env, a in zip(envs, row[None] if n_envs is None else row):
            _, _, terminated, truncated, info = env.step(a)
            stepped.append(info)
            following.append(env.reset()[1] if terminated or truncated else info)
        after.append(stepped)
        current = following
    for env in envs:
        env.close()
    return before, after


def assert_info_entries(td, expected: list[dict], n_spools: int, batched: bool, where: str) -> None:
    """Every documented info key of ``td`` has its dtype, its shape and the plain envs' values."""
    for key, (dtype, shape) in INFO_SPEC.items():
        assert key in td.keys(), (where, key)
        value = td.get(key)
        sizes = {"n": 2, "ns": n_spools}
        want_shape = ((len(expected),) if batched else ()) + tuple(sizes[d] for d in shape)
        assert value.dtype == TORCH_DTYPES[dtype] and tuple(value.shape) == want_shape, (where, key, value)
        plain = np.stack([np.asarray(info[key]) for info in expected]) if batched else np.asarray(expected[0][key])
        assert torch.equal(value, torch.as_tensor(plain)), (where, key, value, plain)


@pytest.mark.parametrize("env_id", IDS)
def test_gym_env_auto_registers_every_info_entry(env_id):
    env = torchrl_envs.GymEnv(env_id, **KWARGS).auto_register_info_dict()
    torchrl_envs.check_env_specs(env)
    actions = np.random.default_rng(1).uniform(-0.3, 0.3, (STEPS, *env.action_spec.shape)).astype(np.float32)
    td = env.rollout(STEPS, policy=scripted(actions))
    assert td.batch_size == (STEPS,)
    before, after = plain_rollout(env_id, None, actions, **KWARGS)
    for k in range(STEPS):
        assert_info_entries(td[k], before[k], N_SPOOLS[env_id], False, f"reset/step {k}")
        assert_info_entries(td[k]["next"], after[k], N_SPOOLS[env_id], False, f"step {k}")
    assert td["time_s"][0] == 0.0 and torch.all(td["next", "status_code"] == 0)
    assert torch.all(td["next", "fault_muscle_unit"] == 2)  # leak_unit2, the same all episode
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_gym_env_with_num_envs_reads_every_info_entry(env_id):
    """``num_envs``: Gymnasium's AsyncVectorEnv, to which TorchRL gives its own final-observation reader."""
    n = 4
    env = torchrl_envs.GymEnv(env_id, num_envs=n, **KWARGS)
    try:
        with pytest.raises(RuntimeError, match="already has an info-dict reader"):
            env.auto_register_info_dict()  # so the docs (environments page) say set_info_dict_reader() for this one
        env.set_info_dict_reader()
        torchrl_envs.check_env_specs(env)
        actions = np.random.default_rng(2).uniform(-0.3, 0.3, (STEPS, n, *env.action_spec.shape[1:]))
        td = env.rollout(STEPS, policy=scripted(actions.astype(np.float32)))
        assert td.batch_size == (n, STEPS)
        before, after = plain_rollout(env_id, n, actions.astype(np.float32), **KWARGS)
        for k in range(STEPS):
            assert_info_entries(td[:, k], before[k], N_SPOOLS[env_id], True, f"reset/step {k}")
            assert_info_entries(td[:, k]["next"], after[k], N_SPOOLS[env_id], True, f"step {k}")
    finally:
        env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_gym_wrapper_of_the_batched_env_reads_every_info_entry_across_resets(env_id):
    """The batched env (``gym.make_vec``, one process) with autoreset disabled, as TorchRL prefers it."""
    n, steps = 3, 130  # past the end of the first 100-step episodes: TorchRL resets the arms itself
    venv = gym.make_vec(env_id, num_envs=n, autoreset_mode="Disabled", **KWARGS)
    env = torchrl_envs.GymWrapper(venv).auto_register_info_dict()
    actions = np.random.default_rng(3).uniform(-0.3, 0.3, (steps, n, *env.action_spec.shape[1:])).astype(np.float32)
    td = env.rollout(steps, policy=scripted(actions), break_when_any_done=False)
    assert td.batch_size == (n, steps) and td["next", "done"].sum() == n
    before, after = plain_rollout(env_id, n, actions, **KWARGS)
    for k in range(steps):
        assert_info_entries(td[:, k], before[k], N_SPOOLS[env_id], True, f"reset/step {k}")
        assert_info_entries(td[:, k]["next"], after[k], N_SPOOLS[env_id], True, f"step {k}")
    assert torch.all(td["time_s"][:, 100] == 0.0)  # the new episode's reset info
    env.close()


@pytest.mark.slow
def test_num_envs_under_spawn_with_the_module_prefixed_id():
    """The docs' advice (environments page, TorchRL) where the main module cannot be re-imported (``python -c``,
    a notebook): the ``orv_gym:`` prefix makes each spawned process import orv_gym (TorchRL's own start method,
    ~15 s)."""
    import subprocess
    import sys

    script = (
        "import orv_gym\n"
        "from torchrl.envs import GymEnv\n"
        "env = GymEnv('orv_gym:orv_gym/MVSArm-v1', num_envs=2)\n"
        "env.set_info_dict_reader()\n"
        "td = env.rollout(5)\n"
        "assert td['next', 'status_code'].shape == (2, 5), td\n"
        "assert td['next', 'muscle_pressures_pa'].shape == (2, 5, 2), td\n"
        "env.close()\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
