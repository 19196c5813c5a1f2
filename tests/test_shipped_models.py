"""The shipped learned policies (agents/models/) reproduce the committed results (docs/results/learned/)."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import pytest
from helpers import cross_machine_rel_tolerance

from orv_gym import evaluation
from orv_gym.envs.base import ROBUST_OBS_NOISE, ROBUST_RANDOMIZE

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "agents" / "models"
RESULTS = ROOT / "docs" / "results" / "learned"
# two held-out test conditions: a one-muscle rise and a recruiting one
CONDITIONS = ((22.0, 1.5), (38.0, 2.1))


# the evaluations whose shipped groups are checked, with two of their test conditions each: the test grid's,
# the robustness one's (where the randomized-plant schedules are scored; its "grid" rows are the nominal
# plant) and the bundles of three's
EVALUATIONS = {
    RESULTS: CONDITIONS,
    RESULTS / "robustness": CONDITIONS,
    RESULTS / "units3": ((22.0, 1.95), (38.0, 3.15)),
}


def _recorded(folder: Path) -> dict[tuple[str, str, float, float], float]:
    with open(folder / "results.csv", newline="") as f:
        return {(r["policy"], r["valve"], float(r["dtheta_deg"]), float(r["mass_kg"])): float(r["iae"])
                for r in csv.DictReader(f) if r["experiment"] == "grid"}


def _median_seeds() -> list[tuple[str, str, str, Path]]:
    """(seeds root, valve, median seed label, evaluation folder) of every shipped group of the committed
    over-seeds statistics, each from the first evaluation that scores it."""
    out, seen = [], set()
    for folder in EVALUATIONS:
        for g in json.loads((folder / "over_seeds.json").read_text())["groups"]:
            if g["group"] not in seen and (MODELS / g["group"]).is_dir():
                seen.add(g["group"])
                out.append((g["group"], g["valve"], g["median_seed_policy"], folder))
    return out


def test_every_shipped_group_is_scored_by_a_committed_evaluation():
    scored = {group for group, *_ in _median_seeds()}
    shipped = {p.parent.name for p in MODELS.glob("*/seeds.json")}
    assert shipped <= scored, sorted(shipped - scored)


@pytest.mark.machine_sensitive
@pytest.mark.parametrize("group,valve,label,folder", _median_seeds(), ids=lambda x: getattr(x, "name", x))
def test_a_shipped_median_seed_reproduces_its_recorded_iae(group, valve, label, folder):
    pytest.importorskip("stable_baselines3")
    recorded = _recorded(folder)
    specs = {s.label: s for s in evaluation.parse_policies(str(MODELS / group))}
    spec = specs[label]
    conditions = EVALUATIONS[folder]
    job = evaluation.Job(spec, valve, tuple(evaluation.Condition(r, m) for r, m in conditions))
    rows = evaluation.run_job(job).rows
    for row, (rise, mass) in zip(rows, conditions):
        # recorded on another machine: the measured cross-CPU bound of this kind of policy
        # (benchmarks/reproducibility.py -> benchmarks/results/reproducibility.json, "bounds")
        rel = cross_machine_rel_tolerance(f"learned_{row['action_mode']}")
        assert row["iae"] == pytest.approx(recorded[(label, valve, rise, mass)], rel=rel, abs=0.0), (label, rise)


def test_every_shipped_seed_has_its_model_statistics_and_curve():
    roots = sorted(p.parent for p in MODELS.glob("*/seeds.json"))
    assert roots, "no shipped models"
    total = 0
    for root in roots:
        for run in sorted(root.glob("seed_*")):
            for name in ("config.json", "model.zip", "vecnormalize.pkl", "eval/tracking.json"):
                assert (run / name).is_file(), run / name
            total += sum(p.stat().st_size for p in run.rglob("*") if p.is_file())
    assert total < 50e6  # the repository stays small


def test_the_training_script_uses_the_robustness_setting_of_the_package():
    script = (ROOT / "agents" / "train_learned.sh").read_text()
    robust = json.loads(re.search(r"robust='(\{.*\})'", script).group(1))
    assert {k: tuple(v) for k, v in robust["randomize"].items()} == ROBUST_RANDOMIZE
    assert robust["obs_noise"] == ROBUST_OBS_NOISE
