"""The learned-control targets, checked on an evaluation's rows against the per-task table and the bound.

For one valve, one set of conditions and one group of seeds (``{seed: row label}``), with every return
the benchmark's objective (:func:`orv_gym.yardsticks.normalized.row_return`):

* **(a) beats the table**: the IQM over (seed, condition) of the return gain over the table's, with its
  stratified bootstrap 95 % CI; met when the CI's low end is above 0. The moonshot: on every condition the
  seeds' mean return is above the best constant k_th chosen on that condition.
* **(b) no seed much worse anywhere**: per seed, the conditions where it is at least the table (met: all
  but 2 of 20, the same share on other sets) and the largest ratio of its objective (100 IAE + energy
  term + failure) to the table's (met: at most 1.25 on every condition).
* **(c) the gap to the bound**: the IQM of the share of the gap from the table to the valve-command
  bound closed (the evaluation's normalized scores, :mod:`orv_gym.yardsticks.normalized`); met at 0.5,
  moonshot 0.8.
* **(d) efficiency at matched IAE**: per seed, its mean efficiency against the table family's
  (``baseline:kth=table,weight=W``, the table tuned for each energy weight) at the seed's mean IAE,
  linear between the family's points; below the family's lowest IAE, its lowest-IAE point's efficiency
  (the family reaches no lower IAE, so the seed is compared with its most accurate member).
* **(e) a residual beats what it wraps**: a residual group on ``kth="table"`` wraps the table; met when
  every seed's return is above the table's on every condition.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..evaluation.row_values import condition_key
from ..sweeps.stats import iqm_estimate
from .normalized import row_return

Condition = tuple[float, float]
TIE = 1e-12  # returns are rounded to 1e-12 (row_return): closer than this is a tie
MAX_OBJECTIVE_RATIO = 1.25
ALLOWED_WORSE_PER_20 = 2
GAP_TARGET, GAP_MOONSHOT = 0.5, 0.8


def _by_condition(rows: Sequence[Mapping[str, Any]], label: str, valve: str,
                  experiment: str = "grid") -> dict[Condition, Mapping[str, Any]]:
    return {condition_key(r): r for r in rows
            if r["policy"] == label and r["valve"] == valve and r.get("experiment", "grid") == experiment}


def allowed_worse(conditions: int) -> int:
    """Conditions a seed may lose to the table: 2 of 20, the same share (rounded down) on another set."""
    return int(np.floor(ALLOWED_WORSE_PER_20 * conditions / 20.0 + 1e-9))


def efficiency_at(family: Sequence[Mapping[str, Any]], iae: float) -> float | None:
    """The table family's efficiency at mean IAE ``iae``: linear between its points (sorted by IAE)."""
    pts = sorted((float(f["mean_iae"]), float(f["mean_efficiency"])) for f in family)
    if not pts:
        return None
    xs, ys = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
    if iae <= xs[0]:
        return float(ys[0])
    return float(np.interp(iae, xs, ys))


def group_targets(rows: Sequence[Mapping[str, Any]], seeds: Mapping[int, str], valve: str, table_label: str,
                  per_condition_best: Mapping[Condition, float], family: Sequence[Mapping[str, Any]],
                  gap_closed: Mapping[str, Any] | None, residual_on_table: bool, conditions: Sequence[Condition],
                  *, mass_range: tuple[float, float] | None = None, reps: int = 2000,
                  seed: int = 0) -> dict[str, Any]:
    """Targets (a)-(e) of one group on ``conditions`` (see the module docstring).

    ``mass_range``: the task distribution's tip masses; (a) then also gives the mean gain on the conditions
    inside it and on those beyond it.
    """
    table = _by_condition(rows, table_label, valve)
    missing = [c for c in conditions if c not in table]
    if missing:
        raise ValueError(f"the table {table_label!r} has no {valve} row on {len(missing)} conditions, "
                         f"e.g. {missing[0]}")
    r_table = np.array([row_return(table[c]) for c in conditions])
    per_seed: list[dict[str, Any]] = []
    gains: list[np.ndarray] = []
    mean_returns: list[np.ndarray] = []
    for s, label in sorted(seeds.items()):
        mine = _by_condition(rows, label, valve)
        lost = [c for c in conditions if c not in mine]
        if lost:
            raise ValueError(f"seed {s} ({label!r}) has no {valve} row on {len(lost)} conditions, e.g. {lost[0]}")
        r = np.array([row_return(mine[c]) for c in conditions])
        gains.append(r - r_table)
        mean_returns.append(r)
        ratio = r / np.where(r_table != 0, r_table, np.nan)  # both negative: objective over objective
        iae = float(np.mean([float(mine[c]["iae"]) for c in conditions]))
        eff = float(np.mean([float(mine[c]["efficiency"]) for c in conditions]))
        frontier_eff = efficiency_at(family, iae)
        per_seed.append({
            "seed": int(s), "policy": label, "mean_return": float(r.mean()),
            "no_worse_than_table": int(np.sum(r >= r_table - TIE)), "better_than_table": int(np.sum(r > r_table + TIE)),
            "worst_objective_ratio": float(np.nanmax(ratio)),
            "worst_condition": list(conditions[int(np.nanargmax(ratio))]),
            "mean_iae": iae, "mean_efficiency": eff, "table_family_efficiency_at_iae": frontier_eff,
            "efficiency_at_least_table_family": None if frontier_eff is None else bool(eff >= frontier_eff - 1e-12),
        })
    gain = iqm_estimate(np.array(gains), reps=reps, seed=seed).to_dict()
    mean_gain = np.mean(np.array(gains), axis=0)  # per condition, over the seeds
    split: dict[str, Any] = {}
    if mass_range is not None:
        inside = np.array([mass_range[0] - 1e-9 <= c[1] <= mass_range[1] + 1e-9 for c in conditions])
        for name, mask in (("inside_mass_range", inside), ("beyond_mass_range", ~inside)):
            split[name] = {"conditions": int(mask.sum()),
                           "mean_gain": float(mean_gain[mask].mean()) if mask.any() else None}
    n = len(conditions)
    mean_over_seeds = np.mean(np.array(mean_returns), axis=0)
    best = np.array([per_condition_best[c] for c in conditions])
    out: dict[str, Any] = {
        "conditions": n, "seeds": len(per_seed), "table_mean_return": float(r_table.mean()),
        "mean_return_iqm_over_seeds": float(iqm_estimate(np.array([[p["mean_return"]] for p in per_seed]),
                                                        reps=reps, seed=seed).point),
        "a": {"gain_over_table_iqm": gain, "met": bool(gain["ci"][0] > 0),
              "mean_gain_over_table": float(mean_gain.mean()), **split,
              "moonshot_conditions_above_per_condition_best": int(np.sum(mean_over_seeds > best + TIE)),
              "moonshot_met": bool(np.all(mean_over_seeds > best + TIE))},
        "b": {"allowed_worse": allowed_worse(n), "max_objective_ratio": MAX_OBJECTIVE_RATIO,
              "met": all(n - p["no_worse_than_table"] <= allowed_worse(n)
                         and p["worst_objective_ratio"] <= MAX_OBJECTIVE_RATIO for p in per_seed),
              "seeds_met": sum(n - p["no_worse_than_table"] <= allowed_worse(n)
                               and p["worst_objective_ratio"] <= MAX_OBJECTIVE_RATIO for p in per_seed)},
        "d": {"met": all(p["efficiency_at_least_table_family"] for p in per_seed),
              "seeds_met": sum(bool(p["efficiency_at_least_table_family"]) for p in per_seed)},
        "per_seed": per_seed,
    }
    if gap_closed is not None:
        iqm_gap = float(gap_closed["point"])
        out["c"] = {"gap_closed_iqm": gap_closed, "target": GAP_TARGET, "moonshot": GAP_MOONSHOT,
                    "met": iqm_gap >= GAP_TARGET, "moonshot_met": iqm_gap >= GAP_MOONSHOT}
    if residual_on_table:
        out["e"] = {"met": all(p["better_than_table"] == n for p in per_seed),
                    "seeds_met": sum(p["better_than_table"] == n for p in per_seed)}
    return out


def within(test: float, other: float, rel: float = 0.10) -> bool:
    """Whether ``other`` is within ``rel`` of ``test`` (the generalization's check of a figure)."""
    return abs(other - test) <= rel * abs(test)
