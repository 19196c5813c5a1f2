"""Faults and disturbances of the environments (orv_gym/envs/faults.py): effects, bookkeeping, errors.

Every episode here runs the study's baseline underneath (residual mode, zero
residual) at the reference rise of 20 deg with the heavy (2.2 kg) or the light
(1.8 kg) tip mass, unless a test says otherwise. One such episode takes a few
tens of milliseconds, so the whole module runs in seconds.

Slightly over 600 lines on purpose: every named scenario's effect, its
bookkeeping and the refusals of bad specs belong to the one faults module.
"""

from __future__ import annotations

import functools
import math

import gymnasium as gym
import numpy as np
import pytest
from helpers import IDS, MVS, ORV, assert_finite_info, assert_same

import orv_gym  # noqa: F401  (registers the envs)
from orv_gym.controller import BaselineController
from orv_gym.envs.base import DEFAULT_PREVIEW_S
from orv_gym.envs.faults import BURST_PORTS, NAMED_SCENARIOS, parse_faults
from orv_gym.envs.info import FAULT_NEUTRAL, MUSCLE_FAULT_KINDS, status_name, task_from_info
from orv_gym.envs.kernel import ANGLE_SCALE
from orv_gym.envs.observation import ObservationLayout
from orv_gym.integrate.fast import FastIntegrator
from orv_gym.model import layout as L
from orv_gym.model.initial import initial_state
from orv_gym.model.system import evaluate, make_buffers, muscle_pressures
from orv_gym.model.valves import orifice_g
from orv_gym.params import ControllerParams, preset
from orv_gym.tasks import ArmTask
from orv_gym.versions import LATEST_VERSION, VERSIONS

HEAVY = 2.2  # kg: unit 2 is recruited during the rise
LIGHT = 1.8  # kg: unit 1 alone (nearly) carries the arm
RISE = 20.0  # deg
CONDITIONS = (HEAVY, LIGHT)
DT = 1.0e-3  # the default control (and agent) period
# the default env's observation layout: angle, supply and muscle pressures come before the spools, so the
# ORV's and the MVS's agree on them
OBS = ObservationLayout(n_units=2, n_spools=1, n_preview=len(DEFAULT_PREVIEW_S))

# the fault draws the info reports for each named scenario (drawn_faults): exact values, or (low, high) for ranges
EXPECTED_DRAWS = {
    "none": {},
    "burst_unit1": {"muscle_unit": 1, "muscle_kind": "burst", "muscle_onset_s": 0.0},
    "burst_unit1_noskip": {"muscle_unit": 1, "muscle_kind": "burst", "muscle_onset_s": 0.0},
    "leak_unit2": {"muscle_unit": 2, "muscle_kind": "leak", "muscle_onset_s": 0.0},
    "payload_step": {"payload_factor": (0.8, 1.2), "payload_time_s": (0.1, 0.4)},
    "supply_droop": {"supply_droop": 0.85},
    "degraded_valve": {"valve_flow_factor": 0.5, "valve_hysteresis_factor": 2.0},
    "sensor_bias": {"angle_bias_rad": 0.005, "pressure_bias_pa": 5e3},
}
# scenarios after which the baseline is expected to finish the reference episode on both valves
COMPLETES = {"none", "leak_unit2", "payload_step", "supply_droop", "degraded_valve", "sensor_bias"}


# --------------------------------------------------------------------------- helpers


def make(env_id: str, faults=None, mass: float = HEAVY, **kwargs) -> gym.Env:
    kwargs.setdefault("action_mode", "residual")
    return gym.make(env_id, dtheta_deg=RISE, mass_kg=mass, faults=faults, **kwargs)


def episode(env, seed: int = 0, actions=None, on_step=None):
    """Reset and run to the end with zero actions (or ``actions``); returns (obs0, info0, steps).

    ``steps`` holds (obs, reward, terminated, truncated, info); ``on_step(env)`` runs after each step.
    """
    obs0, info0 = env.reset(seed=seed)
    zero = np.zeros(env.action_space.shape, np.float32)
    steps = []
    k = 0
    while True:
        a = zero if actions is None else actions[k]
        out = env.step(a)
        steps.append(out)
        if on_step is not None:
            on_step(env)
        k += 1
        if out[2] or out[3]:
            return obs0, info0, steps


def drawn_faults(info) -> dict:
    """The info's fault entries that differ from their neutral values, by the draw's name (``fault_`` cut off;
    ``muscle_kind`` by name; ``fault_muscle_skip``, a setting, left out)."""
    out = {}
    for key, neutral in FAULT_NEUTRAL.items():
        value = info[key]
        if key == "fault_muscle_skip" or value == neutral:
            continue
        name = key.removeprefix("fault_")
        out[name] = MUSCLE_FAULT_KINDS[value] if name == "muscle_kind" else value
    return out


def status_of(step) -> str:
    return status_name(step[4]["status_code"])


def iae(steps) -> float:
    return float(sum(s[4]["step_iae_rad_s"] for s in steps))


@functools.cache
def nominal(env_id: str, mass: float):
    """(obs0, info0, steps) of the no-fault reference episode (computed once per condition)."""
    env = make(env_id, None, mass)
    try:
        return episode(env)
    finally:
        env.close()


def run(env_id: str, faults, mass: float = HEAVY, seed: int = 0, **kwargs):
    env = make(env_id, faults, mass, **kwargs)
    try:
        return episode(env, seed=seed)
    finally:
        env.close()


def assert_same_episode(a, b):
    (obs_a, info_a, steps_a), (obs_b, info_b, steps_b) = a, b
    assert_same(obs_a, obs_b, "obs0")
    assert_same(info_a, info_b, "info0")
    assert len(steps_a) == len(steps_b)
    for k, (sa, sb) in enumerate(zip(steps_a, steps_b)):
        assert_same(sa[0], sb[0], f"step {k} obs")
        assert sa[1:4] == sb[1:4], f"step {k}"
        assert_same(sa[4], sb[4], f"step {k} info")


# --------------------------------------------------------------------------- every named scenario


def test_the_named_scenarios_are_the_tested_ones():
    assert set(NAMED_SCENARIOS) == set(EXPECTED_DRAWS)


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("name", sorted(NAMED_SCENARIOS))
def test_named_scenario_runs_a_finite_episode(name, env_id):
    for mass in CONDITIONS:
        env = make(env_id, name, mass)
        obs0, info0, steps = episode(env)
        where = f"{name} on {env_id} at {mass} kg"
        assert np.all(np.isfinite(obs0)) and obs0 in env.observation_space, where
        assert_finite_info(info0)
        # what was drawn is reported, and only that
        drawn = drawn_faults(info0)
        expected = EXPECTED_DRAWS[name]
        assert set(drawn) == set(expected), where
        for key, want in expected.items():
            if isinstance(want, tuple):
                assert want[0] <= drawn[key] <= want[1], (where, key, drawn[key])
            else:
                assert drawn[key] == want, (where, key, drawn[key])
        for obs, reward, _terminated, _truncated, info in steps:
            assert np.all(np.isfinite(obs)) and obs in env.observation_space, where
            assert math.isfinite(reward), where
            assert_finite_info(info)
            assert status_name(info["status_code"]) in ("ok", "muscle_strain_out_of_range"), where
        last = steps[-1]
        if name in COMPLETES:
            assert last[3] and not last[2] and len(steps) == 500, (where, status_of(last))
        else:
            assert last[2] or last[3], where
        env.close()


def test_the_plant_gets_the_drawn_parameter_faults():
    """supply droop and valve degradation change the plant, never the controller's model."""
    env = make(ORV, {"supply_droop": 0.85, "valve": {"flow_factor": 0.5, "hysteresis_factor": 2.0}})
    env.reset(seed=0)
    u = env.unwrapped
    nom = u.nominal
    assert u.plant.power.precharge_pressure_pa == pytest.approx(0.85 * nom.power.precharge_pressure_pa, rel=1e-15)
    assert u.plant.valve.nominal_flow_m3_s == pytest.approx(0.5 * nom.valve.nominal_flow_m3_s, rel=1e-15)
    assert u.plant.valve.hysteresis_fraction == pytest.approx(2.0 * nom.valve.hysteresis_fraction, rel=1e-15)
    assert u._p_plant[L.P_PSI] == u.plant.power.precharge_pressure_pa
    assert u._p_model[L.P_PSI] == nom.power.precharge_pressure_pa
    assert u._p_model[L.P_FHS] == nom.valve.hysteresis_fraction
    assert u._p_model[L.P_CV] == pytest.approx(L.pack_params(nom)[L.P_CV], rel=1e-15)
    env.close()


# --------------------------------------------------------------------------- burst muscle, skipping


def test_orv_cannot_skip_a_burst_unit():
    for mass in CONDITIONS:
        _, info0, steps = run(ORV, "burst_unit1", mass)
        assert MUSCLE_FAULT_KINDS[info0["fault_muscle_kind"]] == "burst" and info0["fault_muscle_unit"] == 1
        assert not info0["fault_muscle_skip"]  # the ORV cannot skip, whatever the option says
        failed = steps[-1][2] and status_of(steps[-1]) == "muscle_strain_out_of_range"
        assert failed or iae(steps) > 5.0 * iae(nominal(ORV, mass)[2]), mass
        # the "skip" option changes nothing for the ORV: the same episode as without it
        assert_same_episode(run(ORV, "burst_unit1", mass), run(ORV, "burst_unit1_noskip", mass))


def test_mvs_skipping_a_burst_unit_tracks_and_without_skipping_fails():
    skip = run(MVS, "burst_unit1", LIGHT)
    noskip = run(MVS, "burst_unit1_noskip", LIGHT)
    base = iae(nominal(MVS, LIGHT)[2])
    # with skip: unit 2 takes unit 1's place from the start, the episode completes and tracks
    steps = skip[2]
    assert len(steps) == 500 and steps[-1][3] and not steps[-1][2]
    assert all(status_of(s) == "ok" for s in steps)
    assert skip[1]["fault_muscle_skip"] and not noskip[1]["fault_muscle_skip"]
    assert iae(steps) < 2.0 * base
    # without skip: the controller keeps feeding the burst unit, the arm falls out of the window
    last = noskip[2][-1]
    assert last[2] and status_of(last) == "muscle_strain_out_of_range"
    assert len(noskip[2]) < 250
    # a measurable difference: far more error in a fraction of the time
    assert iae(noskip[2]) > 10.0 * iae(steps)
    # and at the heavy condition the skipping MVS still completes
    heavy = run(MVS, "burst_unit1", HEAVY)[2]
    assert heavy[-1][3] and all(status_of(s) == "ok" for s in heavy)


def test_the_skipped_valve_vents_throughout():
    env = make(MVS, "burst_unit1", LIGHT)
    _, _, steps = episode(env)
    w = env.unwrapped.nominal.valve.rated_stroke_m
    commands = np.array([s[4]["valve_command_v"] for s in steps])
    spools = np.array([s[4]["spool_m"] for s in steps])
    assert np.all(commands[:, 0] == -10.0)
    assert np.all(spools[:, 0] <= -0.99 * w)  # the failed unit's port stays open to the reservoir
    assert np.ptp(commands[:, 1]) > 1.0  # unit 2 is the controlled unit
    assert env.unwrapped._p_plant[L.P_LEAK0] == pytest.approx(
        BURST_PORTS * env.unwrapped.plant.valve.flow_coefficient * w, rel=1e-15
    )
    env.close()


def test_skipping_starts_at_the_onset():
    """The controller learns of the failure at the onset; before it, unit 1 is driven normally."""
    onset = 0.15
    env = make(MVS, {"muscle": {"unit": 1, "kind": "burst", "onset_s": onset, "skip": True}}, HEAVY)
    _, info0, steps = episode(env)
    assert info0["fault_muscle_onset_s"] == onset
    before = [s[4]["valve_command_v"][0] for s in steps if s[4]["time_s"] <= onset + 1e-9]
    after = [s[4]["valve_command_v"][0] for s in steps if s[4]["time_s"] > onset + 1e-9]
    assert max(before) > 0.0  # unit 1 fed before the onset
    assert after and all(v == -10.0 for v in after)
    env.close()


def test_skip_unit_is_mvs_only():
    task = ArmTask(rise_deg=RISE, tip_mass_kg=HEAVY)
    args = (ControllerParams(), DT, task.initial_angle_rad, task.rise_rad, task.period_s)
    orv = BaselineController(task.apply(preset("default", valve_type="orv")), *args)
    with pytest.raises(ValueError, match="only the MVS"):
        orv.skip_unit(0)
    mvs = BaselineController(task.apply(preset("default", valve_type="mvs")), *args)
    mvs.skip_unit(1, 0.1)  # fine
    for bad in (2, -1, 1.0):
        with pytest.raises(ValueError, match=f"got {bad!r}"):
            mvs.skip_unit(bad)
    mvs.skip_unit(None)


# --------------------------------------------------------------------------- leak


LEAK_SPEC = {"muscle": {"unit": 2, "kind": "leak", "size": 0.05, "onset_s": 0.2}}


@pytest.mark.parametrize("env_id", IDS)
def test_a_leak_changes_nothing_before_its_onset(env_id):
    leak_plants = []
    env = make(env_id, LEAK_SPEC, HEAVY)
    obs0, info0, steps = episode(env, on_step=lambda e: leak_plants.append(e.unwrapped._p_plant[L.P_LEAK0 + 1]))
    n_obs0, n_info0, n_steps = nominal(env_id, HEAVY)
    assert drawn_faults(info0) == {"muscle_unit": 2, "muscle_kind": "leak", "muscle_onset_s": 0.2}
    assert_same(obs0, n_obs0)
    before = [k for k, s in enumerate(steps) if s[4]["time_s"] < 0.2 - 1e-9]
    assert len(before) == 199
    for k in before:
        assert_same(steps[k][0], n_steps[k][0], f"obs at step {k}")
        assert steps[k][1] == n_steps[k][1]
    # the leak coefficient is armed at the onset (the control step starting at 0.2 s), not before
    u = env.unwrapped
    coeff = 0.05 * u.plant.valve.flow_coefficient * u.plant.valve.rated_stroke_m
    times = np.array([s[4]["time_s"] for s in steps])
    leak = np.array(leak_plants)
    assert np.all(leak[times - DT < 0.2 - 1e-9] == 0.0)
    assert np.allclose(leak[times - DT >= 0.2 - 1e-9], coeff, rtol=1e-12, atol=0.0)  # same product, other order
    # after the onset, at the heavy condition where unit 2 is recruited, the trajectory changes
    angle = np.array([s[4]["angle_rad"] for s in steps])
    n_angle = np.array([s[4]["angle_rad"] for s in n_steps])
    assert np.max(np.abs(angle - n_angle)) > 1e-3  # rad
    assert abs(iae(steps) - iae(n_steps)) > 1e-4
    env.close()


def test_a_leak_in_a_pressurized_unit_acts_at_once():
    """Unit 1 carries pressure from the start: its leak shows in the very first step after the onset."""
    onset = 0.1
    spec = {"muscle": {"unit": 1, "kind": "leak", "size": 0.05, "onset_s": onset}}
    _, _, steps = run(ORV, spec, HEAVY)
    _, _, n_steps = nominal(ORV, HEAVY)
    first = next(k for k, (a, b) in enumerate(zip(steps, n_steps)) if not np.array_equal(a[0], b[0]))
    assert steps[first][4]["time_s"] == pytest.approx(onset + DT, abs=1e-9)


def test_leak_onset_drawn_from_a_range():
    spec = {"muscle": {"unit": 2, "kind": "leak", "size": 0.05, "onset_s": (0.1, 0.3)}}
    env, twin = make(ORV, spec), make(ORV, spec)
    onsets = []
    for seed in range(5):
        _, info = env.reset(seed=seed)
        _, info_twin = twin.reset(seed=seed)
        onset = info["fault_muscle_onset_s"]
        assert 0.1 <= onset <= 0.3
        assert onset == info_twin["fault_muscle_onset_s"]  # reproducible with the seed
        assert env.unwrapped._p_plant[L.P_FAULT_ONSET] == onset  # pending, armed at the drawn time
        assert env.unwrapped._p_plant[L.P_LEAK0 + 1] == 0.0
        onsets.append(onset)
    assert len(set(onsets)) == 5  # a real draw
    # and the leak does start at the drawn time
    env.reset(seed=3)
    onset = onsets[3]
    while True:
        out = env.step(np.zeros(1, np.float32))
        t = out[4]["time_s"]
        armed = env.unwrapped._p_plant[L.P_LEAK0 + 1] > 0.0
        assert armed == (t - DT >= onset - 1e-12), t
        if out[2] or out[3]:
            break
    env.close()
    twin.close()


# --------------------------------------------------------------------------- fluid conservation with a leak


def _balance(history, n_units):
    """(largest |change of muscle fluid - (supply outflow - vented)|, throughput) over recorded (y, quad)."""
    m = np.array([y[2:2 + n_units].sum() for y, _ in history])
    q = np.array([quad for _, quad in history])
    ledger = q[:, L.QD_V_SUPPLY] - q[:, L.QD_V_VENT]
    throughput = np.abs(np.diff(q[:, L.QD_V_SUPPLY])).sum() + np.abs(np.diff(q[:, L.QD_V_VENT])).sum()
    return float(np.max(np.abs((m - m[0]) - ledger))), float(throughput)


@pytest.mark.parametrize("env_id", IDS)
def test_fluid_is_conserved_with_a_leak(env_id):
    env = make(env_id, "leak_unit2", HEAVY)
    history = []
    env.reset(seed=0)
    u = env.unwrapped
    history.append((u._y.copy(), u._quad.copy()))
    episode_steps = []
    while True:
        out = env.step(np.zeros(env.action_space.shape, np.float32))
        history.append((u._y.copy(), u._quad.copy()))
        episode_steps.append(out)
        if out[2] or out[3]:
            break
    error, throughput = _balance(history, u.n_units)
    assert throughput > 1e-6  # m^3: fluid really moved
    assert error < 1e-9 * throughput
    # and the leak vented more than the ports alone do without it
    n_env = make(env_id, None, HEAVY)
    n_env.reset(seed=0)
    while True:
        out = n_env.step(np.zeros(n_env.action_space.shape, np.float32))
        if out[2] or out[3]:
            break
    assert u._quad[L.QD_V_VENT] > n_env.unwrapped._quad[L.QD_V_VENT]
    env.close()
    n_env.close()


def test_the_leak_is_extra_venting_in_the_model():
    """P_LEAK0 + i adds c_leak g(P_i) to the vented flow of muscle i, and the ledger books it."""
    params = ArmTask(rise_deg=RISE, tip_mass_kg=HEAVY).apply(preset("default", valve_type="orv"))
    y, _ = initial_state(params, math.radians(-RISE))
    p = L.pack_params(params)
    coeff = 0.05 * params.valve.flow_coefficient * params.valve.rated_stroke_m
    leaky = p.copy()
    leaky[L.P_LEAK0] = coeff
    u = np.zeros(1)  # spool at 0: port 1 closed (critically lapped), port 2 vented
    pressures = np.zeros(2)
    muscle_pressures(y, p, pressures)
    assert pressures[0] > 1e5 and pressures[1] == 0.0
    rates = []
    for vec in (p, leaky):
        dy, qr, jac, work = make_buffers(2, 1)
        assert evaluate(y, u, vec, dy, qr, jac, False, 0.0, work) == 0
        rates.append((dy.copy(), qr.copy()))
    (dy0, qr0), (dy1, qr1) = rates
    expected = coeff * orifice_g(pressures[0], params.valve.transition_pressure_pa)
    assert qr1[L.QD_V_VENT] - qr0[L.QD_V_VENT] == pytest.approx(expected, rel=1e-12)
    assert dy0[2] - dy1[2] == pytest.approx(expected, rel=1e-12)
    assert dy1[3] == dy0[3]  # the other muscle does not see it

    # 50 ms with the ports closed: unit 1 drains through the leak only, the books balance
    integ = FastIntegrator(leaky, substeps=4)
    quad = np.zeros(L.N_QUAD)
    history = [(y.copy(), quad.copy())]
    for _ in range(50):
        assert integ.advance(y, quad, u, DT) == 0
        history.append((y.copy(), quad.copy()))
    error, throughput = _balance(history, 2)
    assert quad[L.QD_V_VENT] > 1e-7  # m^3 vented
    assert abs(quad[L.QD_V_SUPPLY]) < 1e-3 * quad[L.QD_V_VENT]  # the supply port stayed (nearly) shut
    assert error < 1e-9 * throughput
    assert history[0][0][0] - y[0] > 1e-3  # the arm sags (rad)


# --------------------------------------------------------------------------- payload, supply, valve, sensors


@pytest.mark.parametrize("env_id", IDS)
def test_payload_step_changes_gravity_at_the_drawn_time(env_id):
    spec = {"payload": {"factor": (1.1, 1.3), "time_s": (0.15, 0.3)}}
    env = make(env_id, spec, LIGHT)
    grav = []
    inertia = []
    obs0, info0, steps = episode(
        env, seed=4,
        on_step=lambda e: (grav.append(e.unwrapped._p_plant[L.P_GRAV_AMP]),
                           inertia.append(e.unwrapped._p_plant[L.P_INERTIA])),
    )
    u = env.unwrapped
    factor, t_step = info0["fault_payload_factor"], info0["fault_payload_time_s"]
    assert 1.1 <= factor <= 1.3 and 0.15 <= t_step <= 0.3
    stepped = u.plant.with_overrides(**{"arm.tip_mass_kg": u.plant.arm.tip_mass_kg * factor})
    times = np.array([s[4]["time_s"] for s in steps])
    grav = np.array(grav)
    due = times - DT >= t_step - 1e-12
    assert due.any() and not due.all()
    assert np.all(grav[~due] == u.plant.arm.gravity_torque_nm)
    assert np.all(grav[due] == stepped.arm.gravity_torque_nm)
    assert np.all(np.array(inertia)[due] == stepped.arm.inertia_kgm2)
    assert stepped.arm.gravity_torque_nm > 1.05 * u.plant.arm.gravity_torque_nm
    # the tracking reacts: identical before the step, a larger error after it
    _, n_info0, n_steps = run(env_id, None, LIGHT, seed=4)
    assert task_from_info(n_info0) == task_from_info(info0)
    for k in np.nonzero(times <= t_step)[0]:
        assert_same(steps[k][0], n_steps[k][0], f"obs at step {k}")
    err = np.array([abs(s[4]["error_rad"]) for s in steps])
    n_err = np.array([abs(s[4]["error_rad"]) for s in n_steps])
    after = times > t_step + 0.01
    assert err[after].max() > 2.0 * n_err[after].max()
    assert iae(steps) > 1.5 * iae(n_steps)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_supply_droop_lowers_the_supply_pressure(env_id):
    for mass in CONDITIONS:
        obs0, info0, steps = run(env_id, "supply_droop", mass)
        n_obs0, n_info0, n_steps = nominal(env_id, mass)
        nominal_p = preset("default").power.precharge_pressure_pa
        assert info0["supply_pressure_pa"] == pytest.approx(0.85 * nominal_p, rel=1e-9)
        assert n_info0["supply_pressure_pa"] == pytest.approx(nominal_p, rel=1e-9)
        assert obs0[OBS.supply] == pytest.approx(0.85, rel=1e-6)  # scaled by the nominal pre-charge
        supply = np.array([s[4]["supply_pressure_pa"] for s in steps])
        n_supply = np.array([s[4]["supply_pressure_pa"] for s in n_steps])
        assert np.all(supply < n_supply - 0.05 * nominal_p)
        assert np.all(supply < 0.87 * nominal_p)


@pytest.mark.parametrize("env_id", IDS)
def test_degraded_valve_changes_the_trajectory(env_id):
    for mass in CONDITIONS:
        _, _, steps = run(env_id, "degraded_valve", mass)
        _, _, n_steps = nominal(env_id, mass)
        angle = np.array([s[4]["angle_rad"] for s in steps])
        n_angle = np.array([s[4]["angle_rad"] for s in n_steps])
        assert np.max(np.abs(angle - n_angle)) > 1e-3
        assert iae(steps) > 1.1 * iae(n_steps)  # a worse valve tracks worse


@pytest.mark.parametrize("env_id", IDS)
def test_sensor_bias_shifts_the_readings_not_the_plant(env_id):
    bias, p_bias = 0.005, 5e3
    obs0, info0, steps = run(env_id, "sensor_bias", HEAVY)
    n_obs0, n_info0, _ = nominal(env_id, HEAVY)
    scale = preset("default").power.precharge_pressure_pa
    # at reset: the true state is the no-fault one, the readings are offset by the bias
    assert info0["angle_rad"] == n_info0["angle_rad"]
    assert obs0[OBS.angle] * ANGLE_SCALE - info0["angle_rad"] == pytest.approx(bias, abs=1e-6)
    assert obs0[OBS.angle] * ANGLE_SCALE - n_obs0[OBS.angle] * ANGLE_SCALE == pytest.approx(bias, abs=1e-6)
    assert obs0[OBS.supply] * scale - info0["supply_pressure_pa"] == pytest.approx(p_bias, abs=1.0)
    # every step: observed = true + bias (the bias has no noise around it here)
    for obs, _, _, _, info in steps:
        assert obs[OBS.angle] * ANGLE_SCALE - info["angle_rad"] == pytest.approx(bias, abs=1e-6)
        assert obs[OBS.supply] * scale - info["supply_pressure_pa"] == pytest.approx(p_bias, abs=1.0)
        for i, p in enumerate(info["muscle_pressures_pa"]):
            assert obs[OBS.pressures][i] * scale == pytest.approx(max(p + p_bias, 0.0), abs=1.0)
    # the baseline acts on the biased angle: early in the rise (before recruitment) the true angle
    # settles below the reference by about the bias, where the no-fault arm tracks it
    _, _, n_steps = nominal(env_id, HEAVY)
    shift = np.mean([s[4]["error_rad"] - n[4]["error_rad"] for s, n in zip(steps[50:150], n_steps[50:150])])
    assert 0.5 * bias < shift < 1.5 * bias


def test_sensor_bias_drawn_from_a_range_is_reported():
    env = make(MVS, {"sensor_bias": {"angle_rad": (-0.01, 0.01)}})
    obs, info = env.reset(seed=11)
    b = info["fault_angle_bias_rad"]
    assert -0.01 <= b <= 0.01 and b != 0.0 and info["fault_pressure_bias_pa"] == 0.0
    assert obs[OBS.angle] * ANGLE_SCALE - info["angle_rad"] == pytest.approx(b, abs=1e-6)
    env.close()


# --------------------------------------------------------------------------- determinism


RANGED = {
    "muscle": {"unit": 2, "kind": "leak", "size": 0.1, "onset_s": (0.05, 0.3)},
    "payload": {"factor": (0.8, 1.2), "time_s": (0.1, 0.4)},
    "sensor_bias": {"angle_rad": (-0.005, 0.005), "pressure_pa": (0.0, 5e3)},
    "supply_droop": (0.85, 0.95),
    "valve": {"flow_factor": (0.5, 1.0), "hysteresis_factor": (1.0, 2.0)},
}


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_faulty_episodes(env_id):
    kwargs = dict(action_mode="residual", faults=RANGED, obs_noise={"angle_rad": 1e-3},
                  randomize={"tip_mass": (0.9, 1.1)})
    a, b = gym.make(env_id, **kwargs), gym.make(env_id, **kwargs)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.2, 0.2, size=(500,) + a.action_space.shape).astype(np.float32)
    first = episode(a, seed=7, actions=actions)
    assert_same_episode(first, episode(b, seed=7, actions=actions))
    # the next episodes (no seed: the RNG continues) agree too, and draw new faults
    second = episode(a, actions=actions)
    assert_same_episode(second, episode(b, actions=actions))
    assert drawn_faults(first[1]) != drawn_faults(second[1])
    a.close()
    b.close()


def test_vector_env_applies_the_faults_like_single_envs():
    spec = {"payload": {"factor": 1.3, "time_s": (0.1, 0.2)}, "muscle": {"unit": 1, "onset_s": (0.05, 0.15)}}
    kwargs = dict(action_mode="residual", agent_dt=0.005, faults=spec)
    venv = gym.make_vec(MVS, num_envs=2, **kwargs)
    singles = [gym.make(MVS, **kwargs) for _ in range(2)]
    obs, infos = venv.reset(seed=3)
    for i, env in enumerate(singles):
        o, info = env.reset(seed=3 + i)
        assert np.array_equal(obs[i], o)
        assert infos["fault_payload_time_s"][i] == info["fault_payload_time_s"]
    for _ in range(60):
        obs, rewards, term, trunc, _ = venv.step(np.zeros((2, 2), np.float32))
        for i, env in enumerate(singles):
            o, r, te, tr, _ = env.step(np.zeros(2, np.float32))
            assert np.array_equal(obs[i], o) and rewards[i] == r and term[i] == te and trunc[i] == tr
    for i, env in enumerate(singles):
        # the payload step and the leak happened in the batched plant vectors as in the single ones
        assert venv.unwrapped.envs[i]._p_plant[L.P_PAYLOAD_TIME] == math.inf
        assert venv.unwrapped.envs[i]._p_plant[L.P_LEAK0] > 0.0
        assert np.array_equal(venv.unwrapped.envs[i]._p_plant, env.unwrapped._p_plant)
        env.close()
    venv.close()


@pytest.mark.parametrize("env_id", IDS)
def test_the_fault_feature_leaves_the_no_fault_rng_stream_alone(env_id):
    from gymnasium.utils import seeding

    envs = [gym.make(env_id), gym.make(env_id, faults=None), gym.make(env_id, faults={}),
            gym.make(env_id, faults="none")]
    firsts = [env.reset(seed=5) for env in envs]
    for obs, info in firsts[1:]:
        assert_same(obs, firsts[0][0])
        assert_same(info, firsts[0][1])
        assert drawn_faults(info) == {}
    seconds = [env.reset() for env in envs]
    for obs, _info in seconds[1:]:
        assert_same(obs, seconds[0][0])
    # the task is the first two uniform draws of the seeded stream: nothing drawn before or between
    rng, _ = seeding.np_random(5)
    assert firsts[0][1]["task_dtheta_deg"] == rng.uniform(20.0, 45.0)
    assert firsts[0][1]["task_mass_kg"] == rng.uniform(*VERSIONS[LATEST_VERSION].mass_range_kg)
    assert seconds[0][1]["task_dtheta_deg"] == rng.uniform(20.0, 45.0)
    # faults with fixed values draw nothing: the tasks are the no-fault env's
    fixed = gym.make(env_id, faults="degraded_valve")
    assert task_from_info(fixed.reset(seed=5)[1]) == task_from_info(firsts[0][1])
    assert task_from_info(fixed.reset()[1]) == task_from_info(seconds[0][1])
    for env in envs + [fixed]:
        env.close()


# --------------------------------------------------------------------------- bad specs


@pytest.mark.parametrize(
    "faults, message",
    [
        ("nope", "'nope'"),
        ({"bogus": 1}, "bogus"),
        ({"muscle": {"unit": 1, "colour": "red"}}, "colour"),
        ({"muscle": {"unit": 0}}, "got 0"),
        ({"muscle": {"unit": 3}}, "got 3"),
        ({"muscle": {"unit": 1.0}}, "got 1.0"),
        ({"muscle": {}}, "got None"),
        ({"muscle": {"unit": 1, "kind": "melt"}}, "'melt'"),
        ({"muscle": {"unit": 1, "size": -1}}, "got -1"),
        ({"muscle": {"unit": 1, "size": math.nan}}, "got nan"),
        ({"muscle": {"unit": 1, "onset_s": (0.3, 0.1)}}, r"\(0.3, 0.1\)"),
        ({"muscle": {"unit": 1, "onset_s": -0.1}}, "got -0.1"),
        ({"muscle": {"unit": 1, "onset_s": math.inf}}, "got inf"),
        ({"supply_droop": 0}, "got 0"),
        ({"supply_droop": (0.9, 0.8)}, r"\(0.9, 0.8\)"),
        ({"payload": {"factor": "x"}}, "got 'x'"),
        ({"payload": {"time_s": -1}}, "got -1"),
        ({"payload": {"mass": 1}}, "mass"),
        ({"sensor_bias": {"angle_rad": (1, 2, 3)}}, r"\(1, 2, 3\)"),
        ({"sensor_bias": {"roll": 1}}, "roll"),
        ({"valve": {"flow_factor": 0}}, "got 0"),
        ({"valve": {"hysteresis_factor": -1}}, "got -1"),
        ({"valve": {"leak": 1}}, "leak"),
        (5, "got 5"),
        (["burst_unit1"], "burst_unit1"),
    ],
)
@pytest.mark.parametrize("env_id", IDS)
def test_bad_fault_specs_are_refused_at_make_time(env_id, faults, message):
    with pytest.raises(ValueError, match=message):
        gym.make(env_id, faults=faults)
    with pytest.raises(ValueError, match=message):
        parse_faults(faults, 2)


@pytest.mark.parametrize("faults", [{"payload": 1.2}, {"muscle": 1}, {"sensor_bias": 0.005}, {"valve": 0.5},
                                    {"payload": {"factor": (None, 1.2)}}])
def test_non_dict_fault_sub_specs_are_a_value_error(faults):
    with pytest.raises(ValueError, match="faults"):
        parse_faults(faults, 2)


def test_a_unit_valid_for_three_units():
    assert parse_faults({"muscle": {"unit": 3}}, 3).muscle_unit == 2
    env = gym.make(MVS, units=3, dtheta_deg=RISE, mass_kg=HEAVY, action_mode="residual",
                   faults={"muscle": {"unit": 3, "kind": "burst", "skip": True}})
    _, _, steps = episode(env)
    assert all(s[4]["valve_command_v"][2] == -10.0 for s in steps)
    env.close()
