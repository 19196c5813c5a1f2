"""The compiled step's numbers are those recorded before the solver refactors of issue 28, bit for bit.

Seeded roll-outs of the ``-v1`` and ``-v0`` envs (both valves; direct,
residual and threshold modes under uniform random actions; sensor noise, a
leak, a payload step, a degraded valve, the gallery and G761 presets) and
``simulate_arm`` with both loops on both versions' plants are compared with
``np.array_equal`` against ``tests/data/step_numerics.npz``, recorded on the
code before the compile-time and structure changes (known_spool retired,
literal-free calls, loops inlined into one compiled layer, threaded batch).

Bit-identity holds for one CPU and one numba / numpy build: the file records
numba's code-generation key (target, CPU name, features) and the versions, and
the comparison is skipped where they differ (the cross-CPU bounds of
benchmarks/results/reproducibility.json, checked by tests/test_shipped_models.py,
apply there). ``python tests/test_step_numerics.py --record`` rewrites the file
(only when a change of the numbers is intended, which must bump the env version).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import orv_gym  # noqa: F401  (registers the envs)

REFERENCE = Path(__file__).parent / "data" / "step_numerics.npz"
STEPS = 40
SEED = 7
CASES = [(version, valve, mode, {}) for version in ("v1", "v0") for valve in ("ORV", "MVS")
         for mode in ("direct", "residual", "threshold")] + [
    ("v1", "ORV", "direct", {"obs_noise": {"angle_rad": 1e-3, "pressure_pa": 2e4}}),
    ("v1", "MVS", "residual", {"faults": "leak_unit2"}),
    ("v1", "ORV", "direct", {"faults": "payload_step"}),
    ("v1", "MVS", "direct", {"faults": "degraded_valve"}),
    ("v1", "ORV", "residual", {"preset_name": "gallery"}),
    ("v1", "MVS", "direct", {"preset_name": "g761"}),
]


def _key(version, valve, mode, extra) -> str:
    return f"{version}_{valve}_{mode}" + ("_" + "_".join(extra) if extra else "")


def _rollout(version, valve, mode, extra) -> dict[str, np.ndarray]:
    """Observations, rewards and the info's physical signals of ``STEPS`` seeded random steps."""
    env = gym.make(f"orv_gym/{valve}Arm-{version}", action_mode=mode, **extra)
    obs, _ = env.reset(seed=SEED)
    rng = np.random.default_rng(SEED)
    observations, rewards, signals = [obs], [], []
    for _ in range(STEPS):
        action = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        signals.append(np.concatenate([
            [info["angle_rad"], info["rate_rad_s"], info["supply_pressure_pa"], info["step_iae_rad_s"],
             info["energy_in_j"], info["work_j"], info["control_steps"]],
            info["muscle_pressures_pa"], info["spool_m"], info["valve_command_v"]]))
        if terminated or truncated:
            obs, _ = env.reset(seed=SEED + 1)
            observations.append(obs)
    env.close()
    return {"obs": np.array(observations), "rew": np.array(rewards), "angle": np.array(signals)}


def _simulations() -> dict[str, np.ndarray]:
    """``simulate_arm`` on both versions' plants, both valves, both loops: angle and full state trajectories."""
    from orv_gym.params import SolverParams, preset
    from orv_gym.simulation import ArmTask, simulate_arm
    from orv_gym.versions import VERSIONS

    out = {}
    task = ArmTask(rise_deg=40.0, period_s=0.3, hold_s=0.1)
    for version in ("v1", "v0"):
        info = VERSIONS[version]
        for valve in ("orv", "mvs"):
            params = dataclasses.replace(preset(info.preset_name), valve_type=valve)
            for method in ("exact_spool", "ros2"):
                run = simulate_arm(params, task, controller=info.controller,
                                   solver_params=SolverParams(method=method, substeps=info.solver_substeps))
                out[f"sim_{version}_{valve}_{method}_angle"] = run.trajectory.angle
                out[f"sim_{version}_{valve}_{method}_states"] = run.trajectory.states[::20]  # every 20 ms
    return out


def _machine() -> str:
    import numba
    from numba.core.registry import cpu_target

    return json.dumps({"codegen": list(cpu_target.target_context.codegen().magic_tuple()),
                       "numba": numba.__version__, "numpy": np.__version__})


def record() -> None:
    arrays: dict[str, np.ndarray] = {}
    for case in CASES:
        for name, value in _rollout(*case).items():
            arrays[f"{_key(*case)}_{name}"] = value
    arrays.update(_simulations())
    REFERENCE.parent.mkdir(exist_ok=True)
    np.savez_compressed(REFERENCE, machine=np.array(_machine()), **arrays)


@pytest.fixture(scope="module")
def reference():
    data = np.load(REFERENCE)
    if str(data["machine"]) != _machine():
        pytest.skip("recorded with another CPU or numba/numpy build: bit-identity is not expected there")
    return data


@pytest.mark.parametrize("case", CASES, ids=[_key(*c) for c in CASES])
def test_env_rollouts_are_bit_identical_to_the_recorded_ones(reference, case):
    for name, value in _rollout(*case).items():
        recorded = reference[f"{_key(*case)}_{name}"]
        assert value.shape == recorded.shape and np.array_equal(value, recorded), (_key(*case), name)


def test_simulate_arm_runs_are_bit_identical_to_the_recorded_ones(reference):
    for name, value in _simulations().items():
        assert np.array_equal(value, reference[name]), name


def test_compiled_views_called_from_python_are_views_of_their_array():
    """The step's view-returning helpers keep numba's reference counting (orv_gym/compiled.py): from Python
    too they return views into the array they were given, not copies of the wrong part of it."""
    from orv_gym.integrate.rosenbrock import stage_views
    from orv_gym.model import layout as L

    ws = np.arange(200.0)
    n = 10
    views = stage_views(ws, n)
    starts = [0, n, 2 * n, 3 * n, 4 * n, 5 * n, 5 * n + L.N_QUAD]
    sizes = [n] * 5 + [L.N_QUAD] * 2
    for view, start, size in zip(views, starts, sizes, strict=True):
        assert np.shares_memory(view, ws) and np.array_equal(view, ws[start:start + size])
    views[1][0] = -1.0
    assert ws[n] == -1.0


if __name__ == "__main__" and "--record" in sys.argv:
    record()
