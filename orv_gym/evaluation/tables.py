"""Tables and summaries of evaluation rows: Markdown (summary.md) and CSV (results.csv) text.

Pure functions of the rows; the command line writes their text atomically.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import VALVES
from ..result_rows import (
    CSV_COLUMNS,
    is_default_baseline,
    is_reference_row,
    mean_of,
    policy_valve_pairs,
    row_conditions,
)
from ..text import fmt
from .formatting import markdown_table
from .frontier import Frontier, FrontierError, valve_frontiers
from .over_seeds import against_frontier, frontier_seed_section, seed_groups, seed_section
from .row_values import condition_key, row_conditions_float


def _numbers(values) -> list[float]:
    """The values that are numbers (rows read back from results.csv hold strings, '' for None)."""
    return [float(v) for v in values if v is not None and v != "" and math.isfinite(float(v))]


References = Mapping[str, str]  # valve -> the label of the policy the ratios refer to


def reference_of(references: References | None, valve: str) -> str:
    """The reference policy's label on ``valve`` (default: the corrected k_th = 1 baseline, ``baseline``)."""
    return (references or {}).get(valve, "baseline")


def averaged(rows: Sequence[dict], references: References | None = None) -> list[dict[str, Any]]:
    """Per (policy, valve): mean IAE and efficiency over the conditions, vs the valve's reference policy."""
    out = []
    for policy, valve in policy_valve_pairs(rows):
        sel = [r for r in rows if r["policy"] == policy and r["valve"] == valve]
        ref = reference_of(references, valve)
        base = {condition_key(r): r for r in rows if r["policy"] == ref and r["valve"] == valve}
        mean_iae = float(np.mean([r["iae"] for r in sel]))
        mean_eff = mean_of(r["efficiency"] for r in sel)
        ratio = eff_diff = None
        matched = [(r, base[condition_key(r)]) for r in sel if condition_key(r) in base]
        if len(matched) == len(sel) and sel:
            b_iae = float(np.mean([b["iae"] for _, b in matched]))
            b_eff = mean_of(b["efficiency"] for _, b in matched)
            ratio = mean_iae / b_iae if b_iae > 0 else None
            eff_diff = None if (mean_eff is None or b_eff is None) else mean_eff - b_eff
        out.append({
            "policy": policy, "valve": valve, "kind": sel[0]["kind"], "kth": sel[0]["kth"],
            "conditions": len(sel), "failures": sum(r["status"] != "ok" for r in sel),
            "mean_iae": mean_iae, "mean_efficiency": mean_eff, "iae_ratio": ratio, "efficiency_diff": eff_diff,
            "reslacks": sum(_numbers(r.get("reslack_count") for r in sel)),
            "late_error_max_deg": max(_numbers(r.get("late_error_deg") for r in sel), default=None),
        })
    return out


def averaged_table(rows: Sequence[dict], references: References | None = None) -> str:
    body = [
        (a["policy"], a["valve"].upper(), fmt(a["kth"], "g"), a["conditions"], a["failures"],
         fmt(a["mean_iae"]), fmt(a["mean_efficiency"], ".4f"), fmt(a["iae_ratio"], ".3f"),
         fmt(a["efficiency_diff"], "+.4f"), fmt(a["reslacks"], "g"), fmt(a["late_error_max_deg"], ".2f"))
        for a in averaged(rows, references)
    ]
    return markdown_table(
        ("policy", "valve", "k_th", "conditions", "failures", "mean IAE (rad s)", "mean efficiency",
         "IAE / reference", "efficiency - reference", "re-slacks", "max late error (deg)"), body)


def per_condition_table(rows: Sequence[dict]) -> str:
    pairs = policy_valve_pairs(rows)
    index = {(r["policy"], r["valve"], r["dtheta_deg"], r["mass_kg"]): r for r in rows}
    header = ["dtheta (deg)", "mass (kg)"]
    for p, v in pairs:
        header += [f"{p} {v.upper()} IAE", f"{p} {v.upper()} eff"]
    body = []
    for d, m in row_conditions(rows):
        line = [f"{d:g}", f"{m:g}"]
        for p, v in pairs:
            r = index.get((p, v, d, m))
            flag = "" if r is None or r["status"] == "ok" else " (!)"
            line += [fmt(r["iae"]) + flag if r else "-", fmt(r["efficiency"], ".4f") if r else "-"]
        body.append(line)
    return markdown_table(header, body)


def kth_table(rows: Sequence[dict]) -> str:
    """Default-law baseline rows by k_th and valve: means over the grid, and the reference case if evaluated."""
    base = [r for r in rows if is_default_baseline(r)]
    kths = sorted({r["kth"] for r in base}, reverse=True)
    valves = [v for v in VALVES if any(r["valve"] == v for r in base)]
    has_ref = any(is_reference_row(r) for r in base)
    header = ["k_th"]
    for v in valves:
        header += [f"{v.upper()} mean IAE", f"{v.upper()} mean eff", f"{v.upper()} IAE / k_th=1"]
        if has_ref:
            header += [f"{v.upper()} ref IAE", f"{v.upper()} ref dip (deg)"]
    body = []
    for k in kths:
        line = [f"{k:g}"]
        for v in valves:
            sel = [r for r in base if r["kth"] == k and r["valve"] == v]
            one = [r for r in base if r["kth"] == 1.0 and r["valve"] == v]
            mi = mean_of(r["iae"] for r in sel)
            m1 = mean_of(r["iae"] for r in one)
            line += [fmt(mi), fmt(mean_of(r["efficiency"] for r in sel), ".4f"),
                     fmt(mi / m1 if (mi is not None and m1) else None, ".3f")]
            if has_ref:
                ref = next((r for r in sel if is_reference_row(r)),
                           None)
                line += [fmt(ref["iae"]) if ref else "-", fmt(ref["dip_deg"], ".3f") if ref else "-"]
        body.append(line)
    return markdown_table(header, body)


def frontier_table(frontier: Frontier) -> str:
    """The frontier's Pareto-efficient baseline points, least efficient first."""
    return markdown_table(("k_th", "mean IAE (rad s)", "mean efficiency"),
                          [(f"{p.kth:g}", fmt(p.iae), fmt(p.efficiency, ".4f")) for p in frontier.pareto])


def frontier_policy_table(rows: Sequence[dict], frontiers: Mapping[str, Frontier]) -> str:
    """Every learned (policy, valve) on the frontier's conditions: its point against the valve's frontier."""
    body = []
    for policy, valve in policy_valve_pairs(rows):
        sel = [r for r in rows if r["policy"] == policy and r["valve"] == valve]
        frontier = frontiers.get(valve)
        if frontier is None or sel[0]["kind"] != "learned":
            continue
        conditions = {condition_key(r): float(r["iae"]) for r in sel}
        if set(conditions) != set(frontier.points[0].condition_iae):
            continue
        mean_iae = float(np.mean(list(conditions.values())))
        mean_eff = mean_of(r["efficiency"] for r in sel)
        f = against_frontier(frontier, mean_iae, math.nan if mean_eff is None else mean_eff, conditions)
        ratios = f["matched_condition_ratios"]
        worst = max(ratios, key=lambda k: ratios[k])
        body.append((policy, valve.upper(), fmt(mean_iae), fmt(mean_eff, ".4f"),
                     fmt(f["iae_ratio_matched_efficiency"], ".3f") + ("" if f["efficiency_inside"] else " (end)"),
                     fmt(f["efficiency_gain_matched_iae"], "+.4f") + ("" if f["iae_inside"] else " (end)"),
                     "yes" if f["dominated"] else "no", f"{fmt(ratios[worst], '.2f')} ({worst})"))
    return markdown_table(("policy", "valve", "mean IAE (rad s)", "mean efficiency",
                           "IAE / frontier at matched efficiency", "efficiency - frontier at matched IAE",
                           "dominated", "worst condition vs matched baseline (deg/kg)"), body) if body else ""


def frontier_section(rows: Sequence[dict], frontiers: Mapping[str, Frontier], sweep: Sequence[float]) -> str:
    """summary.md: each valve's baseline frontier, and every learned policy against it."""
    parts = ["## The baseline's k_th frontier", "",
             f"The corrected baseline at {len(sweep)} k_th values ({fmt(min(sweep), 'g')}..{fmt(max(sweep), 'g')}; "
             "rows with experiment `frontier` in results.csv) and every corrected baseline of the table above, "
             "on the same conditions. Frontier: the Pareto-efficient (mean IAE, mean efficiency) points, "
             "piecewise linear in (efficiency, log IAE) between them; outside its range the nearer end "
             "(docs/model.md, section 13). Numbers in `frontier.json`.", ""]
    for valve, f in frontiers.items():
        lo_e, hi_e = f.efficiency_range
        lo_i, hi_i = f.iae_range
        parts += [f"**{valve.upper()}**: {len(f.pareto)} of {len(f.points)} points Pareto-efficient; efficiency "
                  f"{lo_e:.4f}..{hi_e:.4f}, mean IAE {fmt(lo_i)}..{fmt(hi_i)} rad s.", "",
                  "<details><summary>Pareto-efficient points</summary>", "", frontier_table(f), "", "</details>", ""]
    table = frontier_policy_table(rows, frontiers)
    if table:
        parts += ["### Every learned policy against the frontier", "",
                  "(end): the policy's point is outside the frontier's efficiency (or IAE) range and is matched "
                  "to the nearer end.", "", table, ""]
    return "\n".join(parts)


def summary_markdown(rows: Sequence[dict], notes: Sequence[str] = (), title: str = "Evaluation summary",
                     command: str = "", figures: Sequence[str | Path] = (),
                     references: References | None = None, frontier_rows: Sequence[dict] | None = None,
                     frontier_sweep: Sequence[float] = ()) -> str:
    parts = [f"# {title}", ""]
    if command:
        parts += [f"Command: `{command}`", ""]
    conds = row_conditions(rows)
    parts += [
        f"{len(conds)} condition(s) x {len(policy_valve_pairs(rows))} policy/valve pair(s); T = "
        f"{', '.join(sorted({format(r['period_s'], 'g') for r in rows}))} s. IAE in rad s over [0, T] "
        "(the env's per-step trapezoids summed), efficiency = bundle work / E_in. "
        "(!) marks a roll-out that ended early (physical failure).",
        "",
    ]
    for n in notes:
        parts.append(f"* {n}")
    if notes:
        parts.append("")
    refs = ", ".join(f"{v.upper()}: {reference_of(references, v)}" for v in VALVES
                     if any(r["valve"] == v for r in rows))
    parts += ["## Averaged over the conditions", "",
              f"IAE / reference: mean IAE over the mean IAE of the same valve's reference policy ({refs}) on the "
              "same conditions; efficiency - reference: the difference of the mean efficiencies.", "",
              averaged_table(rows, references), ""]
    groups = seed_groups(rows, {v: reference_of(references, v) for v in VALVES}, frontier_rows)
    if groups:
        parts += [seed_section(groups)]
    if frontier_rows is not None:
        try:
            frontiers = valve_frontiers(frontier_rows, row_conditions_float(rows))
        except FrontierError as exc:
            parts += ["## The baseline's k_th frontier", "", f"No frontier: {exc}.", ""]
        else:
            parts += [frontier_section(rows, frontiers, frontier_sweep), frontier_seed_section(groups)]
    base_kths = {r["kth"] for r in rows if is_default_baseline(r)}
    if len(base_kths) > 1:
        parts += ["## Baseline by k_th", "", kth_table(rows), ""]
    parts += ["## Per condition", "", per_condition_table(rows), ""]
    if figures:
        parts += ["## Figures", ""] + [f"![{Path(f).stem}]({Path(f).name})" for f in figures] + [""]
    return "\n".join(parts)


def _csv_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    if isinstance(value, (list, tuple)):
        return ";".join(repr(float(v)) for v in value)
    return str(value)


def csv_text(rows: Sequence[dict]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for r in rows:
        writer.writerow([_csv_value(r.get(c)) for c in CSV_COLUMNS])
    return buf.getvalue()


def faults_section(rows: Sequence[dict], fault_names: Sequence[str], references: References | None = None) -> str:
    """summary.md tables for the fault scenarios (same columns as the nominal averaged table)."""
    from ..envs.faults import NAMED_SCENARIOS

    parts = ["", "## Fault scenarios", "",
             "Each table averages the same grid with the fault on (orv_gym/envs/faults.py); ratios are against "
             "the valve's reference policy in the same scenario.", ""]
    for name in fault_names:
        parts += [f"### {name}: `{NAMED_SCENARIOS[name]}`", "",
                  averaged_table([r for r in rows if r["experiment"] == f"faults:{name}"], references), ""]
    return "\n".join(parts) + "\n"


def experiment_section(rows: Sequence[dict], title: str, description: str, references: References | None = None) -> str:
    """A summary.md section for one experiment's rows (e.g. the randomized plants): the averaged table."""
    if not rows:
        return ""
    return "\n".join(["", f"## {title}", "", description, "", averaged_table(rows, references), ""]) + "\n"


def scenario_table(rows: Sequence[dict], columns: Sequence[tuple[str, str, str]]) -> str:
    """Mean IAE / mean efficiency of chosen policies (columns) in every experiment of ``rows`` (rows of the table).

    ``columns``: (header, policy label, valve). An experiment is ``grid`` (the nominal plant),
    ``randomized`` or ``faults:<scenario>``; a cell adds the count of roll-outs that ended early,
    and a policy an experiment did not run is ``-``.
    """
    names = {"grid": "nominal", "randomized": "randomized plants"}
    experiments = sorted({r["experiment"] for r in rows}, key=lambda e: (e != "grid", e != "randomized", e))
    body = []
    for experiment in experiments:
        sel = [r for r in rows if r["experiment"] == experiment]
        means = {(a["policy"], a["valve"]): a for a in averaged(sel)}
        line = [names.get(experiment, f"`{experiment.removeprefix('faults:')}`")]
        for _, policy, valve in columns:
            a = means.get((policy, valve))
            if a is None:
                line.append("-")
                continue
            cell = f"{fmt(a['mean_iae'], '.2g')} / {fmt(a['mean_efficiency'], '.3f')}"
            line.append(cell + (f" / **{a['failures']} failed**" if a["failures"] else ""))
        body.append(line)
    return markdown_table(["scenario", *(c[0] for c in columns)], body)
