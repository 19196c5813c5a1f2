"""The envs' validated configuration (``orv_gym.envs.config.EnvConfig``, ``env.unwrapped.config``).

Every field is checked, with a message naming the setting and the bad value; a
config round-trips through ``gym.make`` keyword arguments (the same config,
the same env bit for bit); the version-dependent defaults resolve per version;
configs are frozen and pickle. The env-level messages the older tests pin
(tests/test_envs.py, tests/test_robustness.py, tests/test_faults.py) come from
here too: ``gym.make`` builds the env's config first.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from helpers import IDS, MVS, ORV, VALVE, assert_same

from orv_gym.envs import MVSArmEnv, ORVArmEnv
from orv_gym.envs.config import DEFAULT_PREVIEW_S, EnvConfig
from orv_gym.versions import VERSIONS
from orv_gym.versions import env_id as registered_id

# (field, bad value, what the message must say): at least one row per field (test_every_field_has_a_bad_value)
BAD_VALUES = [
    ("valve_type", "hydraulic", r"valve_type.*'hydraulic'"),
    ("valve_type", None, r"valve_type.*None"),
    ("version", "v9", r"version must be one of.*'v9'"),
    ("version", ["v1"], r"version.*\['v1'\]"),
    ("units", 1, r"n_units.*1"),
    ("units", 17, r"n_units.*17"),
    ("units", 2.5, r"n_units.*2.5"),
    ("preset_name", "bogus", r"preset_name.*'bogus'"),
    ("preset_name", "bench", r"preset_name.*'bench'"),
    ("overrides", {"arm.nonexistent": 1}, r"'nonexistent'"),
    ("overrides", {"arm.tip_mass_kg": -1.0}, r"tip_mass_kg.*-1.0"),
    ("overrides", [("arm.tip_mass_kg", 1.0)], r"overrides.*\[\('arm.tip_mass_kg', 1.0\)\]"),
    ("control_dt", 0.0, r"control_dt.*0.0"),
    ("control_dt", math.nan, r"control_dt.*nan"),
    ("control_dt", "1ms", r"control_dt.*'1ms'"),
    ("agent_dt", 0.0015, r"agent_dt must be a positive multiple of control_dt=0.001, got 0.0015"),
    ("agent_dt", 0.0005, r"agent_dt.*multiple.*0.0005"),
    ("agent_dt", "5ms", r"agent_dt.*'5ms'"),
    ("agent_dt", math.inf, r"agent_dt.*inf"),
    ("dtheta_deg", (45, 20), r"dtheta_deg range must have low <= high, got \(45, 20\)"),
    ("dtheta_deg", (None, 30), r"dtheta_deg.*None"),
    ("dtheta_deg", 0.0, r"dtheta_deg must be > 0, got 0.0"),
    ("mass_kg", -1, r"mass_kg.*-1"),
    ("mass_kg", 50.0, r"mass_kg=50.0.*cannot hold"),
    ("mass_kg", "x", r"mass_kg.*'x'"),
    ("period_s", 0.001, r"period_s must be at least 10 control periods, got 0.001"),
    ("period_s", (0.5, 0.2), r"period_s.*\(0.5, 0.2\)"),
    ("hold_s", -1, r"hold_s.*-1"),
    ("hold_s", math.inf, r"hold_s.*inf"),
    ("hold_s", True, r"hold_s.*True"),
    ("rise_placement", "somewhere", r"rise_placement must be one of.*'somewhere'"),
    ("kth", 1.5, r"kth must be in \(0, 1\] or 'table', got 1.5"),
    ("kth", 0.0, r"kth.*0.0"),
    ("kth", "x", r"kth.*'x'"),
    ("controller", "pid", r"controller.*'pid'"),
    ("action_mode", "bogus", r"action_mode.*'bogus'"),
    ("residual_scale_v", 0, r"residual_scale_v.*0"),
    ("residual_scale_v", "2", r"residual_scale_v.*'2'"),
    ("reward_tracking", math.nan, r"reward_tracking.*nan"),
    ("reward_energy", -1, r"reward_energy.*-1"),
    ("reward_failure", math.inf, r"reward_failure.*inf"),
    ("obs_noise", 5, r"obs_noise.*5"),
    ("obs_noise", {"bogus": 1.0}, r"obs_noise.*'bogus'"),
    ("obs_noise", {"angle_rad": -1.0}, r"obs_noise\['angle_rad'\].*-1.0"),
    ("randomize", [0.9, 1.1], r"randomize.*0.9"),
    ("randomize", {"gravity": (0.9, 1.1)}, r"randomize.*'gravity'"),
    ("randomize", {"tip_mass": (1.1, 0.9)}, r"randomize\['tip_mass'\].*\(1.1, 0.9\)"),
    ("preview_s", [0.01, -0.02], r"preview_s.*-0.02"),
    ("preview_s", 0.1, r"preview_s.*0.1"),
    ("preview_s", ["a"], r"preview_s.*\['a'\]"),
    ("faults", "nope", r"'nope'"),
    ("faults", {"muscle": {"unit": 5}}, r"unit.*5"),
    ("faults", 5, r"faults.*5"),
    ("solver_substeps", 0, r"substeps.*0"),
    ("solver_substeps", 2.5, r"substeps.*2.5"),
    ("solver_tolerance", -1.0, r"tolerance.*-1.0"),
    ("solver_method", "euler", r"method.*'euler'"),
    ("render_mode", "bogus", r"render_mode.*'bogus'"),
    ("render_fps", 0, r"render_fps.*0"),
    ("render_fps", math.nan, r"render_fps.*nan"),
]


# the env's keyword arguments, in the order of the constructor's signature before the config held them
KEYWORDS = ("version", "units", "preset_name", "overrides", "control_dt", "agent_dt", "dtheta_deg", "mass_kg",
            "period_s", "hold_s", "rise_placement", "kth", "controller", "action_mode", "residual_scale_v",
            "reward_tracking", "reward_energy", "reward_failure", "obs_noise", "randomize", "preview_s", "faults",
            "solver_substeps", "solver_tolerance", "solver_method", "render_mode", "render_fps")


def test_every_keyword_is_a_field_and_every_field_has_a_bad_value():
    assert EnvConfig.keyword_names() == KEYWORDS
    assert {name for name, _, _ in BAD_VALUES} == {"valve_type", *KEYWORDS}


@pytest.mark.parametrize("name, value, message", BAD_VALUES, ids=[f"{n}={v!r}" for n, v, _ in BAD_VALUES])
def test_every_field_is_checked_and_the_message_names_the_value(name, value, message):
    with pytest.raises(ValueError, match=message):
        EnvConfig(**{name: value})


@pytest.mark.parametrize("name, value, message", [row for row in BAD_VALUES if row[0] != "valve_type"][::3])
@pytest.mark.parametrize("env_id", IDS)
def test_gym_make_refuses_with_the_configs_message(env_id, name, value, message):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gym.make warns about an unknown render_mode before the env refuses it
        with pytest.raises(ValueError, match=message):
            gym.make(env_id, **{name: value})


def test_an_unknown_keyword_is_a_type_error_naming_it():
    with pytest.raises(TypeError, match=r"ORVArmEnv got an unexpected keyword argument 'bogus_kwarg'"):
        ORVArmEnv(bogus_kwarg=1)
    with pytest.raises(TypeError, match="'bogus_kwarg'"):
        gym.make(MVS, bogus_kwarg=1)
    # the valve is the class's: not a keyword argument of the env
    with pytest.raises(TypeError, match="'valve_type'"):
        MVSArmEnv(valve_type="orv")
    with pytest.raises(TypeError, match="'nominal'"):  # what the checks build is not an argument either
        EnvConfig.from_kwargs("orv", nominal=None)


# --------------------------------------------------------------------------- defaults per version

# what each version fixes (orv_gym/versions.py), spelled out: a change there must show up here
VERSION_DEFAULTS = {
    "v0": {"preset_name": "v0", "solver_method": "ros2", "solver_substeps": 4, "rise_placement": "end_at_0",
           "mass_kg": (1.4, 2.2)},
    "v1": {"preset_name": "default", "solver_method": "exact_spool", "solver_substeps": 6,
           "rise_placement": "start_at_-20", "mass_kg": (1.0, 2.2)},
}


@pytest.mark.parametrize("version", sorted(VERSIONS))
def test_the_version_defaults_resolve_per_version(version):
    expected = VERSION_DEFAULTS[version]
    assert EnvConfig.version_defaults(version) == expected
    config = EnvConfig(version=version)
    assert {name: getattr(config, name) for name in expected} == expected
    assert (config.solver.method, config.solver.substeps) == (expected["solver_method"], expected["solver_substeps"])
    for valve in ("orv", "mvs"):
        made = gym.make(registered_id(valve, version)).unwrapped.config
        assert made == dataclasses.replace(config, valve_type=valve)
        assert made.nominal == dataclasses.replace(config, valve_type=valve).nominal


def test_the_registered_ids_and_the_classes_default_to_the_latest_version():
    assert gym.make(ORV).unwrapped.config == EnvConfig() == ORVArmEnv().config
    assert EnvConfig().version == "v1" and EnvConfig().agent_dt == EnvConfig().control_dt == 1e-3


def test_explicit_values_win_over_the_version_defaults():
    config = EnvConfig(version="v0", preset_name="default", solver_method="exact_spool", solver_substeps=8,
                       rise_placement="start_at_-20", mass_kg=1.2)
    assert (config.preset_name, config.solver_method, config.solver_substeps) == ("default", "exact_spool", 8)
    assert (config.rise_placement, config.mass_kg) == ("start_at_-20", (1.2, 1.2))


def test_every_value_is_stored_in_one_form():
    config = EnvConfig(dtheta_deg=30, mass_kg=[1.0, 2], period_s=0.4, agent_dt=0.005, kth=np.float32(0.75),
                       obs_noise={"angle_rad": 1e-4}, randomize={"tip_mass": [0.9, 1.1]}, preview_s=np.array([0.02]))
    assert (config.dtheta_deg, config.mass_kg, config.period_s) == ((30.0, 30.0), (1.0, 2.0), (0.4, 0.4))
    assert (config.agent_dt, config.control_steps_per_action) == (5 * 1e-3, 5)
    assert type(config.kth) is float and config.kth == float(np.float32(0.75))
    assert config.obs_noise == {"angle_rad": 1e-4, "pressure_pa": 0.0}
    assert config.randomize == {"tip_mass": (0.9, 1.1)} and config.preview_s == (0.02,)
    assert config == EnvConfig(dtheta_deg=(30.0, 30.0), mass_kg=(1.0, 2.0), period_s=(0.4, 0.4), agent_dt=0.005,
                               kth=float(np.float32(0.75)), obs_noise={"angle_rad": 1e-4, "pressure_pa": 0.0},
                               randomize={"tip_mass": (0.9, 1.1)}, preview_s=(0.02,))
    assert EnvConfig().preview_s == DEFAULT_PREVIEW_S and EnvConfig().overrides == {}


# --------------------------------------------------------------------------- round trips

ROUND_TRIPS = [
    {},
    {"version": "v0", "action_mode": "residual", "agent_dt": 0.005, "kth": 0.8, "controller": "study"},
    {"action_mode": "residual", "kth": "table", "units": 3, "mass_kg": (1.7, 3.4)},
    {"units": 3, "faults": "payload_step", "obs_noise": {"pressure_pa": 5e3},
     "randomize": {"bulk_modulus": (0.8, 1.2)}},
    {"dtheta_deg": 30, "mass_kg": 1.5, "period_s": (0.3, 0.5), "hold_s": 0.1, "preview_s": [0.01, 0.03],
     "solver_substeps": 5, "solver_tolerance": 0.5, "reward_energy": 0.0, "rise_placement": "end_at_0",
     "overrides": {"valve.nominal_flow_m3_s": 5e-4}, "action_mode": "threshold",
     "faults": {"muscle": {"unit": 1, "kind": "burst", "onset_s": (0.0, 0.1), "skip": True}}},
]


def _rollout(env, steps=60, seed=3):
    obs, info = env.reset(seed=seed)
    out = [obs]
    for a in np.random.default_rng(seed).uniform(-1, 1, (steps,) + env.action_space.shape).astype(np.float32):
        obs, reward, terminated, truncated, info = env.step(a)
        out += [obs, np.float64(reward), info["status_code"]]
        if terminated or truncated:
            break
    return out


@pytest.mark.parametrize("kwargs", ROUND_TRIPS)
@pytest.mark.parametrize("env_id", IDS)
def test_the_config_round_trips_through_gym_make(env_id, kwargs):
    env = gym.make(env_id, max_episode_steps=-1, **kwargs)
    config = env.unwrapped.config
    assert config.valve_type == VALVE[env_id] and config.env_id == registered_id(VALVE[env_id], config.version)
    again = gym.make(config.env_id, max_episode_steps=-1, **config.as_kwargs())
    assert again.unwrapped.config == config
    assert EnvConfig(valve_type=config.valve_type, **config.as_kwargs()) == config
    assert again.unwrapped.nominal == env.unwrapped.nominal and again.unwrapped.faults == env.unwrapped.faults
    for a, b in zip(_rollout(env), _rollout(again), strict=True):
        assert_same(a, b)


def test_the_env_attributes_are_the_configs_values():
    env = gym.make(MVS, action_mode="residual", agent_dt=0.002, kth=0.9, hold_s=0.05, randomize={"tip_mass": 1.1},
                   max_episode_steps=-1).unwrapped
    config = env.config
    assert (env.action_mode, env.agent_dt, env.control_steps_per_action, env.kth) == ("residual", 0.002, 2, 0.9)
    assert (env.dtheta_range, env.mass_range, env.period_range, env.hold_s) == (
        config.dtheta_deg, config.mass_kg, config.period_s, 0.05)
    assert env.randomize == {"tip_mass": (1.1, 1.1)} and env.nominal is config.nominal and env.solver is config.solver
    assert env.version is VERSIONS[config.version] and env.metadata["render_fps"] == config.render_fps


def test_as_kwargs_gives_copies():
    config = EnvConfig(obs_noise={"angle_rad": 1e-3}, faults={"supply_droop": 0.9}, overrides={"arm.tip_mass_kg": 1.0})
    kwargs = config.as_kwargs()
    kwargs["obs_noise"]["angle_rad"] = 1.0
    kwargs["faults"]["supply_droop"] = 0.5
    kwargs["overrides"].clear()
    assert config.obs_noise["angle_rad"] == 1e-3 and config.faults == {"supply_droop": 0.9}
    assert config.overrides == {"arm.tip_mass_kg": 1.0}


def test_the_config_keeps_its_own_copy_of_the_dicts_given():
    faults = {"muscle": {"unit": 1, "kind": "leak"}}
    config = EnvConfig(faults=faults)
    faults["muscle"]["unit"] = 2
    assert config.faults == {"muscle": {"unit": 1, "kind": "leak"}} and config.fault_config.muscle_unit == 0


# --------------------------------------------------------------------------- frozen, pickled, copied


def test_the_config_is_frozen():
    config = EnvConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.kth = 0.5  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.nominal = None  # type: ignore[misc]
    with pytest.raises(TypeError, match="unhashable type: 'EnvConfig'"):  # it holds dicts: compared by value
        hash(config)


@pytest.mark.parametrize("clone", [lambda c: pickle.loads(pickle.dumps(c)), copy.deepcopy, copy.copy])
def test_the_config_pickles_and_copies(clone):
    config = EnvConfig(valve_type="mvs", version="v0", faults="burst_unit1", randomize={"tip_mass": (0.9, 1.1)})
    other = clone(config)
    assert other == config and other.nominal == config.nominal and other.fault_config == config.fault_config
    assert other.solver == config.solver


def test_a_pickled_env_keeps_its_config():
    env = gym.make(ORV, action_mode="residual", obs_noise={"angle_rad": 1e-4}).unwrapped
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.config == env.config and clone.config is not env.config
    action = np.full(env.action_space.shape, 0.2, np.float32)
    assert_same(clone.step(action)[0], env.step(action)[0])


def test_replace_keeps_the_resolved_fields():
    # documented: a replaced version keeps the v1 solver unless the version-dependent fields are passed again
    v0 = dataclasses.replace(EnvConfig(), version="v0")
    assert (v0.version, v0.solver_method, v0.preset_name) == ("v0", "exact_spool", "default")
    fresh = dataclasses.replace(EnvConfig(), version="v0", **dict.fromkeys(VERSION_DEFAULTS["v0"]))
    assert fresh == EnvConfig(version="v0")
