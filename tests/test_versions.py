"""Env versions (orv_gym.versions): every version stays registered, v0 keeps its dynamics exactly."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from helpers import cross_machine_rel_tolerance

import orv_gym
import orv_gym.envs
from orv_gym.params import preset
from orv_gym.versions import LATEST_VERSION, VERSIONS, env_id, parse_env_id

# The v0 reference case (20 deg, 2.2 kg, k_th = 1, corrected baseline) as the first release computed it
# (docs/reproduction.md of that release: 0.0029226 / 0.0058354 rad s), full precision from this machine.
# Compared within the measured cross-CPU bound of the baseline (benchmarks/reproducibility.py ->
# benchmarks/results/reproducibility.json, bounds["baseline"]); on one machine the runs are bit-identical.
V0_REFERENCE_IAE = {"orv": 0.00292263392411992, "mvs": 0.005835404964687128}


def _episode_iae(env) -> float:
    env.reset(seed=0)
    iae, done = 0.0, False
    while not done:
        _, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        iae += info["step_iae_rad_s"]
        done = terminated or truncated
    return iae


@pytest.mark.machine_sensitive
@pytest.mark.parametrize("valve", ["orv", "mvs"])
def test_v0_keeps_the_first_release_reference_case(valve):
    env = gym.make(env_id(valve, "v0"), action_mode="residual", dtheta_deg=20.0, mass_kg=2.2)
    assert env.unwrapped.version.name == "v0" and env.unwrapped.solver.method == "ros2"
    assert env.unwrapped.solver.substeps == 4
    assert _episode_iae(env) == pytest.approx(V0_REFERENCE_IAE[valve], rel=cross_machine_rel_tolerance("baseline"))


def test_every_version_is_registered_for_both_valves_and_the_latest_is_the_default():
    for version in VERSIONS:
        for valve in orv_gym.VALVES:
            spec = gym.spec(env_id(valve, version))
            assert spec.kwargs == {"version": version}
            assert parse_env_id(spec.id) == (valve, version)
            assert parse_env_id("orv_gym:" + spec.id) == (valve, version)
    assert orv_gym.ENV_IDS == {v: env_id(v, LATEST_VERSION) for v in orv_gym.VALVES}
    assert orv_gym.envs.ORVArmEnv().version.name == LATEST_VERSION


def test_each_version_runs_its_own_solver_unless_the_user_names_one():
    v1 = orv_gym.envs.ORVArmEnv(version="v1")
    assert (v1.solver.method, v1.solver.substeps) == ("exact_spool", 6)
    v0 = orv_gym.envs.ORVArmEnv(version="v0")
    assert (v0.solver.method, v0.solver.substeps) == ("ros2", 4)
    chosen = orv_gym.envs.ORVArmEnv(version="v1", solver_method="ros2", solver_substeps=8)
    assert (chosen.solver.method, chosen.solver.substeps) == ("ros2", 8)


def test_the_v0_preset_is_spelled_out_not_the_dataclass_defaults():
    # equal today would be a coincidence of values: what matters is that v0 names every calibrated value
    # (the first release's plant, CHANGELOG.md 0.1.0: Table 1, dp_N = 40 MPa, x_b0 = 14 mm, the min rule; the
    # spec's pump displacement, docs/model.md section 5)
    v0 = preset("v0")
    assert (v0.valve.nominal_pressure_drop_pa, v0.arm.bundle_offset_m, v0.valve.crossflow_rule) == (40e6, 0.014, "min")
    assert v0.power.pump_displacement_m3_per_rad == 2.0e-7 and v0.muscle.rest_length_m == 0.1778


def test_unknown_versions_and_ids_are_refused_by_name():
    with pytest.raises(ValueError, match="'v9'"):
        env_id("orv", "v9")
    with pytest.raises(ValueError, match="ORVArm-v9"):
        parse_env_id("orv_gym/ORVArm-v9")
    with pytest.raises(ValueError, match="version must be one of"):
        orv_gym.envs.ORVArmEnv(version="v9")


def test_v1_starts_every_rise_at_minus_20_and_v0_ends_it_at_0():
    for version, start, end in (("v1", -20.0, 25.0), ("v0", -45.0, 0.0)):
        env = gym.make(env_id("orv", version))
        env.reset(seed=0, options={"dtheta_deg": 45.0, "mass_kg": 1.8})
        task = env.unwrapped.task
        assert (np.degrees(task.initial_angle_rad), task.final_angle_deg) == pytest.approx((start, end))
    # the reference case is the same under both placements
    for version in VERSIONS:
        env = gym.make(env_id("mvs", version))
        env.reset(seed=0, options={"dtheta_deg": 20.0, "mass_kg": 2.2})
        assert np.degrees(env.unwrapped.task.initial_angle_rad) == pytest.approx(-20.0)
    with pytest.raises(ValueError, match="rise_placement must be one of"):
        gym.make(env_id("orv"), rise_placement="somewhere")


def test_each_version_draws_its_own_benchmark_masses():
    for version, (lo, hi) in (("v0", (1.4, 2.2)), ("v1", (1.0, 2.2))):
        env = gym.make(env_id("orv", version))
        assert env.unwrapped.mass_range == (lo, hi)
        masses = [env.reset(seed=s)[1]["task_mass_kg"] for s in range(20)]
        assert lo <= min(masses) and max(masses) <= hi
