"""The README's prose under its results table: generated from the result files, its claims checked against them."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from orv_gym.evaluation import headline, headline_prose
from orv_gym.evaluation.conditions import EvaluationError
from orv_gym.evaluation.headline_prose import PROSE_END, PROSE_START, ProseSources, prose_figures, readme_prose

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "docs" / "results" / "learned"
README = REPO / "README.md"


@pytest.fixture(scope="module")
def sources() -> ProseSources:
    return ProseSources.read(RESULTS, RESULTS / "units3")


def test_the_readme_prose_is_the_one_the_result_files_give(sources):
    text = README.read_text()
    assert text.count(PROSE_START) == 1 and text.count(PROSE_END) == 1, "the README lost its prose markers"
    assert readme_prose(sources) in text, "rerun: python -m orv_gym.evaluation.headline --table-only"
    assert headline.main(["--check", "--results", str(RESULTS), "--readme", str(README),
                          "--models", str(REPO / "agents/models")]) == 0


def test_the_prose_figures_are_read_from_their_files(sources):
    figures = prose_figures(sources)
    groups = {g["group"]: g for g in sources.over_seeds["groups"]}
    units3 = {g["group"]: g for g in sources.units3_over_seeds["groups"]}
    worst = "worst_seed_matched_condition_ratio"
    assert figures["absolute_worst_seed"] == f"{groups['orv_threshold_absolute']['frontier'][worst]:.1f}"
    assert figures["mvs_worst_seed"] == f"{groups['mvs_threshold']['frontier'][worst]:.1f}"
    ratio = units3["orv_threshold_units3"]["frontier"]["iae_ratio_matched_efficiency_iqm"]
    assert figures["orv_units3"] == f"{ratio:.2f}"
    assert figures["sweep_kth"] == str(len(sources.frontier["sweep_kth"]))
    assert figures["units3_seeds"] == str(len(units3["mvs_threshold_units3"]["seeds"]))


def _with(sources: ProseSources, over_seeds: str, group: str, key: str, value: float) -> ProseSources:
    changed = copy.deepcopy(getattr(sources, over_seeds))
    next(g for g in changed["groups"] if g["group"] == group)["frontier"][key] = value
    return ProseSources(**{**vars(sources), over_seeds: changed})


@pytest.mark.parametrize(("over_seeds", "group", "key", "value", "claim"), [
    ("over_seeds", "mvs_threshold", "iae_ratio_matched_efficiency_iqm", 0.6, "both valves meet"),
    ("over_seeds", "orv_threshold", "worst_seed_matched_condition_ratio", 2.5, "every ORV seed is within 2 x"),
    ("over_seeds", "orv_threshold_absolute", "worst_seed_matched_condition_ratio", 1.5, "absolute reward"),
    ("over_seeds", "mvs_threshold", "worst_seed_matched_condition_ratio", 1.9, "the MVS misses"),
    ("units3_over_seeds", "mvs_threshold_units3", "iae_ratio_matched_efficiency_iqm", 0.3, "gain shrinks"),
])
def test_a_claim_the_results_no_longer_support_is_an_error(sources, over_seeds, group, key, value, claim):
    with pytest.raises(EvaluationError, match=f"prose says .*{claim}.*reword PROSE"):
        prose_figures(_with(sources, over_seeds, group, key, value))


def test_the_orvs_edge_claim_is_checked_on_the_kth_1_baselines(sources):
    frontier = copy.deepcopy(sources.units3_frontier)
    mvs = next(p for p in frontier["valves"]["mvs"]["points"] if p["kth"] == 1.0)
    mvs["mean_iae"] *= 10  # the MVS far worse with three muscles: the ORV's edge grows
    with pytest.raises(EvaluationError, match="edge over the MVS shrinks"):
        prose_figures(ProseSources(**{**vars(sources), "units3_frontier": frontier}))


def test_the_generator_rewrites_and_checks_the_prose_block(tmp_path, sources):
    results, units3 = tmp_path / "learned", tmp_path / "learned" / "units3"
    units3.mkdir(parents=True)
    for name in ("over_seeds.json", "frontier.json"):
        (results / name).write_text((RESULTS / name).read_text())
        (units3 / name).write_text((RESULTS / "units3" / name).read_text())
    readme = tmp_path / "README.md"
    readme.write_text(f"a\n{headline.README_START}\nold table\n{headline.README_END}\n\n{PROSE_START}\n"
                      f"The MVS misses that bound (worst seed 9.9 x).\n{PROSE_END}\nb\n")
    common = ["--results", str(results), "--readme", str(readme), "--models", str(REPO / "agents/models")]
    assert headline.main(["--check", *common]) == 1
    assert headline.main(["--table-only", *common]) == 0
    assert headline.main(["--check", *common]) == 0
    text = readme.read_text()
    assert text.startswith("a\n") and text.endswith("\nb\n") and "9.9 x" not in text
    assert readme_prose(sources) in text
    # a changed result file makes the README stale; a missing one is a clear error (exit 2)
    data = json.loads((units3 / "over_seeds.json").read_text())
    next(g for g in data["groups"] if g["group"] == "mvs_threshold_units3")["frontier"][
        "iae_ratio_matched_efficiency_iqm"] = 0.49
    (units3 / "over_seeds.json").write_text(json.dumps(data))
    assert headline.main(["--check", *common]) == 1
    (units3 / "frontier.json").unlink()
    assert headline.main(["--check", *common]) == 2


def test_targets_are_the_learned_control_pages():
    """The prose's target and bound are the ones the learned-control page states."""
    page = (REPO / "docs" / "learned-control.md").read_text()
    assert f"efficiency <= {headline_prose.IAE_TARGET:g} x the frontier's" in " ".join(page.split())
    assert f"every seed within {headline_prose.SEED_BOUND:g} x of the matched baseline" in " ".join(page.split())
