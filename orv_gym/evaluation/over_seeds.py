"""Statistics of learned policies over training seeds, against a reference baseline (rliable's convention).

A multi-seed root given to ``evaluate.py --policies`` (``ROOT/seeds.json``,
``ROOT/seed_<N>/``) is evaluated seed by seed, each row labelled
``ROOT/seed_<N>``; the rows of one root on one valve are a *group*. For each
group, on the conditions it shares with the valve's reference baseline
(``--reference-kth``, default the corrected ``k_th = 1`` baseline):

* per seed, the **IAE ratio** = mean IAE over the conditions / the
  reference's mean IAE over the same conditions (what "0.7 x the baseline's
  IAE" means), and the **efficiency difference** = mean efficiency minus the
  reference's (over the conditions where both are defined);
* over the seeds, their IQM (:func:`orv_gym.sweeps.stats.iqm`) with a 95 %
  bootstrap confidence interval (seeds resampled with replacement, 2000
  replicates, percentile; :func:`orv_gym.sweeps.stats.stratified_bootstrap_ci`
  with one task);
* the **worst condition ratio**: per condition, the median over the seeds of
  IAE / the reference's IAE, and its largest value over the conditions (also
  the largest single seed-condition ratio);
* the **median seed**: the seed whose IAE ratio is the median of the seeds'
  (the lower middle one for an even count), the one to ship.

With the baseline's ``k_th`` frontier (``evaluate.py --frontier``,
:mod:`.frontier`), per seed also: the **IAE ratio at matched efficiency**,
the **efficiency gain at matched IAE**, whether a baseline point
**dominates** it, and its per-condition IAE over the **matched baseline**'s
(the frontier point at the seed's mean efficiency, interpolated between its
two neighbouring ``k_th`` values on every condition); over the seeds the
IQM and CI of the first two (and of the seeds' mean IAE and efficiency, the
figure's point), the count of dominated seeds and the worst condition ratios
against the matched baseline, as for the reference.

Pure functions of the rows (results.csv's); nothing here reads a model.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..result_rows import policy_valve_pairs
from ..sweeps.stats import iqm, stratified_bootstrap_ci
from ..text import fmt
from .formatting import iqm_ci_text, markdown_table
from .frontier import Frontier, FrontierError, baseline_points
from .row_values import condition_key, number

SEED_PREFIX = "/seed_"
BOOTSTRAP_REPS = 2000


def group_of(label: str) -> tuple[str, int] | None:
    """``("ROOT", N)`` for a seed's label ``ROOT/seed_<N>`` (any model-file suffix after it), else None."""
    head, sep, tail = label.partition(SEED_PREFIX)
    if not sep:
        return None
    digits = tail.split("/", 1)[0].split("#", 1)[0]
    return (head, int(digits)) if digits.isdigit() else None


def _ci(values: Sequence[float]) -> tuple[float, list[float]]:
    a = np.asarray(values, dtype=float)[:, None]
    lo, hi = stratified_bootstrap_ci(a, reps=BOOTSTRAP_REPS, seed=0)
    return iqm(a), [lo, hi]


class _Frontiers:
    """The valves' frontiers on a set of conditions, built once per (valve, conditions) from ``rows``."""

    def __init__(self, rows: Sequence[dict] | None) -> None:
        self.rows = rows
        self._cache: dict[tuple[str, frozenset], Frontier | None] = {}

    def get(self, valve: str, conditions: Sequence[tuple[float, float]]) -> Frontier | None:
        if self.rows is None:
            return None
        key = (valve, frozenset(conditions))
        if key not in self._cache:
            try:
                self._cache[key] = Frontier(baseline_points(self.rows, valve, key[1]))
            except FrontierError:
                self._cache[key] = None
        return self._cache[key]


def against_frontier(frontier: Frontier, mean_iae: float, mean_eff: float,
                     condition_iae: Mapping[tuple[float, float], float]) -> dict[str, Any]:
    """One policy's (seed's) point against the frontier, and its condition ratios against the matched baseline."""
    out = frontier.compare(mean_iae, mean_eff)
    out["matched_condition_ratios"] = {
        f"{d:g}/{m:g}": float(iae / frontier.matched_condition_iae(mean_eff, (d, m)))
        for (d, m), iae in condition_iae.items()}
    return out


def _frontier_summary(per_seed: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Over the seeds: IQM + CI of the frontier metrics, dominated seeds, worst matched-baseline conditions."""
    fr = [s["frontier"] for s in per_seed]
    ratio_iqm, ratio_ci = _ci([f["iae_ratio_matched_efficiency"] for f in fr])
    gain_iqm, gain_ci = _ci([f["efficiency_gain_matched_iae"] for f in fr])
    iae_iqm, iae_ci = _ci([s["mean_iae"] for s in per_seed])
    eff_iqm, eff_ci = _ci([s["mean_efficiency"] for s in per_seed])
    keys = sorted(set.intersection(*(set(f["matched_condition_ratios"]) for f in fr)))
    by_condition = {k: float(np.median([f["matched_condition_ratios"][k] for f in fr])) for k in keys}
    worst_key = max(by_condition, key=lambda k: by_condition[k]) if by_condition else None
    worst_seed = {s["seed"]: max(s["frontier"]["matched_condition_ratios"].values(), default=math.nan)
                  for s in per_seed}
    return {
        "iae_ratio_matched_efficiency_iqm": ratio_iqm, "iae_ratio_matched_efficiency_ci95": ratio_ci,
        "efficiency_gain_matched_iae_iqm": gain_iqm, "efficiency_gain_matched_iae_ci95": gain_ci,
        "mean_iae_iqm": iae_iqm, "mean_iae_ci95": iae_ci, "mean_efficiency_iqm": eff_iqm,
        "mean_efficiency_ci95": eff_ci,
        "dominated_seeds": [s["seed"] for s in per_seed if s["frontier"]["dominated"]],
        "efficiency_outside_seeds": [s["seed"] for s in per_seed if not s["frontier"]["efficiency_inside"]],
        "iae_outside_seeds": [s["seed"] for s in per_seed if not s["frontier"]["iae_inside"]],
        "median_matched_condition_ratios": by_condition, "worst_matched_condition": worst_key,
        "worst_matched_condition_ratio": by_condition[worst_key] if worst_key else math.nan,
        "worst_seed_matched_condition_ratio": max(worst_seed.values(), default=math.nan),
        "worst_matched_condition_ratio_per_seed": worst_seed,
    }


def seed_groups(rows: Sequence[dict], references: Mapping[str, str],
                frontier_rows: Sequence[dict] | None = None) -> list[dict[str, Any]]:
    """One entry per (group, valve) with at least one seed; ``references``: valve -> reference policy label.

    ``frontier_rows``: the corrected baselines' rows the valves' frontiers are built from
    (:func:`.frontier.frontier_rows`); None: no frontier metrics.
    """
    frontiers = _Frontiers(frontier_rows)
    groups: dict[tuple[str, str], list[tuple[int, str]]] = {}
    for policy, valve in policy_valve_pairs(rows):
        g = group_of(policy)
        if g is not None:
            groups.setdefault((g[0], valve), []).append((g[1], policy))
    out = []
    for (group, valve), seeds in groups.items():
        ref_label = references.get(valve)
        ref = {condition_key(r): r for r in rows if r["policy"] == ref_label and r["valve"] == valve}
        if not ref:
            continue
        per_seed: list[dict[str, Any]] = []
        for seed, policy in sorted(seeds):
            sel = [r for r in rows if r["policy"] == policy and r["valve"] == valve and condition_key(r) in ref]
            if not sel:
                continue
            iae = np.array([number(r["iae"]) for r in sel])
            ref_iae = np.array([number(ref[condition_key(r)]["iae"]) for r in sel])
            eff = np.array([number(r["efficiency"]) for r in sel])
            ref_eff = np.array([number(ref[condition_key(r)]["efficiency"]) for r in sel])
            both = np.isfinite(eff) & np.isfinite(ref_eff)
            keys = [condition_key(r) for r in sel]
            mean_eff = float(eff[np.isfinite(eff)].mean()) if np.isfinite(eff).any() else math.nan
            frontier = frontiers.get(valve, keys)
            per_seed.append({
                "seed": seed, "policy": policy, "conditions": len(sel),
                "failures": sum(r["status"] != "ok" for r in sel),
                "mean_iae": float(iae.mean()), "iae_ratio": float(iae.mean() / ref_iae.mean()),
                "mean_efficiency": mean_eff,
                "efficiency_diff": float(eff[both].mean() - ref_eff[both].mean()) if both.any() else math.nan,
                "condition_ratios": {f"{d:g}/{m:g}": float(a / b) for (d, m), a, b in zip(keys, iae, ref_iae)},
            })
            if frontier is not None:
                per_seed[-1]["frontier"] = against_frontier(frontier, float(iae.mean()), mean_eff,
                                                            dict(zip(keys, map(float, iae))))
        if not per_seed:
            continue
        ratios = [s["iae_ratio"] for s in per_seed]
        order = np.argsort(ratios, kind="stable")
        median_seed = per_seed[int(order[(len(order) - 1) // 2])]
        shared = sorted(set.intersection(*(set(s["condition_ratios"]) for s in per_seed)))
        by_condition = {k: float(np.median([s["condition_ratios"][k] for s in per_seed])) for k in shared}
        worst_key = max(by_condition, key=lambda k: by_condition[k]) if by_condition else None
        ratio_iqm, ratio_ci = _ci(ratios)
        eff_iqm, eff_ci = _ci([s["efficiency_diff"] for s in per_seed])
        ref_rows = list(ref.values())
        out.append({
            "group": group, "valve": valve, "reference": ref_label, "seeds": [s["seed"] for s in per_seed],
            "reference_mean_iae": float(np.mean([number(r["iae"]) for r in ref_rows])),
            "iae_ratio_iqm": ratio_iqm, "iae_ratio_ci95": ratio_ci,
            "efficiency_diff_iqm": eff_iqm, "efficiency_diff_ci95": eff_ci,
            "worst_condition": worst_key, "worst_condition_ratio": by_condition.get(worst_key, math.nan)
            if worst_key else math.nan,
            "worst_seed_condition_ratio": max(max(s["condition_ratios"].values()) for s in per_seed),
            "median_seed": median_seed["seed"], "median_seed_policy": median_seed["policy"],
            "failures": sum(s["failures"] for s in per_seed), "per_seed": per_seed,
            "median_condition_ratios": by_condition,
        })
        if all("frontier" in s for s in per_seed):
            out[-1]["frontier"] = _frontier_summary(per_seed)
    return out


def seed_table(groups: Sequence[Mapping[str, Any]]) -> str:
    body = [
        (g["group"], g["valve"].upper(), len(g["seeds"]), g["reference"], fmt(g["reference_mean_iae"]),
         iqm_ci_text(g, "iae_ratio", ".3f"), iqm_ci_text(g, "efficiency_diff", "+.4f"),
         f"{fmt(g['worst_condition_ratio'], '.2f')} ({g['worst_condition']})",
         fmt(g["worst_seed_condition_ratio"], ".2f"), g["failures"], g["median_seed"])
        for g in groups
    ]
    return markdown_table(
        ("policy (seeds root)", "valve", "seeds", "reference", "reference mean IAE (rad s)",
         "IAE / reference: IQM [95 % CI]", "efficiency - reference: IQM [95 % CI]",
         "worst condition: median-seed ratio (deg/kg)", "worst seed x condition ratio", "failures", "median seed"),
        body)


def per_seed_table(groups: Sequence[Mapping[str, Any]]) -> str:
    body = []
    for g in groups:
        for s in g["per_seed"]:
            worst = max(s["condition_ratios"], key=lambda k: s["condition_ratios"][k])
            body.append((g["group"], g["valve"].upper(), s["seed"], fmt(s["mean_iae"]), fmt(s["iae_ratio"], ".3f"),
                         fmt(s["efficiency_diff"], "+.4f"), f"{fmt(s['condition_ratios'][worst], '.2f')} ({worst})",
                         s["failures"]))
    return markdown_table(("policy", "valve", "seed", "mean IAE (rad s)", "IAE / reference", "efficiency - reference",
                           "worst condition ratio (deg/kg)", "failures"), body)


def seed_section(groups: Sequence[Mapping[str, Any]]) -> str:
    if not groups:
        return ""
    return "\n".join([
        "## Learned policies over seeds", "",
        "Per seed: mean IAE over the conditions / the reference's mean IAE on the same conditions, and mean "
        "efficiency minus the reference's. IQM over the seeds with a 95 % bootstrap CI (seeds resampled, "
        f"{BOOTSTRAP_REPS} replicates, percentile). Worst condition: the largest over the conditions of the "
        "median over the seeds of IAE / the reference's IAE. Numbers in `over_seeds.json`.", "",
        seed_table(groups), "", "### Per seed", "", per_seed_table(groups), "",
    ])


def frontier_seed_table(groups: Sequence[Mapping[str, Any]]) -> str:
    """Per (group, valve) with frontier metrics: IQM [CI] of the matched ratios, dominated seeds, worst conditions."""
    body = []
    for g in groups:
        f = g.get("frontier")
        if f is None:
            continue
        n = len(g["seeds"])
        body.append((
            g["group"], g["valve"].upper(), n,
            iqm_ci_text(f, "iae_ratio_matched_efficiency", ".3f"),
            iqm_ci_text(f, "efficiency_gain_matched_iae", "+.4f"),
            f"{len(f['dominated_seeds'])} / {n}",
            f"{len(f['efficiency_outside_seeds'])} / {len(f['iae_outside_seeds'])}",
            f"{fmt(f['worst_matched_condition_ratio'], '.2f')} ({f['worst_matched_condition']})",
            fmt(f["worst_seed_matched_condition_ratio"], ".2f"),
            iqm_ci_text(g, "iae_ratio", ".3f"),
        ))
    return markdown_table(
        ("policy (seeds root)", "valve", "seeds", "IAE / frontier at matched efficiency: IQM [95 % CI]",
         "efficiency - frontier at matched IAE: IQM [95 % CI]", "dominated seeds",
         "seeds outside the frontier's efficiency / IAE range", "worst condition vs matched baseline: median seed",
         "worst seed x condition vs matched baseline", "IAE / reference: IQM [95 % CI]"), body)


def frontier_per_seed_table(groups: Sequence[Mapping[str, Any]]) -> str:
    body = []
    for g in groups:
        for s in g["per_seed"]:
            f = s.get("frontier")
            if f is None:
                continue
            ratios = f["matched_condition_ratios"]
            worst = max(ratios, key=lambda k: ratios[k]) if ratios else None
            matched = " + ".join(f"{m['weight']:.2f} x {m['kth']:g}" for m in f["matched_baseline"])
            body.append((g["group"], g["valve"].upper(), s["seed"], fmt(s["mean_iae"]),
                         fmt(s["mean_efficiency"], ".4f"),
                         fmt(f["iae_ratio_matched_efficiency"], ".3f") + ("" if f["efficiency_inside"] else " (end)"),
                         fmt(f["efficiency_gain_matched_iae"], "+.4f") + ("" if f["iae_inside"] else " (end)"),
                         ", ".join(f"{k:g}" for k in f["dominated_by_kth"][:3])
                         + (" ..." if len(f["dominated_by_kth"]) > 3 else "") if f["dominated"] else "no",
                         matched, f"{fmt(ratios[worst], '.2f')} ({worst})" if worst else "n/a"))
    return markdown_table(("policy", "valve", "seed", "mean IAE (rad s)", "mean efficiency",
                           "IAE / frontier at matched efficiency", "efficiency - frontier at matched IAE",
                           "dominated by k_th", "matched baseline (weights x k_th)",
                           "worst condition vs matched baseline (deg/kg)"), body)


def frontier_seed_section(groups: Sequence[Mapping[str, Any]]) -> str:
    if not any("frontier" in g for g in groups):
        return ""
    return "\n".join([
        "## Learned policies over seeds against the baseline's frontier", "",
        "Per seed: its mean IAE over the frontier's IAE at the seed's mean efficiency, and its mean efficiency "
        "minus the frontier's efficiency at the seed's mean IAE (the frontier: the corrected baseline's Pareto-"
        "efficient (mean IAE, mean efficiency) points over the k_th sweep, piecewise linear in (efficiency, "
        "log IAE); outside its range the nearer end, marked (end), so no ratio is flattered). Dominated: a "
        "measured baseline point has IAE <= and efficiency >= the seed's. The matched baseline is the frontier "
        "point at the seed's efficiency, the same log-IAE weights on its two neighbouring k_th values applied "
        "per condition; its worst condition ratio is the seed's largest per-condition IAE over it. IQM over "
        f"the seeds with a 95 % bootstrap CI ({BOOTSTRAP_REPS} replicates). The last column repeats the "
        "ratio to the reference baseline. Numbers in `over_seeds.json`.", "",
        frontier_seed_table(groups), "", "### Per seed", "", frontier_per_seed_table(groups), "",
    ])
