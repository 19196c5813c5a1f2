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

SEED_PREFIX = "/seed_"
BOOTSTRAP_REPS = 2000


def group_of(label: str) -> tuple[str, int] | None:
    """``("ROOT", N)`` for a seed's label ``ROOT/seed_<N>`` (any model-file suffix after it), else None."""
    head, sep, tail = label.partition(SEED_PREFIX)
    if not sep:
        return None
    digits = tail.split("/", 1)[0].split("#", 1)[0]
    return (head, int(digits)) if digits.isdigit() else None


def _condition(r: Mapping[str, Any]) -> tuple[float, float]:
    return float(r["dtheta_deg"]), float(r["mass_kg"])


def _number(v: Any) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return math.nan
    return x


def _ci(values: Sequence[float]) -> tuple[float, list[float]]:
    a = np.asarray(values, dtype=float)[:, None]
    lo, hi = stratified_bootstrap_ci(a, reps=BOOTSTRAP_REPS, seed=0)
    return iqm(a), [lo, hi]


def seed_groups(rows: Sequence[dict], references: Mapping[str, str]) -> list[dict[str, Any]]:
    """One entry per (group, valve) with at least one seed; ``references``: valve -> reference policy label."""
    groups: dict[tuple[str, str], list[tuple[int, str]]] = {}
    for policy, valve in policy_valve_pairs(rows):
        g = group_of(policy)
        if g is not None:
            groups.setdefault((g[0], valve), []).append((g[1], policy))
    out = []
    for (group, valve), seeds in groups.items():
        ref_label = references.get(valve)
        ref = {_condition(r): r for r in rows if r["policy"] == ref_label and r["valve"] == valve}
        if not ref:
            continue
        per_seed = []
        for seed, policy in sorted(seeds):
            sel = [r for r in rows if r["policy"] == policy and r["valve"] == valve and _condition(r) in ref]
            if not sel:
                continue
            iae = np.array([_number(r["iae"]) for r in sel])
            ref_iae = np.array([_number(ref[_condition(r)]["iae"]) for r in sel])
            eff = np.array([_number(r["efficiency"]) for r in sel])
            ref_eff = np.array([_number(ref[_condition(r)]["efficiency"]) for r in sel])
            both = np.isfinite(eff) & np.isfinite(ref_eff)
            per_seed.append({
                "seed": seed, "policy": policy, "conditions": len(sel),
                "failures": sum(r["status"] != "ok" for r in sel),
                "mean_iae": float(iae.mean()), "iae_ratio": float(iae.mean() / ref_iae.mean()),
                "mean_efficiency": float(eff[np.isfinite(eff)].mean()) if np.isfinite(eff).any() else math.nan,
                "efficiency_diff": float(eff[both].mean() - ref_eff[both].mean()) if both.any() else math.nan,
                "condition_ratios": {f"{d:g}/{m:g}": float(a / b) for (d, m), a, b in
                                     zip((_condition(r) for r in sel), iae, ref_iae)},
            })
        if not per_seed:
            continue
        ratios = [s["iae_ratio"] for s in per_seed]
        order = np.argsort(ratios, kind="stable")
        median_seed = per_seed[int(order[(len(order) - 1) // 2])]
        keys = sorted(set.intersection(*(set(s["condition_ratios"]) for s in per_seed)))
        by_condition = {k: float(np.median([s["condition_ratios"][k] for s in per_seed])) for k in keys}
        worst_key = max(by_condition, key=lambda k: by_condition[k]) if by_condition else None
        ratio_iqm, ratio_ci = _ci(ratios)
        eff_iqm, eff_ci = _ci([s["efficiency_diff"] for s in per_seed])
        ref_rows = list(ref.values())
        out.append({
            "group": group, "valve": valve, "reference": ref_label, "seeds": [s["seed"] for s in per_seed],
            "reference_mean_iae": float(np.mean([_number(r["iae"]) for r in ref_rows])),
            "iae_ratio_iqm": ratio_iqm, "iae_ratio_ci95": ratio_ci,
            "efficiency_diff_iqm": eff_iqm, "efficiency_diff_ci95": eff_ci,
            "worst_condition": worst_key, "worst_condition_ratio": by_condition.get(worst_key, math.nan)
            if worst_key else math.nan,
            "worst_seed_condition_ratio": max(max(s["condition_ratios"].values()) for s in per_seed),
            "median_seed": median_seed["seed"], "median_seed_policy": median_seed["policy"],
            "failures": sum(s["failures"] for s in per_seed), "per_seed": per_seed,
            "median_condition_ratios": by_condition,
        })
    return out


def seed_table(groups: Sequence[Mapping[str, Any]]) -> str:
    from .tables import markdown_table

    body = [
        (g["group"], g["valve"].upper(), len(g["seeds"]), g["reference"], fmt(g["reference_mean_iae"]),
         f"{fmt(g['iae_ratio_iqm'], '.3f')} [{fmt(g['iae_ratio_ci95'][0], '.3f')}, "
         f"{fmt(g['iae_ratio_ci95'][1], '.3f')}]",
         f"{fmt(g['efficiency_diff_iqm'], '+.4f')} [{fmt(g['efficiency_diff_ci95'][0], '+.4f')}, "
         f"{fmt(g['efficiency_diff_ci95'][1], '+.4f')}]",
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
    from .tables import markdown_table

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
