"""The per-task k_th table (orv_gym.yardsticks.table): interpolation on hand-made curves, files, the policy."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from helpers import cross_machine_rel_tolerance

import orv_gym  # noqa: F401  (registers the envs)
from orv_gym.yardsticks.kth_sweep import action_of_kth, kth_of_action, rollout_constant_kth
from orv_gym.yardsticks.table import KthTable, KthTablePolicy, TableError, guarded, shipped_table_path

ROOT = Path(__file__).resolve().parents[1]
KTH = np.array([0.4, 0.5, 0.6, 0.7, 0.8])


def hand_table(curves: dict[tuple[int, int], list[float]], scheme: str = "mean", guard: float = 0.0) -> KthTable:
    """A 2 x 2 table (rises 20, 40 deg; masses 1, 2 kg) whose objective at the env's weights is ``curves``.

    The curves are put into the IAE (objective = 100 IAE with no energy and no failure), so that each
    corner's objective is exactly the list given.
    """
    iae = np.zeros((2, 2, len(KTH)))
    for (i, j), c in curves.items():
        iae[i, j] = np.asarray(c) / 100.0
    zeros = np.zeros_like(iae)
    return KthTable(valve="orv", units=2, version="v1", rises_deg=np.array([20.0, 40.0]),
                    masses_kg=np.array([1.0, 2.0]), kth=KTH.copy(), iae=iae, energy_supply_j=zeros,
                    work_j=zeros + 1.0, energy_in_j=zeros + 2.0, failed=np.zeros_like(iae, dtype=bool),
                    scheme=scheme, guard=guard)


# corner (0, 0) is best at k 0.8 but falls off a cliff below 0.7; the others are best at 0.5, flat above
CURVES = {
    (0, 0): [9.0, 9.0, 9.0, 1.2, 1.0],
    (0, 1): [2.0, 1.0, 1.1, 1.1, 1.1],
    (1, 0): [2.0, 1.0, 1.1, 1.1, 1.1],
    (1, 1): [2.0, 1.0, 1.1, 1.1, 1.1],
}


def test_corner_weights_bilinear_and_clamped():
    t = hand_table(CURVES)
    w = {(i, j): v for i, j, v in t.corners(25.0, 1.5)}  # a quarter of the way in rise, half in mass
    assert w == pytest.approx({(0, 0): 0.375, (0, 1): 0.375, (1, 0): 0.125, (1, 1): 0.125})
    assert t.corners(10.0, 0.5) == [(0, 0, 1.0)]  # clamped onto the grid's corner
    assert {(i, j) for i, j, _ in t.corners(50.0, 1.5)} == {(1, 0), (1, 1)}


def test_schemes_on_hand_made_curves():
    # at a grid point every scheme gives that point's best k_th
    for scheme in ("nearest", "mean", "regret", "minimax"):
        assert hand_table(CURVES, scheme).choose(20.0, 1.0) == 0.8
        assert hand_table(CURVES, scheme).choose(40.0, 2.0) == 0.5
    # near corner (0, 0): weights 0.81, 0.09, 0.09, 0.01
    task = (22.0, 1.1)
    assert hand_table(CURVES, "nearest").choose(*task) == 0.8
    # mean: 0.81 * J00 + 0.19 * J_other -> k 0.8 gives 0.81 + 0.209 = 1.019; k 0.7: 0.972 + 0.209 = 1.181
    assert hand_table(CURVES, "mean").choose(*task) == 0.8
    # minimax over the relative regrets r00 = [8, 8, 8, 0.2, 0], r_other = [1, 0, 0.1, 0.1, 0.1]: 0.8 (max 0.1)
    assert hand_table(CURVES, "minimax").choose(*task) == 0.8
    # in the middle every corner weighs 0.25
    mid = (30.0, 1.5)
    # regret at k: 0.25 * r00(k) + 0.75 * r_other(k); r00 = [8, 8, 8, 0.2, 0], r_other = [1, 0, 0.1, 0.1, 0.1]
    # -> k 0.4: 2.75, 0.5: 2.0, 0.6: 2.075, 0.7: 0.125, 0.8: 0.075: k 0.8
    assert hand_table(CURVES, "regret").choose(*mid) == 0.8


def test_guard_moves_off_the_cliff():
    # corner (0, 0)'s best (0.8) sits next to a cliff at 0.7 only if we widen it: guard 0.1 takes each k's
    # worst neighbour, so 0.7 reads 9.0 and 0.8 reads 1.2 at corner (0, 0); the others are flat
    curve = np.array(CURVES[(0, 0)])
    assert guarded(curve, KTH, 0.1).tolist() == [9.0, 9.0, 9.0, 9.0, 1.2]
    assert guarded(curve, KTH, 0.0).tolist() == curve.tolist()
    cliff = {k: [1.5, 1.5, 1.5, 1.2, 1.2] for k in CURVES}
    cliff[(0, 0)] = [9.0, 9.0, 1.0, 9.0, 9.0]  # a narrow well at 0.6
    # without a guard the mean near corner (0, 0) (weight 0.81) picks the well: 0.81 + 0.19 x 1.5 at 0.6;
    # with it, the well reads as its rims (9 everywhere) and the others' guarded curve [1.5, 1.5, 1.5, 1.5, 1.2]
    # decides: 0.8
    assert hand_table(cliff, "mean").choose(22.0, 1.1) == 0.6
    assert hand_table(cliff, "mean", guard=0.1).choose(22.0, 1.1) == 0.8


def test_energy_weight_family_changes_the_choice():
    t = hand_table({(i, j): [1.0, 1.0, 1.0, 1.0, 1.0] for i in (0, 1) for j in (0, 1)})
    energy = np.broadcast_to(np.array([5.0, 4.0, 3.0, 2.0, 1.0]), t.iae.shape).copy()
    t = replace(t, iae=t.iae + np.linspace(0, 0.001, 5), energy_supply_j=energy)
    assert t.choose(30.0, 1.5, energy_weight=0.0) == 0.4  # tracking only: lowest IAE at 0.4
    assert t.choose(30.0, 1.5, energy_weight=1.0) == 0.8  # energy dominates: least energy at 0.8


def test_file_round_trip_and_bad_files(tmp_path):
    t = hand_table(CURVES, "regret", guard=0.01)
    path = t.save(tmp_path / "t.npz")
    back = KthTable.load(path)
    assert back.scheme == "regret" and back.guard == 0.01 and back.valve == "orv"
    np.testing.assert_array_equal(back.iae, t.iae)
    with pytest.raises(TableError, match="no k_th table file"):
        KthTable.load(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_text("not a table")
    with pytest.raises(TableError, match="is not a k_th table file"):
        KthTable.load(tmp_path / "junk.npz")
    bad = t.iae.copy()
    bad[1, 0, 2] = np.nan
    with pytest.raises(TableError, match=r"non-finite value at rise 40.0 deg, mass 1.0 kg, k_th 0.6"):
        replace(t, iae=bad)
    with pytest.raises(TableError, match="valve must be one of"):
        replace(t, valve="xyz")
    with pytest.raises(TableError, match="tuned on the ORV, not the MVS"):
        t.check_for("mvs", 2)
    with pytest.raises(TableError, match="tuned for 2 muscles, the env has 3"):
        t.check_for("orv", 3)
    with pytest.raises(TableError, match="dtheta_deg must be a finite number > 0, got nan"):
        t.choose(float("nan"), 1.0)


def test_threshold_action_is_the_baseline_at_that_kth():
    """A constant threshold action runs the baseline at its k_th: the env's residual mode at kth, bit for bit."""
    for k in (0.55, 0.9):
        a = action_of_kth(k)
        assert kth_of_action(a) == pytest.approx(k, abs=1e-7)
    k = float(kth_of_action(action_of_kth(0.9)))
    swept = rollout_constant_kth("orv", 27.0, 1.7, [0.9])
    env = gym.make("orv_gym/ORVArm-v1", action_mode="residual", kth=k)
    env.reset(seed=0, options={"dtheta_deg": 27.0, "mass_kg": 1.7})
    total, done = 0.0, False
    while not done:
        _o, r, te, tr, _i = env.step(np.zeros(1, dtype=np.float32))
        total, done = total + r, te or tr
    assert total == swept.episode_return[0]
    with pytest.raises(ValueError, match=r"k_th must be finite and in \[0.4, 1.0\]"):
        action_of_kth(0.2)


def test_policy_refuses_wrong_env():
    t = hand_table(CURVES)
    with pytest.raises(TableError, match="acts in action_mode='threshold'"):
        KthTablePolicy.from_env(gym.make("orv_gym/ORVArm-v1"), t)
    with pytest.raises(TableError, match="tuned on the ORV, not the MVS"):
        KthTablePolicy.from_env(gym.make("orv_gym/MVSArm-v1", action_mode="threshold"), t)
    policy = KthTablePolicy.from_env(gym.make("orv_gym/ORVArm-v1", action_mode="threshold"), t)
    with pytest.raises(TableError, match="non-finite"):
        policy.predict(np.full(21, np.nan, dtype=np.float32))


@pytest.mark.machine_sensitive
@pytest.mark.parametrize("valve", ["orv", "mvs"])
def test_shipped_table_reproduces_its_report(valve):
    """The shipped table's policy, through gym.make, gets the return its report recorded on a test condition.

    Recorded by benchmarks/kth_table.py (docs/results/yardsticks/kth_table_<valve>_n2.json, sets.test); the
    tolerance is the stated cross-CPU bound of the baseline (benchmarks/results/reproducibility.json).
    """
    report = json.loads((ROOT / "docs/results/yardsticks" / f"kth_table_{valve}_n2.json").read_text())
    test = report["sets"]["test"]
    env = gym.make(f"orv_gym/{valve.upper()}Arm-v1", action_mode="threshold")
    policy = KthTablePolicy.from_env(env)
    assert policy.table.scheme == report["scheme"]
    tol = cross_machine_rel_tolerance("baseline")
    for index in (0, 7):  # the reference case and one test condition
        rise, mass = test["conditions"][index]
        obs, _ = env.reset(seed=3, options={"dtheta_deg": rise, "mass_kg": mass})
        total, done = 0.0, False
        while not done:
            action, _ = policy.predict(obs)
            obs, r, te, tr, _ = env.step(action)
            total, done = total + r, te or tr
        assert policy.kth_for(rise, mass) == pytest.approx(test["table"]["kth"][index], abs=1e-9)
        assert total == pytest.approx(test["table"]["per_condition_return"][index], rel=tol)
    assert shipped_table_path(valve).is_file()


def test_evaluate_scores_the_table_end_to_end(tmp_path):
    """evaluate.py runs `baseline:kth=table` on both valves: its rows carry the table's k_th and return."""
    import csv

    from orv_gym.cli.evaluate import main

    out = tmp_path / "eval"
    assert main(["--policies", "baseline:kth=table,baseline:kth=table,weight=0.03", "--dtheta", "27",
                 "--mass", "1.9", "--no-progress", "--workers", "1", "--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "results.csv")))
    for valve in ("orv", "mvs"):
        report = json.loads((ROOT / "docs/results/yardsticks" / f"kth_table_{valve}_n2.json").read_text())
        test = report["sets"]["test"]
        index = [tuple(c) for c in test["conditions"]].index((27.0, 1.9))
        (row,) = [r for r in rows if r["valve"] == valve and r["policy"] == "baseline:kth=table"]
        assert row["kind"] == "table" and row["action_mode"] == "threshold"
        assert float(row["kth"]) == pytest.approx(test["table"]["kth"][index], abs=1e-9)
        assert float(row["episode_return"]) == pytest.approx(test["table"]["per_condition_return"][index],
                                                             rel=cross_machine_rel_tolerance("baseline"))
        # the family member for a 30x energy weight picks a k_th of its own from the same curves
        (heavy,) = [r for r in rows if r["valve"] == valve and r["policy"] == "baseline:kth=table,weight=0.03"]
        table = KthTable.load(shipped_table_path(valve))
        assert float(heavy["kth"]) == pytest.approx(table.choose(27.0, 1.9, energy_weight=0.03), abs=1e-9)


@pytest.mark.parametrize("spec, message", [
    ("baseline:kth=0.9,weight=0.1", "weight go with kth=table only"),
    ("baseline:kth=table,weight=x", "energy weight 'x' is not a number"),
    ("baseline:kth=table,weight=-1", "energy weight must be a finite number >= 0"),
    ("baseline:kth=table,table=/no/such/table.npz", "no k_th table file at '/no/such/table.npz'"),
])
def test_bad_table_specs_are_named(spec, message, capsys):
    from orv_gym.cli.evaluate import main

    with pytest.raises(SystemExit) as exit_info:
        main(["--policies", spec, "--valves", "orv", "--dtheta", "27", "--mass", "1.9", "--no-progress",
              "--out", "/tmp/orv_gym_never_written"])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_a_table_of_the_other_valve_is_refused(capsys):
    from orv_gym.cli.evaluate import main

    with pytest.raises(SystemExit):
        main(["--policies", f"baseline:kth=table,table={shipped_table_path('mvs')}", "--valves", "orv",
              "--dtheta", "27", "--mass", "1.9", "--no-progress", "--out", "/tmp/orv_gym_never_written"])
    assert "tuned on the MVS, not the ORV" in capsys.readouterr().err


# ---------------------------------------------------------------------------- the env's kth="table" baseline
def _episode_return(env, policy=None, options=None) -> float:
    obs, _ = env.reset(seed=0, options=options)
    total, done = 0.0, False
    while not done:
        action = policy.predict(obs)[0] if policy is not None else np.zeros(env.action_space.shape, np.float32)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += reward
        done = terminated or truncated
    return total


@pytest.mark.parametrize("valve", ["orv", "mvs"])
def test_residual_on_the_table_with_a_zero_action_is_the_table(valve):
    """kth="table": the baseline under a residual policy takes the table's k_th, so a zero action runs the table."""
    name = "ORVArm" if valve == "orv" else "MVSArm"
    options = {"dtheta_deg": 33.0, "mass_kg": 1.7}
    residual = gym.make(f"orv_gym/{name}-v1", action_mode="residual", kth="table", agent_dt=0.005)
    threshold = gym.make(f"orv_gym/{name}-v1", action_mode="threshold", agent_dt=0.005)
    table = KthTablePolicy.from_env(threshold)
    assert _episode_return(residual, options=options) == _episode_return(threshold, table, options)
    assert residual.unwrapped.episode_kth == table.kth_for(33.0, 1.7)
    assert residual.action_space.env_settings["kth"] == "table"


def test_kth_table_needs_the_residual_mode_and_a_known_word():
    with pytest.raises(ValueError, match="kth='table' needs action_mode='residual', got 'threshold'"):
        gym.make("orv_gym/ORVArm-v1", action_mode="threshold", kth="table")
    with pytest.raises(ValueError, match="kth must be in \\(0, 1\\] or 'table', got 'tabel'"):
        gym.make("orv_gym/ORVArm-v1", action_mode="residual", kth="tabel")


def test_kth_table_is_drawn_per_episode_in_the_batched_env():
    """Each sub-env of the batched env picks its own episode's k_th from the table."""
    vec = gym.make_vec("orv_gym/MVSArm-v1", num_envs=3, action_mode="residual", kth="table", agent_dt=0.005)
    _, info = vec.reset(seed=4)
    table = KthTable.load(shipped_table_path("mvs", 2))
    expected = [table.choose(r, m) for r, m in zip(info["task_dtheta_deg"], info["task_mass_kg"])]
    assert info["kth"].tolist() == expected
    vec.close()
