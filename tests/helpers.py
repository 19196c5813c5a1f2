"""Shared test helpers: env ids and settings, bit-identity and finiteness checks, model geometry.

Imported by the test modules (``from helpers import ...``; pytest puts this
folder on ``sys.path``). Fixtures, if any, go to ``conftest.py``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from orv_gym import ENV_IDS
from orv_gym.model.muscle import active_area, volume
from orv_gym.params import SystemParams

ORV = ENV_IDS["orv"]
MVS = ENV_IDS["mvs"]
IDS = (ORV, MVS)
VALVE = {env_id: valve for valve, env_id in ENV_IDS.items()}  # env id -> valve
MODES = ("direct", "residual", "threshold")
NOISE = {"angle_rad": 2.0e-3, "pressure_pa": 5.0e3}
# the documented info (orv_gym/envs/_docs.py, "Info"): key -> dtype and shape (n = units, ns = spools), in order
_F64, _I64, _BOOL = np.dtype(np.float64), np.dtype(np.int64), np.dtype(np.bool_)
INFO_SPEC = {
    "time_s": (_F64, ()), "angle_rad": (_F64, ()), "rate_rad_s": (_F64, ()), "reference_rad": (_F64, ()),
    "error_rad": (_F64, ()), "supply_pressure_pa": (_F64, ()), "muscle_pressures_pa": (_F64, ("n",)),
    "spool_m": (_F64, ("ns",)), "valve_command_v": (_F64, ("ns",)), "recruitment_state": (_I64, ()),
    "priming": (_BOOL, ()), "kth": (_F64, ()), "step_iae_rad_s": (_F64, ()), "work_j": (_F64, ()),
    "energy_in_j": (_F64, ()), "energy_supply_j": (_F64, ()), "control_steps": (_I64, ()), "status_code": (_I64, ()),
    "task_dtheta_deg": (_F64, ()), "task_mass_kg": (_F64, ()), "task_period_s": (_F64, ()), "task_hold_s": (_F64, ()),
    "randomization_tip_mass": (_F64, ()), "randomization_precharge_pressure": (_F64, ()),
    "randomization_bulk_modulus": (_F64, ()), "randomization_nominal_flow": (_F64, ()),
    "fault_muscle_unit": (_I64, ()), "fault_muscle_kind": (_I64, ()), "fault_muscle_onset_s": (_F64, ()),
    "fault_muscle_skip": (_BOOL, ()), "fault_angle_bias_rad": (_F64, ()), "fault_pressure_bias_pa": (_F64, ()),
    "fault_supply_droop": (_F64, ()), "fault_valve_flow_factor": (_F64, ()),
    "fault_valve_hysteresis_factor": (_F64, ()), "fault_payload_factor": (_F64, ()), "fault_payload_time_s": (_F64, ()),
}
INF_WHEN_NEUTRAL = {"fault_muscle_onset_s", "fault_payload_time_s"}  # no such fault: +inf (never)
RANDOMIZE = {
    "tip_mass": (0.9, 1.1),
    "precharge_pressure": (0.9, 1.1),
    "bulk_modulus": (0.8, 1.2),
    "nominal_flow": (0.9, 1.1),
}


def assert_same(a, b, where=""):
    """Bit-identical nested values (dicts, arrays, numbers, strings)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for key in a:
            assert_same(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype, where
        assert np.array_equal(a, b), where
    else:
        assert type(a) is type(b) and a == b, f"{where}: {a!r} ({type(a)}) != {b!r} ({type(b)})"


def assert_finite_info(info, where=""):
    """Every number in an env's info is finite, except the fault times that are +inf when no such fault comes."""
    for key, value in info.items():
        if isinstance(value, dict):
            assert_finite_info(value, f"{where}{key}.")
        elif isinstance(value, (bool, str, np.bool_)):
            continue
        elif key in INF_WHEN_NEUTRAL and np.all(value == np.inf):
            continue
        elif isinstance(value, np.ndarray):
            assert np.all(np.isfinite(value)), f"info[{where}{key}] = {value}"
        else:
            assert isinstance(value, (int, float, np.number)), f"info[{where}{key}] has type {type(value)}"
            assert math.isfinite(value), f"info[{where}{key}] = {value}"


def info_layout(info) -> dict[str, tuple[np.dtype, tuple[int, ...]]]:
    """key -> (dtype, shape) of an info's entries (a batched info's ``_key`` masks and final entries left out)."""
    out = {}
    for key, value in info.items():
        if key.startswith("_") or key in ("final_obs", "final_info"):
            continue
        assert isinstance(value, (np.ndarray, np.generic)), (key, type(value))  # numpy-typed, nothing else
        out[key] = (value.dtype, value.shape)
    return out


def assert_info_layout(info, n_units: int, n_spools: int, batch: int | None = None, where=""):
    """``info`` has exactly the documented keys (in order), dtypes and shapes; a batch has ``batch`` rows, all set."""
    sizes = {"n": n_units, "ns": n_spools}
    expected = {
        key: (dtype, ((batch,) if batch is not None else ()) + tuple(sizes[d] for d in shape))
        for key, (dtype, shape) in INFO_SPEC.items()
    }
    layout = info_layout(info)
    assert list(layout) == list(expected), (where, set(layout) ^ set(expected))
    for key, spec in expected.items():
        assert layout[key] == spec, (where, key, layout[key], spec)
        if batch is None:
            assert info[key].shape != () or isinstance(info[key], np.generic), (where, key)  # scalars, not 0-d arrays
        else:
            assert info[f"_{key}"].dtype == np.bool_ and info[f"_{key}"].all(), (where, key)


def bundle_volume(params: SystemParams, angle: float) -> tuple[float, float]:
    """(V(x_b), A_eff(x_b)) of one muscle at arm angle ``angle`` (x_b = x_b0 + r_p theta)."""
    mu, arm = params.muscle, params.arm
    xb = arm.bundle_offset_m + arm.lever_m * angle
    args = (mu.rest_length_m, mu.rest_radius_m, mu.a, mu.b)
    return volume(xb, *args), active_area(xb, *args)


def random_direct_episode(valve: str, seed: int, steps: int, **env_kwargs):
    """(packed plant, initial state, valve commands, the env's angles) of a direct-mode random-action episode.

    The actions are uniform on the action space (``default_rng(1000 + seed)``), the commands the ones the env
    sent its valves, so replaying them through an integrator from the initial state repeats the episode open loop.
    """
    import gymnasium as gym

    env = gym.make(ENV_IDS[valve], action_mode="direct", **env_kwargs)
    env.reset(seed=seed)
    base = env.unwrapped
    y0, packed = base._y.copy(), base._p_plant.copy()
    rng = np.random.default_rng(1000 + seed)
    commands, angles = [], []
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        commands.append(info["valve_command_v"].copy())
        angles.append(info["angle_rad"])
        if terminated or truncated:
            break
    return packed, y0, commands, np.asarray(angles)



def fake_seed_root(root: Path, seeds: list[int], model_path: Path, env_id: str = "orv_gym/ORVArm-v0",
                   env_kwargs: dict | None = None) -> None:
    """A multi-seed root (``seeds.json``, ``seed_<N>/config.json`` + ``model.zip``) holding one model per seed."""
    root.mkdir(parents=True)
    (root / "seeds.json").write_text(json.dumps({"seeds": seeds}))
    for s in seeds:
        run = root / f"seed_{s}"
        run.mkdir()
        (run / "config.json").write_text(json.dumps(
            {"algo": "ppo", "env_id": env_id,
             "env_kwargs": env_kwargs if env_kwargs is not None else {"action_mode": "threshold", "agent_dt": 0.005}}))
        (run / "model.zip").write_bytes(model_path.read_bytes())


REPRODUCIBILITY = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "reproducibility.json"


def cross_machine_rel_tolerance(group: str) -> float:
    """The stated cross-CPU bound on a relative IAE difference for ``group`` ("baseline", "learned_direct", ...).

    Measured by ``benchmarks/reproducibility.py`` (the shipped models and the baseline under emulated other
    CPUs; ``bounds`` in ``benchmarks/results/reproducibility.json``): a test comparing a run with a number
    recorded on another run or machine uses this as its tolerance, never a same-machine figure.
    """
    import json

    bounds = json.loads(REPRODUCIBILITY.read_text())["bounds"]
    return float(bounds[group]["rel_iae"])
