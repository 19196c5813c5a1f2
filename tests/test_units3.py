"""Bundles of three muscles through the whole pipeline: env modes, per-stage thresholds, train.py, evaluate.py."""

from __future__ import annotations

import csv
import json

import gymnasium as gym
import numpy as np
import pytest
from helpers import IDS, ORV

from orv_gym.cli import evaluate, train
from orv_gym.envs.base import THRESHOLD_KTH_MIN
from orv_gym.tasks import (
    GRIDS,
    UNITS3_MASS_RANGE_KG,
    UNITS3_VALIDATION_CONDITIONS,
    VALIDATION_CONDITIONS,
    validation_conditions,
)

HEAVY = {"dtheta_deg": 45.0, "mass_kg": 2.0}  # starts on muscle 1, recruits muscles 2 and 3 during the rise


def action_for(kth: float) -> np.ndarray:
    """The threshold-mode action that sets ``kth`` (the env maps [-1, 1] onto [THRESHOLD_KTH_MIN, 1])."""
    return np.array([2.0 * (kth - THRESHOLD_KTH_MIN) / (1.0 - THRESHOLD_KTH_MIN) - 1.0], dtype=np.float32)


def episode(env, policy):
    """The infos of one episode on the heavy condition; ``policy(obs) -> action``."""
    obs, info = env.reset(seed=0, options=HEAVY)
    infos = [info]
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        infos.append(info)
        if terminated or truncated:
            return infos


@pytest.mark.parametrize("env_id", IDS)
def test_threshold_mode_constant_action_is_the_fixed_baseline_with_three_muscles(env_id):
    kth = 0.7
    fixed = episode(gym.make(env_id, units=3, action_mode="residual", kth=kth),
                    lambda obs: np.zeros(1 if env_id == ORV else 3, dtype=np.float32))
    learned = episode(gym.make(env_id, units=3, action_mode="threshold"), lambda obs: action_for(kth))
    assert [i["status_code"] for i in learned] == [i["status_code"] for i in fixed]
    assert fixed[0]["recruitment_state"] == 1 and max(i["recruitment_state"] for i in fixed) == 3
    primed = {int(i["recruitment_state"]) for i in fixed if i["priming"]}
    assert primed == {1, 2}  # both stages prime their next muscle
    iae = [sum(i["step_iae_rad_s"] for i in run[1:]) for run in (fixed, learned)]
    assert iae[1] == pytest.approx(iae[0], rel=1e-9)
    assert all(i["kth"] == pytest.approx(kth) for i in learned[1:])


@pytest.mark.parametrize("env_id", IDS)
def test_one_shared_threshold_gives_per_stage_thresholds_to_a_state_feedback_policy(env_id):
    """The design choice for n >= 3 (docs/model.md, section 13): the policy reads the recruitment state and
    sets each stage's threshold itself; at a 1 ms agent period each stage gets exactly the threshold chosen for it."""

    def run(stage_kth):
        env = gym.make(env_id, units=3, action_mode="threshold")
        i_rec = env.unwrapped.obs_layout.recruitment
        return episode(env, lambda obs: action_for(stage_kth[int(round(float(obs[i_rec]) * 3))]))

    early, late = run({1: 0.8, 2: 0.5, 3: 1.0}), run({1: 0.8, 2: 0.95, 3: 1.0})
    first_two = next(k for k, i in enumerate(early) if i["recruitment_state"] == 2)
    # the same stage-1 threshold: the same episode, bit for bit, until the second stage starts
    for a, b in zip(early[:first_two], late[:first_two]):
        assert a["angle_rad"] == b["angle_rad"] and a["priming"] == b["priming"]
    for run_infos, kth in ((early, 0.5), (late, 0.95)):
        in_two = [i for i in run_infos[first_two + 1:] if i["recruitment_state"] == 2]
        assert in_two and all(i["kth"] == pytest.approx(kth) for i in in_two)
        assert not any(i["priming"] for i in run_infos if i["recruitment_state"] == 3)  # no fourth muscle

    def onset(infos):
        return next(k for k, i in enumerate(infos) if i["recruitment_state"] == 2 and i["priming"])

    # the lower stage-2 threshold primes muscle 3 earlier (p_req >= (1 + k_th) P_s comes sooner)
    assert onset(early) < onset(late)


def test_units3_task_sets_are_disjoint_and_inside_the_range():
    bench = {(r, m) for r in GRIDS["benchmark_units3"][0] for m in GRIDS["benchmark_units3"][1]}
    test = {(r, m) for r in GRIDS["test_units3"][0] for m in GRIDS["test_units3"][1]}
    val = set(UNITS3_VALIDATION_CONDITIONS)
    assert not (bench & test) and not (bench & val) and not (test & val)
    lo, hi = UNITS3_MASS_RANGE_KG
    assert all(lo <= m <= hi for _, m in bench | test | val)
    assert validation_conditions(3) == UNITS3_VALIDATION_CONDITIONS
    assert validation_conditions(2) == validation_conditions(5) == VALIDATION_CONDITIONS


TINY = """
default:
  ppo: {n_steps: 32, batch_size: 32, n_epochs: 1, normalize: true, policy_kwargs: {net_arch: [8]},
        env_kwargs: {action_mode: threshold, agent_dt: 0.005}}
"""


def test_train_and_evaluate_a_bundle_of_three(tmp_path, capsys):
    hp = tmp_path / "tiny.yml"
    hp.write_text(TINY)
    run = tmp_path / "orv3"
    kwargs = json.dumps({"units": 3, "mass_kg": list(UNITS3_MASS_RANGE_KG)})
    code = train.main(["--env", ORV, "--algo", "ppo", "--timesteps", "64", "--n-envs", "2", "--vec-env", "batched",
                       "--hyperparams", str(hp), "--env-kwargs", kwargs, "--out", str(run), "--eval-freq", "64",
                       "--save-freq", "0", "--no-progress"])
    assert code == 0
    config = json.loads((run / "config.json").read_text())
    assert config["env_kwargs"]["units"] == 3
    # the periodic evaluation runs on the bundle of three's validation set
    assert [(c["dtheta_deg"], c["mass_kg"]) for c in config["eval_conditions"]] == list(UNITS3_VALIDATION_CONDITIONS)
    # evaluate.py takes the bundle size from the run (the baselines follow it), with the frontier on
    out = tmp_path / "eval"
    code = evaluate.main(["--policies", f"baseline,{run}", "--valves", "orv", "--dtheta", "30", "--mass", "4.0",
                          "--frontier-kth", "0.7", "--out", str(out), "--no-progress", "--workers", "1"])
    assert code == 0
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["units"] for r in rows} == {"3"} and {r["policy"] for r in rows} >= {"baseline", "orv3"}
    assert json.loads((out / "frontier.json").read_text())["units"] == 3
    # a two-muscle baseline next to a three-muscle policy is refused, naming both
    capsys.readouterr()
    with pytest.raises(SystemExit):
        evaluate.main(["--policies", str(run), "--units", "2", "--valves", "orv", "--dtheta", "30", "--mass", "4",
                       "--out", str(tmp_path / "bad"), "--no-progress"])
    err = capsys.readouterr().err
    assert "units = 3" in err and "--units" in err
    assert not (tmp_path / "bad").exists()


def test_evaluate_baselines_with_units_for_both_valves(tmp_path):
    out = tmp_path / "out"
    code = evaluate.main(["--units", "3", "--dtheta", "45", "--mass", "2.0", "--frontier-kth", "0.6", "--out",
                          str(out), "--no-progress", "--workers", "1"])
    assert code == 0
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {(r["valve"], r["units"]) for r in rows} == {("orv", "3"), ("mvs", "3")}
    for r in rows:
        assert len(json.loads("[" + r["recruit_angles_deg"].replace(";", ",") + "]")) == 2  # muscles 2 and 3
    frontier = json.loads((out / "frontier.json").read_text())
    assert frontier["units"] == 3 and set(frontier["valves"]) == {"orv", "mvs"}
    assert (out / "frontier_orv.png").is_file() and (out / "frontier_mvs.png").is_file()


def test_units_option_errors(tmp_path, capsys):
    for argv, message in ((["--units", "1"], "--units"), (["--units", "3", "--study", "paper"], "--units")):
        with pytest.raises(SystemExit):
            evaluate.main([*argv, "--dtheta", "20", "--mass", "2.2", "--out", str(tmp_path / "o")])
        assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()

