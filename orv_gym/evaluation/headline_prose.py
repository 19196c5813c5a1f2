"""The README's prose under its results table, its figures read from the result files and its claims checked.

:func:`readme_prose` fills :data:`PROSE` with the numbers of the
learned-control evaluations (:class:`ProseSources`: ``over_seeds.json`` and
``frontier.json`` of ``docs/results/learned`` and of its ``units3/``), and
checks every claim the words make against the same numbers (both valves meet
the IAE target, the ORV's seeds keep within the per-seed bound, the MVS's do
not, ...). A claim the results no longer support is an
:class:`~.conditions.EvaluationError` naming it, so the prose is reworded
rather than left wrong. :mod:`.headline` writes the text between the README's
``headline-prose`` markers and checks it with the results table.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..text import fmt
from .conditions import EvaluationError

PROSE_START = "<!-- headline-prose:start (python -m orv_gym.evaluation.headline) -->"
PROSE_END = "<!-- headline-prose:end -->"
# the learned-control targets (docs/learned-control.md, "Against the targets"): IAE at matched efficiency, as the
# IQM over the seeds, at most IAE_TARGET x the frontier's; every seed within SEED_BOUND x of the matched baseline
# on every test condition
IAE_TARGET = 0.5
SEED_BOUND = 2.0
# the groups the prose speaks of: the shipped schedules (the README's table), the ORV's seeds trained with the
# env's absolute reward, and the bundles of three muscles
ORV_GROUP, MVS_GROUP, ABSOLUTE_GROUP = "orv_threshold", "mvs_threshold", "orv_threshold_absolute"
UNITS3_GROUPS = {"orv": "orv_threshold_units3", "mvs": "mvs_threshold_units3"}

#: the prose, its figures as ``str.format`` fields (:func:`prose_figures`); its line breaks are the README's
PROSE = """\
*The ORV's baseline over {sweep_kth} `k_th` values on the test grid (its Pareto
frontier in black) and every learned seed (dots; star: each group's IQM
with 95 % CI): the shipped schedule (blue), the same with the absolute
reward, the residual on the table, residual and direct; the MVS's:
`docs/results/learned/frontier_mvs.png`.* The learned `k_th` schedules: both valves meet
the IAE target at matched efficiency (<= {iae_target} x). Every ORV seed is within
{seed_bound} x of the matched baseline on every test condition. For that the ORV's
recipe normalizes the tracking reward per task: with the env's absolute
reward its seeds lost up to {absolute_worst_seed} x on easy one-muscle rises. The MVS misses
that bound (worst seed {mvs_worst_seed} x, on rises at the edge of recruitment). With
three muscles the schedules' gain over the frontier shrinks (IAE at matched
efficiency ORV {orv_units3} x, MVS {mvs_units3} x, {units3_seeds} seeds each), and so does the ORV's edge
over the MVS. What the structure is worth, the targets, every seed and the
figures: [learned control](docs/learned-control.md); faults and randomized
plants: [robustness](docs/robustness.md); the study's parametric studies
reproduced: [reproduction](docs/reproduction.md)."""


def _read_json(path: Path, what: str) -> dict[str, Any]:
    if not path.is_file():
        raise EvaluationError(f"no {what} at {str(path)!r} (written by evaluate.py --frontier with seeds roots)")
    data = json.loads(path.read_text())
    if not isinstance(data, dict):
        raise EvaluationError(f"{str(path)!r} is not a JSON object")
    return data


@dataclass(frozen=True)
class ProseSources:
    """The result files the prose reads: the two-muscle evaluation's and the bundles of three's."""

    over_seeds: Mapping[str, Any]  # docs/results/learned/over_seeds.json
    frontier: Mapping[str, Any]  # docs/results/learned/frontier.json
    units3_over_seeds: Mapping[str, Any]  # docs/results/learned/units3/over_seeds.json
    units3_frontier: Mapping[str, Any]  # docs/results/learned/units3/frontier.json

    @classmethod
    def read(cls, results: Path, units3: Path) -> ProseSources:
        """From the evaluation folders ``results`` (two muscles) and ``units3`` (three)."""
        return cls(_read_json(results / "over_seeds.json", "over-seeds statistics"),
                   _read_json(results / "frontier.json", "baseline frontier"),
                   _read_json(units3 / "over_seeds.json", "over-seeds statistics"),
                   _read_json(units3 / "frontier.json", "baseline frontier"))


def _frontier_of(over_seeds: Mapping[str, Any], name: str) -> Mapping[str, Any]:
    """A group's statistics against the frontier (``groups.group=NAME.frontier``)."""
    group = next((g for g in over_seeds.get("groups", []) if g.get("group") == name), None)
    if group is None or "frontier" not in group:
        raise EvaluationError(f"over_seeds.json has no group {name!r} with frontier statistics")
    return {**group["frontier"], "seeds": group["seeds"]}


def _kth1_iae(frontier: Mapping[str, Any], valve: str) -> float:
    """The valve's mean IAE at ``k_th`` = 1 (``frontier.json``, ``valves.VALVE.points``)."""
    points = frontier["valves"][valve]["points"]
    point = next((p for p in points if p["kth"] == 1.0), None)
    if point is None:
        raise EvaluationError(f"frontier.json has no k_th = 1 point for {valve}")
    return float(point["mean_iae"])


def _claim(holds: bool, says: str, gives: str) -> None:
    if not holds:
        raise EvaluationError(f"the README's prose says {says}, but the result files give {gives}: "
                              "reword PROSE in orv_gym/evaluation/headline_prose.py")


def prose_figures(sources: ProseSources) -> dict[str, str]:
    """The figures :data:`PROSE` shows, formatted as it shows them; EvaluationError if one of its claims fails."""
    ratio = "iae_ratio_matched_efficiency_iqm"
    worst = "worst_seed_matched_condition_ratio"
    orv, mvs = _frontier_of(sources.over_seeds, ORV_GROUP), _frontier_of(sources.over_seeds, MVS_GROUP)
    absolute = _frontier_of(sources.over_seeds, ABSOLUTE_GROUP)
    units3 = {v: _frontier_of(sources.units3_over_seeds, g) for v, g in UNITS3_GROUPS.items()}
    _claim(orv[ratio] <= IAE_TARGET and mvs[ratio] <= IAE_TARGET, f"both valves meet IAE <= {IAE_TARGET:g} x",
           f"ORV {orv[ratio]:.3f} x, MVS {mvs[ratio]:.3f} x")
    _claim(orv[worst] <= SEED_BOUND, f"every ORV seed is within {SEED_BOUND:g} x", f"{orv[worst]:.2f} x")
    _claim(absolute[worst] > SEED_BOUND, f"the absolute reward's ORV seeds exceed {SEED_BOUND:g} x",
           f"{absolute[worst]:.2f} x")
    _claim(mvs[worst] > SEED_BOUND, f"the MVS misses the {SEED_BOUND:g} x bound", f"{mvs[worst]:.2f} x")
    for valve, two in (("orv", orv), ("mvs", mvs)):
        _claim(units3[valve][ratio] > two[ratio], f"the learned gain shrinks with three muscles ({valve.upper()})",
               f"{units3[valve][ratio]:.3f} x against {two[ratio]:.3f} x with two")
    seeds = {len(s["seeds"]) for s in units3.values()}
    _claim(len(seeds) == 1, "the bundles of three have as many seeds on each valve", f"{sorted(seeds)} seeds")
    edge2 = _kth1_iae(sources.frontier, "orv") / _kth1_iae(sources.frontier, "mvs")
    edge3 = _kth1_iae(sources.units3_frontier, "orv") / _kth1_iae(sources.units3_frontier, "mvs")
    _claim(edge3 > edge2, "the ORV's edge over the MVS shrinks with three muscles (IAE at k_th = 1, ORV / MVS)",
           f"{edge2:.2f} x with two muscles, {edge3:.2f} x with three")
    return {
        "sweep_kth": str(len(sources.frontier["sweep_kth"])),
        "iae_target": fmt(IAE_TARGET, "g"), "seed_bound": fmt(SEED_BOUND, "g"),
        "absolute_worst_seed": fmt(absolute[worst], ".1f"), "mvs_worst_seed": fmt(mvs[worst], ".1f"),
        "orv_units3": fmt(units3["orv"][ratio], ".2f"), "mvs_units3": fmt(units3["mvs"][ratio], ".2f"),
        "units3_seeds": str(seeds.pop()),
    }


def readme_prose(sources: ProseSources) -> str:
    """The README's generated prose block, markers included (:data:`PROSE` with :func:`prose_figures`)."""
    return "\n".join([PROSE_START, PROSE.format(**prose_figures(sources)), PROSE_END])
