"""Learned groups against the yardsticks: normalized scores of evaluation rows, against the per-task bound.

Inputs are plain data: the evaluation's rows (``results.csv``, with each
row's ``episode_return``) and the bound's records (``benchmarks/bound.py``'s
``bound_<part>.json``). Per valve and group of seeds, and for each of two
references,

* the **best global k_th**: the baseline's fixed k_th with the highest mean
  return over the scored conditions, chosen among the frontier sweep's k_th
  values on those very conditions (the strictest constant reference;
  :func:`orv_gym.yardsticks.scores.best_global_kth`),
* the **per-task table** (``baseline:kth=table`` rows,
  :mod:`orv_gym.yardsticks.table`),

the share of the gap to the bound each seed closes on each condition (returns
under the default env's reward weights, :func:`row_return`)
(:func:`orv_gym.yardsticks.scores.score_matrix`), aggregated with rliable's
estimators (:func:`orv_gym.yardsticks.scores.aggregate_scores`): IQM over
(seed, condition) with a stratified bootstrap CI, a performance profile, and
the probability of improvement of the group over each yardstick.

The bound is the valve-command class (``"valve"``): it bounds every
controller. The k_th-schedule class (``"kth"``) is reported beside it for
groups in threshold mode: it caps what a k_th schedule can reach.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from typing import Any

from ..envs.config import RewardWeights
from ..evaluation.formatting import markdown_table
from ..evaluation.row_values import condition_key
from ..result_rows import is_default_baseline
from .scores import ScoreMatrix, aggregate_scores, best_global_kth, score_matrix

Condition = tuple[float, float]
BOUND_CLASSES = ("valve", "kth")
TABLE_KIND = "table"
DEFAULT_WEIGHTS = RewardWeights()  # the benchmark's objective: the default env's reward
# the experiments whose rows are the nominal plant on the grid: the grid itself and the frontier's k_th sweep
NOMINAL_EXPERIMENTS = ("grid", "frontier")



def row_return(r: Mapping[str, Any], weights: RewardWeights = DEFAULT_WEIGHTS) -> float:
    """A row's return under the benchmark's objective: the default env's reward weights, whatever the policy's env.

    A learned policy may have been trained (and so evaluated) with other reward weights (the shipped schedules:
    ``reward_energy`` 3e-3); its row's ``episode_return`` is then its own env's. Every yardstick compares the
    same objective, the default env's ``-(100 IAE + 1e-3 E_supply + 1 x failure)``, formed from the row's terms.
    """
    failed = str(r.get("status", "ok")) not in ("ok", "")
    value = -(weights.tracking_per_rad_s * float(r["iae"]) + weights.energy_per_j * float(r["energy_supply_j"])
              + weights.failure * failed)
    return tie_rounded(value)


RETURN_DECIMALS = 12


def tie_rounded(value: float) -> float:
    """A return rounded to 1e-12: two policies whose returns differ by less (summation order, a k_th that differs
    in its 8th digit on a plateau) tie, so a tie is scored as one whichever reference the scores are taken from."""
    return round(float(value), RETURN_DECIMALS)


def bound_returns(records: Sequence[Mapping[str, Any]], valve: str, units: int, klass: str = "valve",
                  reward_energy: float = 1e-3) -> dict[Condition, float]:
    """{condition: the bound's return} of one valve, bundle size and class at the env's energy weight."""
    return {condition_key(r): tie_rounded(r["return"]) for r in records
            if r["valve"] == valve and int(r["units"]) == int(units) and r["class"] == klass
            and abs(float(r["reward_energy"]) - reward_energy) <= 1e-12}


def returns_of(rows: Sequence[Mapping[str, Any]], policy: str, valve: str) -> dict[Condition, float]:
    return {condition_key(r): row_return(r) for r in rows
            if r["policy"] == policy and r["valve"] == valve and r.get("experiment", "grid") == "grid"}


def global_kth_returns(rows: Sequence[Mapping[str, Any]], valve: str,
                       conditions: Sequence[Condition]) -> tuple[float, dict[Condition, float]]:
    """The best global k_th among the valve's corrected-law baseline rows (on ``conditions``), and its returns."""
    by_kth: dict[float, dict[Condition, float]] = {}
    for r in rows:
        if r["valve"] == valve and is_default_baseline(dict(r)) and r.get("experiment", "grid") in NOMINAL_EXPERIMENTS:
            by_kth.setdefault(float(r["kth"]), {})[condition_key(r)] = row_return(r)
    wanted = set(conditions)
    complete = {k: {c: v for c, v in ret.items() if c in wanted} for k, ret in by_kth.items() if wanted <= set(ret)}
    if not complete:
        raise ValueError(f"no baseline k_th of the {valve.upper()} is evaluated on every scored condition")
    return best_global_kth(complete)


def table_label(rows: Sequence[Mapping[str, Any]], valve: str) -> str | None:
    """The label of the valve's per-task table rows at the table's own weight (None: no table evaluated)."""
    labels = sorted({r["policy"] for r in rows if r["valve"] == valve and r["kind"] == TABLE_KIND
                     and "weight=" not in r["policy"]})
    return labels[0] if labels else None


def group_yardstick_scores(rows: Sequence[Mapping[str, Any]], groups: Mapping[str, Mapping[int, str]], valve: str,
                           bound: Mapping[str, Mapping[Condition, float]], *, reps: int = 2000,
                           seed: int = 0) -> dict[str, Any]:
    """Per reference (``global_kth``, ``table``): each group's normalized scores and rliable's aggregates.

    ``groups``: {group name: {seed: row label}} of this valve; ``bound``: {class: {condition: return}}.
    """
    valve_bound = bound["valve"]
    conditions = sorted(valve_bound)
    kth, global_returns = global_kth_returns(rows, valve, conditions)
    references: dict[str, dict[Condition, float]] = {"global_kth": global_returns}
    tlabel = table_label(rows, valve)
    if tlabel is not None:
        references["table"] = returns_of(rows, tlabel, valve)
    out: dict[str, Any] = {"valve": valve, "bound_class": "valve", "conditions": [list(c) for c in conditions],
                           "global_kth": kth, "table_policy": tlabel, "references": {}}
    for ref_name, ref in references.items():
        learned: dict[str, ScoreMatrix] = {}
        for name, seeds in groups.items():
            by_seed: dict[Hashable, dict[Condition, float]] = {
                s: returns_of(rows, label, valve) for s, label in sorted(seeds.items())}
            learned[name] = score_matrix(by_seed, ref, valve_bound, conditions=conditions)
        # every yardstick, the reference itself included (its scores are 0: P(group > it) is the share of
        # (seed, condition) pairs that beat the reference, with rliable's CI)
        yardsticks = {name: score_matrix({0: returns}, ref, valve_bound, conditions=conditions)
                      for name, returns in references.items()}
        yardsticks["per-condition best k_th"] = score_matrix(
            {0: per_condition_best(rows, valve, conditions)}, ref, valve_bound, conditions=conditions)
        entry = aggregate_scores(learned, yardsticks, reps=reps, seed=seed) if learned else {}
        entry["per_seed"] = {name: {str(s): {f"{c[0]:g}/{c[1]:g}": float(v) for c, v in zip(m.conditions, row)}
                                    for s, row in zip(m.seeds, m.scores)} for name, m in learned.items()}
        entry["gap"] = {f"{c[0]:g}/{c[1]:g}": float(valve_bound[c] - ref[c]) for c in conditions}
        out["references"][ref_name] = entry
    if "kth" in bound and set(bound["kth"]) >= set(conditions):
        out["kth_bound"] = {f"{c[0]:g}/{c[1]:g}": float(bound["kth"][c]) for c in conditions}
    return out


def per_condition_best(rows: Sequence[Mapping[str, Any]], valve: str,
                        conditions: Sequence[Condition]) -> dict[Condition, float]:
    """The best constant k_th of each condition, chosen on that condition, among the evaluated baseline rows."""
    best: dict[Condition, float] = {}
    for r in rows:
        if r["valve"] == valve and is_default_baseline(dict(r)) and r.get("experiment", "grid") in NOMINAL_EXPERIMENTS:
            c = condition_key(r)
            best[c] = max(best.get(c, float("-inf")), row_return(r))
    for r in rows:  # the table is a constant k_th per condition too
        if r["valve"] == valve and r["kind"] == TABLE_KIND and r.get("experiment", "grid") == "grid":
            c = condition_key(r)
            best[c] = max(best.get(c, float("-inf")), row_return(r))
    return {c: best[c] for c in conditions}


def normalized_table(by_valve: Mapping[str, Mapping[str, Any]]) -> str:
    """One row per (valve, reference, group): the IQM of the gap closed, P(group > yardstick), zero-gap count."""
    rows = []
    for valve, norm in by_valve.items():
        if not norm or "references" not in norm:
            continue
        for ref_name, ref in norm["references"].items():
            for name, g in ref.get("groups", {}).items():
                iq = g["iqm"]
                pis = {k.split(" > ")[1]: p for k, p in ref.get("probability_of_improvement", {}).items()
                       if k.startswith(name + " > ")}
                pi_text = "; ".join(f"{y}: {p['point']:.2f} [{p['ci'][0]:.2f}, {p['ci'][1]:.2f}]"
                                    for y, p in pis.items())
                rows.append([valve.upper(), REFERENCE_NAMES.get(ref_name, ref_name), name, g["kind"], str(g["runs"]),
                             f"{iq['point']:.3f} [{iq['ci'][0]:.3f}, {iq['ci'][1]:.3f}]", pi_text or "-",
                             str(len(ref.get("zero_gap_conditions", [])))])
    return markdown_table(["valve", "reference (score 0)", "group", "kind", "seeds", "gap closed: IQM [95 % CI]",
                           "P(group > yardstick) [95 % CI]", "zero-gap conditions"], rows)


REFERENCE_NAMES = {"global_kth": "best global k_th", "table": "per-task table"}


def normalized_section(by_valve: Mapping[str, Mapping[str, Any]]) -> str:
    """summary.md's section: the groups' normalized scores against the bound (score 1) from each reference (0)."""
    errors = [f"- {v.upper()}: {e['error']}" for v, e in by_valve.items() if "error" in e]
    kths = ", ".join(f"{v.upper()} {e['global_kth']:g}" for v, e in by_valve.items() if "global_kth" in e)
    return (
        "\n## Normalized scores against the per-task bound\n\n"
        "Per condition the share of the gap from a reference (score 0) to the bound on the valve commands "
        "(score 1) that a seed closes, (R - R_ref) / (R_bound - R_ref) with R the episode return; IQM over "
        "(seed, condition) with a stratified bootstrap 95 % CI, and the probability that a seed-condition score "
        "of the group beats the yardstick's (rliable's estimators, orv_gym.sweeps.stats). The best global k_th "
        f"is chosen by mean return on these conditions among the frontier's sweep ({kths}). Conditions where "
        "the bound equals the reference are left out (zero gap).\n\n"
        + normalized_table({v: e for v, e in by_valve.items() if "error" not in e}) + "\n"
        + ("\n" + "\n".join(errors) + "\n" if errors else "")
    )
