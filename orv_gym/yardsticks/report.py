"""The yardsticks report: ORV against MVS at every rung of controller, and the learned groups' normalized scores.

    python -m orv_gym.yardsticks.report            # writes docs/results/yardsticks/{yardsticks.json,summary.md}
                                                   # and docs/figures/valves_every_rung.png

Reads only result files:

* the evaluations' rows and their ``over_seeds.json`` (its ``yardsticks`` entry: the
  normalized scores, from ``evaluate.py --bound``) (``docs/results/learned/results.csv``; bundles of three:
  ``docs/results/learned/units3/results.csv``), which hold the global k_th
  baselines, the frontier's k_th sweep, the per-task table
  (``baseline:kth=table``) and every learned seed, each with its episode return;
* the bound (``docs/results/yardsticks/bound_n2.json``, ``bound_n3.json``; its
  trade-off: ``bound_tradeoff.json``), from ``benchmarks/bound.py``;
* the table reports (``docs/results/yardsticks/kth_table_<valve>_n<units>.json``:
  the table's family over energy weights), from ``benchmarks/kth_table.py``.

The rungs, each scored on the test grid (the reference case apart), mean
over its conditions: the study's tuned global k_th (``--reference-kth``, tuned
on validation conditions), the best global k_th chosen on the test grid itself,
the per-task table, the best constant k_th of every condition chosen on that
condition, the best learned group (by the IQM over seeds of the seeds' mean
return), the bound on k_th schedules and the bound on the valve commands.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic_files import atomic_write_text, save_figure
from ..evaluation.formatting import markdown_table
from ..evaluation.over_seeds import group_of
from ..result_rows import is_default_baseline
from ..sweeps.stats import iqm
from .normalized import (
    NOMINAL_EXPERIMENTS,
    global_kth_returns,
    normalized_table,
    table_label,
)

REPO = Path(__file__).resolve().parents[2]
RESULTS = REPO / "docs" / "results"
OUT = RESULTS / "yardsticks"
FIGURES = REPO / "docs" / "figures"
ROWS = {2: RESULTS / "learned" / "results.csv", 3: RESULTS / "learned" / "units3" / "results.csv"}
BOUNDS = {2: OUT / "bound_n2.json", 3: OUT / "bound_n3.json"}
TRADEOFF = OUT / "bound_tradeoff.json"
VALVES = ("orv", "mvs")
COMMAND = "python -m orv_gym.yardsticks.report"
RUNGS = ("study's global k_th", "best global k_th on the test grid", "per-task table",
         "per-condition best k_th", "best learned group", "bound: k_th schedule", "bound: valve commands")

Condition = tuple[float, float]


def read_rows(path: Path) -> list[dict[str, Any]]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if rows and "episode_return" not in rows[0]:
        raise ValueError(f"{path}: the rows carry no episode_return (rerun the evaluation with this version)")
    return rows


def _key(r: Mapping[str, Any]) -> Condition:
    return float(r["dtheta_deg"]), float(r["mass_kg"])


def _metrics(rows: Sequence[Mapping[str, Any]], predicate, conditions: Sequence[Condition]) -> dict[str, float]:
    """Mean return, IAE and efficiency of the rows matching ``predicate`` on ``conditions`` (one row each)."""
    by_c = {_key(r): r for r in rows if predicate(r)}
    missing = [c for c in conditions if c not in by_c]
    if missing:
        raise ValueError(f"rows missing for conditions {missing[:3]}")
    pick = [by_c[c] for c in conditions]
    return {"mean_return": float(np.mean([float(r["episode_return"]) for r in pick])),
            "mean_iae": float(np.mean([float(r["iae"]) for r in pick])),
            "mean_efficiency": float(np.mean([float(r["efficiency"]) for r in pick]))}


def seed_groups_of(rows: Sequence[Mapping[str, Any]], valve: str) -> dict[str, dict[int, str]]:
    groups: dict[str, dict[int, str]] = {}
    for r in rows:
        if r["valve"] == valve and r["kind"] == "learned":
            g = group_of(r["policy"])
            if g is not None:
                groups.setdefault(Path(g[0]).name, {})[g[1]] = r["policy"]
    return groups


def _bound_metrics(records: Sequence[Mapping[str, Any]], valve: str, units: int, klass: str,
                   conditions: Sequence[Condition]) -> dict[str, float] | None:
    by_c = {_key(r): r for r in records if r["valve"] == valve and int(r["units"]) == units and r["class"] == klass
            and abs(float(r["reward_energy"]) - 1e-3) <= 1e-12}
    if not all(c in by_c for c in conditions):
        return None
    pick = [by_c[c] for c in conditions]
    return {"mean_return": float(np.mean([r["return"] for r in pick])),
            "mean_iae": float(np.mean([r["iae"] for r in pick])),
            "mean_efficiency": float(np.mean([r["efficiency"] for r in pick]))}


def rungs(rows: Sequence[Mapping[str, Any]], records: Sequence[Mapping[str, Any]], valve: str, units: int,
          study_kth: float, conditions: Sequence[Condition]) -> dict[str, Any]:
    """Every rung's mean return, IAE and efficiency on ``conditions`` for one valve."""
    def nominal_baseline(k: float):
        return lambda r: (r["valve"] == valve and is_default_baseline(dict(r)) and abs(float(r["kth"]) - k) < 1e-9
                          and r.get("experiment", "grid") in NOMINAL_EXPERIMENTS)

    out: dict[str, Any] = {}
    out[RUNGS[0]] = {"kth": study_kth, **_metrics(rows, nominal_baseline(study_kth), conditions)}
    k_best, _ = global_kth_returns(rows, valve, conditions)
    out[RUNGS[1]] = {"kth": k_best, **_metrics(rows, nominal_baseline(k_best), conditions)}
    tlabel = table_label(rows, valve)
    if tlabel is not None:
        out[RUNGS[2]] = {"policy": tlabel, **_metrics(
            rows, lambda r: r["valve"] == valve and r["policy"] == tlabel and r["experiment"] == "grid", conditions)}
    best: dict[Condition, Mapping[str, Any]] = {}
    for r in rows:
        if r["valve"] == valve and r.get("experiment", "grid") in NOMINAL_EXPERIMENTS and (
                is_default_baseline(dict(r)) or r["kind"] == "table"):
            c = _key(r)
            if c not in best or float(r["episode_return"]) > float(best[c]["episode_return"]):
                best[c] = r
    out[RUNGS[3]] = _metrics(list(best.values()), lambda r: True, conditions)
    groups = seed_groups_of(rows, valve)
    scored = []
    for name, seeds in groups.items():
        per_seed = [_metrics(rows, lambda r, lab=lab: r["policy"] == lab and r["experiment"] == "grid", conditions)
                    for lab in seeds.values()]
        scored.append((iqm(np.array([s["mean_return"] for s in per_seed])), name, per_seed))
    if scored:
        _, name, per_seed = max(scored)
        out[RUNGS[4]] = {"group": name, "seeds": len(per_seed),
                         **{k: float(iqm(np.array([s[k] for s in per_seed]))) for k in per_seed[0]}}
    for rung, klass in ((RUNGS[5], "kth"), (RUNGS[6], "valve")):
        m = _bound_metrics(records, valve, units, klass, conditions)
        if m is not None:
            out[rung] = m
    return out


def _reference_kths(over_seeds: Mapping[str, Any]) -> dict[str, float]:
    out = {}
    for g in over_seeds.get("groups", []):
        ref = str(g.get("reference", ""))
        if "kth=" in ref:
            out[g["valve"]] = float(ref.split("kth=")[1])
    return out


def build(units_list: Sequence[int] = (2, 3)) -> dict[str, Any]:
    report: dict[str, Any] = {"command": COMMAND, "bundles": {}}
    for units in units_list:
        rows_path, bound_path = ROWS[units], BOUNDS[units]
        if not rows_path.is_file() or not bound_path.is_file():
            continue
        rows = read_rows(rows_path)
        records = json.loads(bound_path.read_text())["records"]
        over_seeds = json.loads((rows_path.parent / "over_seeds.json").read_text())
        study = _reference_kths(over_seeds)
        conditions = sorted({_key(r) for r in rows if r["experiment"] == "grid"})
        entry: dict[str, Any] = {"conditions": [list(c) for c in conditions], "valves": {}}
        for valve in VALVES:
            if valve not in study:
                continue
            v_entry: dict[str, Any] = {"rungs": rungs(rows, records, valve, units, study[valve], conditions),
                                       "table_family": table_family(rows, valve)}
            # the normalized scores as the evaluation computed them (evaluate.py --bound -> over_seeds.json)
            if valve in over_seeds.get("yardsticks", {}):
                v_entry["normalized"] = over_seeds["yardsticks"][valve]
            reference = [r for r in rows if r["valve"] == valve and abs(float(r["dtheta_deg"]) - 20.0) < 1e-9
                         and abs(float(r["mass_kg"]) - 2.2) < 1e-9]
            v_entry["reference_case_rows"] = len(reference)
            entry["valves"][valve] = v_entry
        entry["orv_vs_mvs"] = {
            rung: {"iae_ratio": entry["valves"]["orv"]["rungs"][rung]["mean_iae"]
                   / entry["valves"]["mvs"]["rungs"][rung]["mean_iae"],
                   "efficiency_diff": entry["valves"]["orv"]["rungs"][rung]["mean_efficiency"]
                   - entry["valves"]["mvs"]["rungs"][rung]["mean_efficiency"]}
            for rung in RUNGS if all(rung in entry["valves"].get(v, {}).get("rungs", {}) for v in VALVES)}
        report["bundles"][str(units)] = entry
    return report


def _n(x: float, spec: str = ".3g") -> str:
    return "n/a" if x is None or not math.isfinite(x) else format(x, spec)


def rung_table(entry: Mapping[str, Any]) -> str:
    rows = []
    for rung in RUNGS:
        cells = [rung]
        for v in VALVES:
            r = entry["valves"].get(v, {}).get("rungs", {}).get(rung)
            cells += ([_n(r["mean_iae"], ".3e"), _n(r["mean_efficiency"], ".4f"), _n(r["mean_return"], ".4f")]
                      if r else ["n/a"] * 3)
        c = entry.get("orv_vs_mvs", {}).get(rung)
        cells += [_n(c["iae_ratio"], ".2f"), _n(c["efficiency_diff"], "+.4f")] if c else ["n/a", "n/a"]
        rows.append(cells)
    return markdown_table(["rung", "ORV mean IAE (rad s)", "ORV mean eff.", "ORV mean return",
                           "MVS mean IAE (rad s)", "MVS mean eff.", "MVS mean return",
                           "IAE ORV / MVS", "eff. ORV - MVS"], rows)


def verdict(entry: Mapping[str, Any]) -> str:
    """Which valve tracks better at each rung (findings 1 and 4: the ORV's IAE below the MVS's)."""
    cmp = entry.get("orv_vs_mvs", {})
    better = [r for r in RUNGS if r in cmp and cmp[r]["iae_ratio"] < 0.99]
    worse = [r for r in RUNGS if r in cmp and cmp[r]["iae_ratio"] > 1.01]
    level = [r for r in RUNGS if r in cmp and r not in better and r not in worse]
    parts = []
    if better:
        parts.append("the ORV tracks better (mean IAE more than 1 % below the MVS's) with " + ", ".join(better))
    if worse:
        parts.append("the MVS tracks better with " + ", ".join(worse))
    if level:
        parts.append("the two are level (within 1 %) with " + ", ".join(level))
    return "; ".join(parts) + "." if parts else "no rung has both valves."


def summary_markdown(report: Mapping[str, Any]) -> str:
    lines = ["# Yardsticks: ORV against MVS at every rung, learned groups against the bound\n",
             f"Generated by `{COMMAND}` from the result files; every number is in `yardsticks.json`.\n"]
    for units, entry in report["bundles"].items():
        lines.append(f"## {units} muscles: the test grid ({len(entry['conditions'])} conditions)\n")
        lines.append(rung_table(entry) + "\n")
        lines.append(f"At this bundle size {verdict(entry)}\n")
        lines.append("### Normalized scores: the share of the gap from the reference to the bound (valve commands)"
                     " closed\n")
        lines.append(normalized_table({v: e["normalized"] for v, e in entry["valves"].items()
                                       if "normalized" in e}) + "\n")
    return "\n".join(lines)


def figure(report: Mapping[str, Any], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bundles = list(report["bundles"].items())
    fig, axes = plt.subplots(1, len(bundles), figsize=(6.4 * len(bundles), 5.0), squeeze=False)
    colors = {"orv": "tab:blue", "mvs": "tab:orange"}
    markers = {RUNGS[0]: "o", RUNGS[1]: "s", RUNGS[2]: "D", RUNGS[3]: "v", RUNGS[4]: "P", RUNGS[5]: "*",
               RUNGS[6]: "X"}
    for ax, (units, entry) in zip(axes[0], bundles):
        for v in VALVES:
            vals = entry["valves"].get(v)
            if not vals:
                continue
            front = _frontier_points(int(units), v)
            if front:
                ax.plot([p[0] for p in front], [p[1] for p in front], "-", color=colors[v], lw=1, alpha=0.6,
                        label=f"{v.upper()}: global k_th frontier")
            fam = vals.get("table_family", [])
            if len(fam) > 1:
                ax.plot([f["mean_iae"] for f in fam], [f["mean_efficiency"] for f in fam], "--", color=colors[v],
                        lw=1, alpha=0.8, label=f"{v.upper()}: table over energy weights")
            seeds = _learned_seed_points(int(units), v)
            if seeds:
                ax.scatter([p[0] for p in seeds], [p[1] for p in seeds], s=10, color=colors[v], alpha=0.35)
            for rung, m in vals["rungs"].items():
                ax.scatter([m["mean_iae"]], [m["mean_efficiency"]], marker=markers[rung], s=70, color=colors[v],
                           edgecolor="black", linewidth=0.6, zorder=3)
        for rung, mk in markers.items():
            ax.scatter([], [], marker=mk, color="grey", edgecolor="black", label=rung)
        ax.scatter([], [], s=10, color="grey", alpha=0.5, label="learned seeds (every group)")
        ax.set_xscale("log")
        ax.set_xlabel("mean IAE over the test grid (rad s)")
        ax.set_ylabel("mean efficiency")
        ax.set_title(f"{units} muscles: ORV (blue) against MVS (orange)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6.5, loc="lower right")
    fig.tight_layout()
    out = save_figure(fig, path)
    plt.close(fig)
    return out


def _frontier_points(units: int, valve: str) -> list[tuple[float, float]]:
    over = json.loads((ROWS[units].parent / "over_seeds.json").read_text())
    pts = over.get("frontiers", {}).get(valve, {}).get("points", [])
    return sorted((p["mean_iae"], p["mean_efficiency"]) for p in pts if p.get("pareto"))


def table_family(rows: Sequence[Mapping[str, Any]], valve: str) -> list[dict[str, Any]]:
    """The table's family (``baseline:kth=table`` at each ``weight=``) evaluated on the grid: mean IAE, efficiency."""
    by_label: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        if r["valve"] == valve and r["kind"] == "table" and r["experiment"] == "grid":
            by_label.setdefault(r["policy"], []).append(r)
    out = []
    for label, rs in by_label.items():
        weight = float(label.split("weight=")[1].split(",")[0]) if "weight=" in label else 1e-3
        out.append({"policy": label, "energy_weight": weight, "conditions": len(rs),
                    "mean_iae": float(np.mean([float(r["iae"]) for r in rs])),
                    "mean_efficiency": float(np.mean([float(r["efficiency"]) for r in rs])),
                    "mean_return": float(np.mean([float(r["episode_return"]) for r in rs]))})
    return sorted(out, key=lambda f: f["energy_weight"])


def _learned_seed_points(units: int, valve: str) -> list[tuple[float, float]]:
    over = json.loads((ROWS[units].parent / "over_seeds.json").read_text())
    out = []
    for g in over.get("groups", []):
        if g["valve"] == valve:
            out += [(s["mean_iae"], s["mean_efficiency"]) for s in g.get("per_seed", [])]
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--figures", type=Path, default=FIGURES)
    args = ap.parse_args(argv)
    report = build()
    if not report["bundles"]:
        raise SystemExit("no bundle has both its evaluation rows and its bound file")
    atomic_write_text(args.out / "yardsticks.json", json.dumps(report, indent=1) + "\n")
    atomic_write_text(args.out / "summary.md", summary_markdown(report))
    figure(report, args.figures / "valves_every_rung.png")
    print(f"wrote {args.out / 'yardsticks.json'}, {args.out / 'summary.md'}, {args.figures / 'valves_every_rung.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
