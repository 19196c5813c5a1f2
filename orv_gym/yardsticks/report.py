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
from ..evaluation.row_values import condition_key
from ..result_rows import is_default_baseline
from ..sweeps.stats import iqm
from ..tasks import UNITS3_MASS_RANGE_KG
from ..versions import LATEST_VERSION, VERSIONS
from .normalized import (
    NOMINAL_EXPERIMENTS,
    bound_returns,
    global_kth_returns,
    normalized_table,
    per_condition_best,
    row_return,
    table_label,
)
from .targets import group_targets, within

REPO = Path(__file__).resolve().parents[2]
RESULTS = REPO / "docs" / "results"
OUT = RESULTS / "yardsticks"
FIGURES = REPO / "docs" / "figures"
ROWS = {2: RESULTS / "learned" / "results.csv", 3: RESULTS / "learned" / "units3" / "results.csv"}
# the same policies on the generalization draw (docs/results/yardsticks/conditions_generalization_n<units>.json)
GENERALIZATION_ROWS = {2: RESULTS / "learned" / "generalization" / "results.csv",
                       3: RESULTS / "learned" / "units3_generalization" / "results.csv"}
BOUNDS = {2: OUT / "bound_n2.json", 3: OUT / "bound_n3.json"}
TRADEOFF = OUT / "bound_tradeoff.json"
VALVES = ("orv", "mvs")
COMMAND = "python -m orv_gym.yardsticks.report"
README = REPO / "README.md"
README_START = f"<!-- yardsticks:start ({COMMAND}) -->"
README_END = "<!-- yardsticks:end -->"
RUNGS = ("baseline at k_th = 1", "study's global k_th", "best global k_th on these conditions", "per-task table",
         "per-condition best k_th", "best learned group", "bound: k_th schedule", "bound: valve commands")
# the reference case's own evaluation (python evaluate.py ... --grid reference --frontier --out <this>)
REFERENCE_ROWS = OUT / "reference_case" / "results.csv"

Condition = tuple[float, float]


def read_rows(path: Path) -> list[dict[str, Any]]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if rows and "energy_supply_j" not in rows[0]:
        raise ValueError(f"{path}: the rows carry no energy_supply_j (rerun the evaluation with this version)")
    return rows



def _metrics(rows: Sequence[Mapping[str, Any]], predicate, conditions: Sequence[Condition]) -> dict[str, float]:
    """Mean return, IAE and efficiency of the rows matching ``predicate`` on ``conditions`` (one row each)."""
    by_c = {condition_key(r): r for r in rows if predicate(r)}
    missing = [c for c in conditions if c not in by_c]
    if missing:
        raise ValueError(f"rows missing for conditions {missing[:3]}")
    pick = [by_c[c] for c in conditions]
    return {"mean_return": float(np.mean([row_return(r) for r in pick])),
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
    by_c = {condition_key(r): r for r in records
            if r["valve"] == valve and int(r["units"]) == units and r["class"] == klass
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
    if any(nominal_baseline(1.0)(r) for r in rows):
        out[RUNGS[0]] = {"kth": 1.0, **_metrics(rows, nominal_baseline(1.0), conditions)}
    out[RUNGS[1]] = {"kth": study_kth, **_metrics(rows, nominal_baseline(study_kth), conditions)}
    k_best, _ = global_kth_returns(rows, valve, conditions)
    out[RUNGS[2]] = {"kth": k_best, **_metrics(rows, nominal_baseline(k_best), conditions)}
    tlabel = table_label(rows, valve)
    if tlabel is not None:
        out[RUNGS[3]] = {"policy": tlabel, **_metrics(
            rows, lambda r: r["valve"] == valve and r["policy"] == tlabel and r["experiment"] == "grid", conditions)}
    best: dict[Condition, Mapping[str, Any]] = {}
    for r in rows:
        if r["valve"] == valve and r.get("experiment", "grid") in NOMINAL_EXPERIMENTS and (
                is_default_baseline(dict(r)) or r["kind"] == "table"):
            c = condition_key(r)
            if c not in best or row_return(r) > row_return(best[c]):
                best[c] = r
    out[RUNGS[4]] = _metrics(list(best.values()), lambda r: True, conditions)
    groups = seed_groups_of(rows, valve)
    scored = []
    for name, seeds in groups.items():
        per_seed = [_metrics(rows, lambda r, lab=lab: r["policy"] == lab and r["experiment"] == "grid", conditions)
                    for lab in seeds.values()]
        scored.append((iqm(np.array([s["mean_return"] for s in per_seed])), name, per_seed))
    if scored:
        _, name, per_seed = max(scored)
        out[RUNGS[5]] = {"group": name, "seeds": len(per_seed),
                         **{k: float(iqm(np.array([s[k] for s in per_seed]))) for k in per_seed[0]}}
    for rung, klass in ((RUNGS[6], "kth"), (RUNGS[7], "valve")):
        m = _bound_metrics(records, valve, units, klass, conditions)
        if m is not None:
            out[rung] = {**m, "below_an_evaluated_policy_on": _bound_misses(rows, records, valve, units, klass,
                                                                            conditions)}
    return out


def _bound_misses(rows: Sequence[Mapping[str, Any]], records: Sequence[Mapping[str, Any]], valve: str, units: int,
                  klass: str, conditions: Sequence[Condition]) -> list[str]:
    """The conditions where an evaluated policy of the bound's class beats it (there it bounds nothing).

    Class ``kth`` bounds the policies that act through the threshold (threshold mode: the table, the learned
    schedules; the baseline at k_th >= 0.4, the threshold mode's range); class ``valve`` bounds every policy.
    """
    bound = {c: v for c, v in bound_returns(records, valve, units, klass).items() if c in set(conditions)}
    misses = set()
    for r in rows:
        c = condition_key(r)
        if r["valve"] != valve or c not in bound or r.get("experiment", "grid") not in NOMINAL_EXPERIMENTS:
            continue
        if klass == "kth" and not (r.get("action_mode") == "threshold"
                                   or (r["kind"] == "baseline" and float(r["kth"]) >= 0.4 - 1e-12)):
            continue
        if row_return(r) > bound[c] + 1e-9 * abs(bound[c]):
            misses.add(c)
    return [f"{a:g}/{b:g}" for a, b in sorted(misses)]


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
        if not rows_path.is_file():
            continue
        rows = read_rows(rows_path)
        # without a bound file the bound's rungs are left out (n/a), the others stand
        records = json.loads(bound_path.read_text())["records"] if bound_path.is_file() else []
        over_seeds = json.loads((rows_path.parent / "over_seeds.json").read_text())
        study = _reference_kths(over_seeds)
        conditions = sorted({condition_key(r) for r in rows if r["experiment"] == "grid"})
        entry: dict[str, Any] = {"conditions": [list(c) for c in conditions], "valves": {}}
        for valve in VALVES:
            if valve not in study:
                continue
            v_entry: dict[str, Any] = {"rungs": rungs(rows, records, valve, units, study[valve], conditions),
                                       "table_family": table_family(rows, valve)}
            v_entry["kth_schedule_cap"] = kth_schedule_cap(v_entry["rungs"])
            # the normalized scores as the evaluation computed them (evaluate.py --bound -> over_seeds.json)
            if valve in over_seeds.get("yardsticks", {}):
                v_entry["normalized"] = over_seeds["yardsticks"][valve]
            reference = [r for r in rows if r["valve"] == valve and abs(float(r["dtheta_deg"]) - 20.0) < 1e-9
                         and abs(float(r["mass_kg"]) - 2.2) < 1e-9]
            v_entry["reference_case_rows"] = len(reference)
            entry["valves"][valve] = v_entry
        entry["orv_vs_mvs"] = _orv_vs_mvs(entry)
        entry["targets"] = {"test": set_targets(rows, over_seeds, units)}
        gen = GENERALIZATION_ROWS[units]
        if gen.is_file():
            entry["targets"]["generalization"] = set_targets(
                read_rows(gen), json.loads((gen.parent / "over_seeds.json").read_text()), units)
        report["bundles"][str(units)] = entry
    report["bound_tradeoff"] = bound_tradeoff()
    if REFERENCE_ROWS.is_file() and BOUNDS[2].is_file():
        report["reference_case"] = reference_case(read_rows(REFERENCE_ROWS),
                                                  json.loads(BOUNDS[2].read_text())["records"],
                                                  json.loads((REFERENCE_ROWS.parent / "over_seeds.json").read_text()))
    return report


def kth_schedule_cap(rung: Mapping[str, Any]) -> float | None:
    """The most of the gap from the table to the valve-command bound a k_th schedule can close (mean returns):
    (k_th-schedule bound - table) / (valve bound - table); None without both bounds."""
    table, kth_bound, valve_bound = (rung.get(RUNGS[i]) for i in (3, 6, 7))
    if not (table and kth_bound and valve_bound):
        return None
    gap = valve_bound["mean_return"] - table["mean_return"]
    return float((kth_bound["mean_return"] - table["mean_return"]) / gap) if gap > 0 else None


def _wraps_table(rows: Sequence[Mapping[str, Any]], labels: Sequence[str]) -> bool:
    """Whether a group's models are residual policies on ``kth="table"`` (their run's config says so)."""
    sources = {str(r.get("source", "")) for r in rows if r["policy"] in labels}
    for source in sources:
        config = Path(source).parent / "config.json"
        if not config.is_file():
            return False
        kwargs = json.loads(config.read_text()).get("env_kwargs", {}) or {}
        if not (kwargs.get("action_mode") == "residual" and kwargs.get("kth") == "table"):
            return False
    return bool(sources)


def task_mass_range(units: int) -> tuple[float, float]:
    """The task distribution's tip masses of a bundle size (the envs' default; three muscles: their own)."""
    return UNITS3_MASS_RANGE_KG if units == 3 else VERSIONS[LATEST_VERSION].mass_range_kg


def set_targets(rows: Sequence[Mapping[str, Any]], over_seeds: Mapping[str, Any], units: int) -> dict[str, Any]:
    """Per valve and learned group, the targets on one evaluation's conditions (orv_gym.yardsticks.targets)."""
    out: dict[str, Any] = {}
    for valve in VALVES:
        tlabel = table_label(rows, valve)
        if tlabel is None:
            continue
        conditions = sorted({condition_key(r) for r in rows if r["valve"] == valve and r["policy"] == tlabel
                             and r["experiment"] == "grid"})
        best = per_condition_best(rows, valve, conditions)
        family = table_family(rows, valve)
        scored = over_seeds.get("yardsticks", {}).get(valve, {}).get("references", {}).get("table", {})
        groups = {}
        for name, seeds in sorted(seed_groups_of(rows, valve).items()):
            gap = scored.get("groups", {}).get(name, {}).get("iqm")
            groups[name] = group_targets(rows, seeds, valve, tlabel, best, family, gap,
                                         _wraps_table(rows, list(seeds.values())), conditions,
                                         mass_range=task_mass_range(units))
        out[valve] = {"conditions": [list(c) for c in conditions], "table_policy": tlabel, "groups": groups}
    return out


def _yes(flag: Any) -> str:
    return "n/a" if flag is None else ("**met**" if flag else "not met")


def targets_table(targets: Mapping[str, Any], only: Mapping[str, str] | None = None,
                  lead: Sequence[tuple[str, str]] = ()) -> str:
    """One row per (valve, learned group): the targets (a)-(e) of orv_gym.yardsticks.targets (``only``: the
    one group per valve to show; ``lead``: (header, cell) columns put first, the same on every row)."""
    rows = []
    for valve, v in targets.items():
        for name, t in v["groups"].items():
            if only is not None and only.get(valve) != name:
                continue
            a, b, d = t["a"], t["b"], t["d"]
            c, e = t.get("c"), t.get("e")
            gain = a["gain_over_table_iqm"]
            worst = max(p["worst_objective_ratio"] for p in t["per_seed"])
            fewest = min(p["no_worse_than_table"] for p in t["per_seed"])
            rows.append((
                *(cell for _, cell in lead), valve.upper(), name, t["seeds"],
                f"{t['mean_return_iqm_over_seeds']:.4f} / {t['table_mean_return']:.4f}",
                f"{gain['point']:+.4f} [{gain['ci'][0]:+.4f}, {gain['ci'][1]:+.4f}] {_yes(a['met'])}",
                f"{a['moonshot_conditions_above_per_condition_best']}/{t['conditions']}",
                f"{fewest}/{t['conditions']}, {worst:.2f}x; {b['seeds_met']}/{t['seeds']} seeds: {_yes(b['met'])}",
                "n/a" if c is None else (f"{c['gap_closed_iqm']['point']:.2f} [{c['gap_closed_iqm']['ci'][0]:.2f}, "
                                         f"{c['gap_closed_iqm']['ci'][1]:.2f}] {_yes(c['met'])}"),
                f"{d['seeds_met']}/{t['seeds']} seeds: {_yes(d['met'])}",
                "n/a" if e is None else f"{e['seeds_met']}/{t['seeds']} seeds: {_yes(e['met'])}",
            ))
    return markdown_table(
        [*(header for header, _ in lead), "valve", "group", "seeds", "mean return: group (IQM over seeds) / table",
         "(a) return gain over the table, IQM [95 % CI]", "(a) moonshot: conditions above the per-condition best k_th",
         "(b) fewest conditions no worse than the table, worst objective ratio; seeds that meet it",
         "(c) gap closed from the table to the bound, IQM [95 % CI]",
         "(d) efficiency at least the table family's at the seed's IAE",
         "(e) residual beats the table it wraps on every condition"], rows)


def generalization_check(test: Mapping[str, Any], gen: Mapping[str, Any]) -> list[str]:
    """Per group on both sets: whether the generalization draw's (a) gain and (c) gap closed are within 10 %."""
    out = []
    for valve, v in gen.items():
        for name, g in v["groups"].items():
            t = test.get(valve, {}).get("groups", {}).get(name)
            if t is None:
                continue
            parts = []
            for what, key in (("(a) gain", "a"), ("(c) gap closed", "c")):
                if key not in t or key not in g:
                    continue
                tv = t[key]["gain_over_table_iqm"]["point"] if key == "a" else t[key]["gap_closed_iqm"]["point"]
                gv = g[key]["gain_over_table_iqm"]["point"] if key == "a" else g[key]["gap_closed_iqm"]["point"]
                parts.append(f"{what} {gv:+.4f} against {tv:+.4f} on the test grid "
                             f"({'within' if within(tv, gv) else 'not within'} 10 %)")
            a = g["a"]
            if a.get("inside_mass_range") and a.get("beyond_mass_range", {}).get("conditions"):
                inside, beyond = a["inside_mass_range"], a["beyond_mass_range"]
                parts.append(f"mean gain {inside['mean_gain']:+.4f} on the {inside['conditions']} tasks inside the "
                             f"mass range and {beyond['mean_gain']:+.4f} on the {beyond['conditions']} beyond it "
                             f"(test grid: {t['a']['mean_gain_over_table']:+.4f})")
            if parts:
                out.append(f"{valve.upper()} {name}: " + "; ".join(parts) + ".")
    return out


def best_groups(entry: Mapping[str, Any]) -> dict[str, str]:
    """The best learned group of each valve (the rung's, by the IQM over seeds of the seeds' mean return)."""
    out = {}
    for valve, v in entry["valves"].items():
        best = v["rungs"].get(RUNGS[5])
        if best:
            out[valve] = best["group"]
    return out


def readme_targets(report: Mapping[str, Any]) -> list[str]:
    """The README's one table of the targets: each bundle size's best learned groups on each set."""
    tables, checks = [], []
    for units, entry in report["bundles"].items():
        only = best_groups(entry)
        targets = entry.get("targets", {})
        for set_name in ("test", "generalization"):
            if targets.get(set_name):
                n = len(next(iter(targets[set_name].values()))["conditions"])
                tables.append(targets_table(targets[set_name], only,
                                            lead=(("muscles", units), ("conditions", f"{set_name} ({n})"))))
        if "generalization" in targets and "test" in targets:
            checks += [c for c in generalization_check(targets["test"], targets["generalization"])
                       if any(c.startswith(f"{v.upper()} {g}:") for v, g in only.items())]
    if not tables:
        return []
    # one table: the first block's header, every block's rows
    body = [line for i, t in enumerate(tables) for line in t.splitlines()[(0 if i == 0 else 2):]]
    missed = sorted({key for entry in report["bundles"].values()
                     for set_targets in entry.get("targets", {}).values()
                     for valve, v in set_targets.items() for name, t in v["groups"].items()
                     if best_groups(entry).get(valve) == name
                     for key in "bcde" if key in t and not t[key]["met"]})
    why = {"b": "(b) and (e): some seeds still lose to the table on the easy rises, where it tracks to about "
                "5e-5 rad s and any residual is felt",
           "c": "(c) for the MVS with two muscles: its seeds lose to the table on up to half the conditions (the "
                "easy rises and the edge of recruitment), which offsets their gain on the hard ones",
           "d": "(d): the residual tracks better than any member of the table family and pays a little "
                "efficiency for it, so it is compared with the family's most accurate member"}
    notes = [why[k] for k in ("b", "c", "d") if k in missed or (k == "b" and "e" in missed)]
    miss_line = ([f"Not met, measured above; why (docs/learned-control.md): {'; '.join(notes)}."] if notes else [])
    return ["**The best learned groups against the learned-control targets** (every seed: "
            "[learned control](docs/learned-control.md)):", "", *body, "", *[f"- {c}" for c in checks],
            *[f"- {m}" for m in miss_line], ""]


def targets_markdown(entry: Mapping[str, Any], units: str, only: Mapping[str, str] | None = None) -> list[str]:
    lines = []
    targets = entry.get("targets", {})
    for set_name in ("test", "generalization"):
        if set_name not in targets or not targets[set_name]:
            continue
        n = len(next(iter(targets[set_name].values()))["conditions"])
        which = "the best learned group's" if only is not None else "the learned groups'"
        lines.append(f"**{units} muscles, {which} targets on the {set_name} "
                     f"{'grid' if set_name == 'test' else 'draw'} ({n} conditions):**\n")
        lines.append(targets_table(targets[set_name], only) + "\n")
    if "generalization" in targets and "test" in targets:
        checks = generalization_check(targets["test"], targets["generalization"])
        if only is not None:
            checks = [c for c in checks if any(c.startswith(f"{v.upper()} {g}:") for v, g in only.items())]
        lines += [f"- {s}" for s in checks] + [""]
    return lines


def reference_case(rows: Sequence[Mapping[str, Any]], records: Sequence[Mapping[str, Any]],
                   over_seeds: Mapping[str, Any]) -> dict[str, Any]:
    """Every rung on the study's reference case (20 deg, 2.2 kg; two muscles), where finding 1 is stated."""
    study = _reference_kths(over_seeds)
    conditions = [(20.0, 2.2)]
    entry: dict[str, Any] = {"conditions": [list(c) for c in conditions], "valves": {}}
    for valve in VALVES:
        if valve in study:
            entry["valves"][valve] = {"rungs": rungs(rows, records, valve, 2, study[valve], conditions)}
    entry["orv_vs_mvs"] = _orv_vs_mvs(entry)
    return entry


def _orv_vs_mvs(entry: Mapping[str, Any]) -> dict[str, Any]:
    valves = entry["valves"]
    return {rung: {"iae_ratio": valves["orv"]["rungs"][rung]["mean_iae"] / valves["mvs"]["rungs"][rung]["mean_iae"],
                   "efficiency_diff": valves["orv"]["rungs"][rung]["mean_efficiency"]
                   - valves["mvs"]["rungs"][rung]["mean_efficiency"]}
            for rung in RUNGS if all(rung in valves.get(v, {}).get("rungs", {}) for v in VALVES)}


def _n(x: float, spec: str = ".3g") -> str:
    return "n/a" if x is None or not math.isfinite(x) else format(x, spec)


def rung_table(entry: Mapping[str, Any]) -> str:
    rows = []
    for rung in RUNGS:
        misses = {v: len(entry["valves"].get(v, {}).get("rungs", {}).get(rung, {}).get(
            "below_an_evaluated_policy_on", [])) for v in VALVES}
        note = "; ".join(f"{v.upper()}: below an evaluated policy on {n} conditions, not converged there"
                         for v, n in misses.items() if n)
        cells = [rung + (f" ({note})" if note else "")]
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
    """Which valve tracks better at each rung (findings 1 and 4: the ORV's IAE below the MVS's, at k_th = 1)."""
    cmp = entry.get("orv_vs_mvs", {})
    rungs_ = [r for r in RUNGS if r in cmp]
    better = [r for r in rungs_ if cmp[r]["iae_ratio"] < 0.99]
    worse = [r for r in rungs_ if cmp[r]["iae_ratio"] > 1.01]
    level = [r for r in rungs_ if r not in better and r not in worse]

    def which(names: Sequence[str]) -> str:
        return "at every rung" if len(names) == len(rungs_) else "with " + ", ".join(names)

    parts = []
    if better:
        parts.append("the ORV tracks better (mean IAE more than 1 % below the MVS's) " + which(better))
    if worse:
        parts.append("the MVS tracks better (the ORV's mean IAE more than 1 % above) " + which(worse))
    if level:
        parts.append("the two are level (within 1 %) " + which(level))
    return "; ".join(parts) + "." if parts else "no rung has both valves."


def table_reports(units: int) -> dict[str, Any]:
    """The k_th tables' own reports (benchmarks/kth_table.py): scheme, selection, cost and scores per set."""
    out = {}
    for v in VALVES:
        path = OUT / f"kth_table_{v}_n{units}.json"
        if path.is_file():
            d = json.loads(path.read_text())
            out[v] = {"scheme": d["scheme"], "guard": d["guard"], "cost": d["cost"], "selection": d["selection"],
                      "sets": {name: {who: {k: e[who][k] for k in ("mean_objective", "mean_iae", "mean_efficiency")}
                                      for who in ("table", "per_condition_best", "global_kth")}
                               for name, e in d["sets"].items()},
                      "conditions": {name: len(e["conditions"]) for name, e in d["sets"].items()}}
    return out


def table_section(tables: Mapping[str, Any]) -> str:
    rows = []
    for v, t in tables.items():
        for name in ("validation", "test", "generalization"):
            e = t["sets"][name]
            rows.append([v.upper(), f"{t['scheme']} (guard {t['guard']:g})", name, str(t["conditions"][name]),
                         f"{e['table']['mean_objective']:.4f}", f"{e['per_condition_best']['mean_objective']:.4f}",
                         f"{e['global_kth']['mean_objective']:.4f}"])
    costs = "; ".join(f"{v.upper()} {t['cost']['total_wall_s']:.0f} s" for v, t in tables.items())
    return (markdown_table(["valve", "scheme (chosen on validation)", "set", "conditions",
                            "table: mean objective", "per-condition best k_th", "global k_th"], rows)
            + f"\n\nThe sweep's cost (every set, one process, shared machine): {costs}.\n")


def bound_section(units: int) -> str:
    path = BOUNDS[units]
    if not path.is_file():
        return "No bound file.\n"
    data = json.loads(path.read_text())
    rows = []
    for key, sm in sorted(data["summary"].items()):
        valve, n, klass, energy = key.split("|")
        recs = [r for r in data["records"] if r["valve"] == valve and f"n{r['units']}" == n and r["class"] == klass
                and f"e{r['reward_energy']:g}" == energy]
        if not recs:
            continue
        frac = {f: float(np.mean([r["best_at"][f] for r in recs])) for f in ("0.5", "0.75", "1.0")}
        rows.append([valve.upper(), klass, energy.removeprefix("e"), str(sm["conditions"]),
                     "yes" if sm["holds_everywhere"] else "**no**", f"{frac['0.5']:.4f}", f"{frac['0.75']:.4f}",
                     f"{frac['1.0']:.4f}", str(sm["evaluations"]), f"{sm['wall_s']:.0f}"])
    return markdown_table(["valve", "class", "energy weight", "conditions", "at least every candidate",
                           "mean best return at 50 % of the budget", "at 75 %", "at 100 %", "evaluations",
                           "wall s"], rows) + "\n"


def bound_tradeoff() -> dict[str, list[dict[str, Any]]]:
    """The bound's own efficiency-against-IAE trade-off (valve commands): per valve and energy weight, the means
    over the trade-off's conditions (bound_tradeoff.json, and bound_n2.json for the env's own weight)."""
    if not TRADEOFF.is_file():
        return {}
    records = list(json.loads(TRADEOFF.read_text())["records"])
    conditions = sorted({condition_key(r) for r in records})
    if BOUNDS[2].is_file():
        records += [r for r in json.loads(BOUNDS[2].read_text())["records"]
                    if r["class"] == "valve" and condition_key(r) in set(conditions)]
    out: dict[str, list[dict[str, Any]]] = {}
    for v in VALVES:
        for w in sorted({float(r["reward_energy"]) for r in records if r["valve"] == v}):
            pick = [r for r in records if r["valve"] == v and abs(float(r["reward_energy"]) - w) <= 1e-12
                    and r["class"] == "valve"]
            if {condition_key(r) for r in pick} != set(conditions):
                continue
            # each other weight's bound sequence scored at this weight (its supply energy from its own return):
            # a bound below one of them on a condition has not converged there
            beaten, largest_gain = 0, 0.0
            for r in pick:
                gain = 0.0
                for other in records:
                    w2 = float(other["reward_energy"])
                    if (other["valve"] != v or other["class"] != "valve" or w2 <= 0
                            or condition_key(other) != condition_key(r)):
                        continue
                    energy = -(float(other["return"]) + 100.0 * float(other["iae"])) / w2
                    gain = max(gain, -(100.0 * float(other["iae"]) + w * energy) - float(r["return"]))
                if gain > 1e-9:
                    beaten += 1
                    largest_gain = max(largest_gain, gain)
            out.setdefault(v, []).append({
                "energy_weight": w, "conditions": [list(c) for c in conditions],
                "conditions_beaten_by_another_weights_sequence": beaten,
                "largest_gain_from_another_weights_sequence": largest_gain,
                "mean_iae": float(np.mean([r["iae"] for r in pick])),
                "mean_efficiency": float(np.mean([r["efficiency"] for r in pick])),
                "mean_return": float(np.mean([r["return"] for r in pick]))})
    return out


def tradeoff_section(tradeoff: Mapping[str, Sequence[Mapping[str, Any]]]) -> str:
    rows = [[v.upper(), f"{t['energy_weight']:g}", f"{t['mean_iae']:.3e}", f"{t['mean_efficiency']:.4f}",
             f"{t['mean_return']:.4f}", str(t["conditions_beaten_by_another_weights_sequence"]),
             f"{t['largest_gain_from_another_weights_sequence']:.4f}"]
            for v, ts in tradeoff.items() for t in ts]
    conds = next(iter(tradeoff.values()))[0]["conditions"] if tradeoff else []
    where = ", ".join(f"{a:g}/{b:g}" for a, b in conds)
    return (f"On {len(conds)} conditions ({where}), the bound on the valve commands for each weight of the energy "
            "term (the return at that weight):\n\n"
            + markdown_table(["valve", "energy weight (per J)", "mean IAE (rad s)", "mean efficiency",
                              "mean return at that weight",
                              "conditions where another weight's sequence scores better at this weight "
                              "(not converged)", "largest such gain in return"], rows)
            + "\n\nThe energy term is a near-constant floor under the return: the bound's efficiency hardly moves "
            "with its weight, and where another weight's sequence beats a bound at its own weight, the optimizer "
            "had not converged there (a lower bound on the true trade-off).\n")


def summary_markdown(report: Mapping[str, Any]) -> str:
    lines = ["# Yardsticks: ORV against MVS at every rung, learned groups against the bound\n",
             f"Generated by `{COMMAND}` from the result files; every number is in `yardsticks.json`.\n"]
    if "reference_case" in report:
        lines.append("## The reference case (20 deg, 2.2 kg, two muscles)\n")
        lines.append(rung_table(report["reference_case"]) + "\n")
        lines.append(f"On the reference case {verdict(report['reference_case'])}\n")
    for units, entry in report["bundles"].items():
        lines.append(f"## {units} muscles: the test grid ({len(entry['conditions'])} conditions)\n")
        lines.append(rung_table(entry) + "\n")
        lines.append(f"At this bundle size {verdict(entry)}\n")
        lines.append("### Normalized scores: the share of the gap from the reference to the bound (valve commands)"
                     " closed\n")
        lines.append(normalized_table({v: e["normalized"] for v, e in entry["valves"].items()
                                       if "normalized" in e}) + "\n")
        lines.append("### The per-task k_th tables\n")
        lines.append(table_section(table_reports(int(units))))
        lines.append("### The bound's convergence (every condition of its file, the reference case included)\n")
        lines.append(bound_section(int(units)))
    if report.get("bound_tradeoff"):
        lines.append("## The bound's own trade-off of efficiency against tracking\n")
        lines.append(tradeoff_section(report["bound_tradeoff"]))
    return "\n".join(lines)


def learned_sentences(entry: Mapping[str, Any]) -> list[str]:
    """What the learned groups are worth against the table and the bound, per valve, from the report's numbers."""
    out = []
    for v in VALVES:
        vals = entry["valves"].get(v)
        if not vals or "normalized" not in vals or "references" not in vals["normalized"]:
            continue
        r = vals["rungs"]
        best = r.get(RUNGS[5])
        ref = vals["normalized"]["references"].get("table")
        if not best or not ref or best["group"] not in ref.get("groups", {}):
            continue
        g = ref["groups"][best["group"]]["iqm"]
        p = ref.get("probability_of_improvement", {}).get(f"{best['group']} > per-condition best k_th")
        words = (f"{v.upper()}: the best learned group ({best['group']}, {best['seeds']} seeds) has a mean return of "
                 f"{best['mean_return']:.4f} (IQM over seeds) against the per-task table's "
                 f"{r[RUNGS[3]]['mean_return']:.4f}, the per-condition best k_th's "
                 f"{r[RUNGS[4]]['mean_return']:.4f} and "
                 f"the bound's {r[RUNGS[7]]['mean_return']:.4f}; it closes {g['point']:.2f} "
                 f"[{g['ci'][0]:.2f}, {g['ci'][1]:.2f}] of the gap from the table to the bound (IQM over seed x "
                 "condition, 95 % CI)")
        if p:
            words += f", and beats the per-condition best k_th with probability {p['point']:.2f}"
        groups = {n: x["iqm"]["point"] for n, x in ref["groups"].items() if x["kind"] == "learned"}
        beat = sorted(n for n, point in groups.items() if point > 0)
        words += (". No learned group beats the per-task table (every group's IQM of the gap closed from it is "
                  "at or below 0)" if not beat else f". The groups above the per-task table: {', '.join(beat)}")
        out.append(words + ".")
    return out


def readme_block(report: Mapping[str, Any]) -> str:
    lines = [README_START, "", "![ORV against MVS at every rung](docs/figures/valves_every_rung.png)", ""]
    for units, entry in report["bundles"].items():
        lines += [f"**{units} muscles** ({len(entry['conditions'])} test conditions; mean over them):", "",
                  rung_table(entry), "", f"With {units} muscles {verdict(entry)}", ""]
        lines += [f"- {s}" for s in learned_sentences(entry)] + [""]
    lines += readme_targets(report)
    if "reference_case" in report:
        ref = report["reference_case"]
        lines += ["**The reference case** (20 deg, 2.2 kg), where the study states the ORV's edge (finding 1):", "",
                  rung_table(ref), "", f"On the reference case {verdict(ref)}", ""]
    lines.append(README_END)
    return "\n".join(lines)


def replace_readme_block(readme: str, block: str) -> str:
    start, end = readme.find(README_START), readme.find(README_END)
    if start < 0 or end < start:
        raise ValueError(f"the README has no yardsticks block ({README_START} ... {README_END})")
    return readme[:start] + block + readme[end + len(README_END):]


def learned_markdown(report: Mapping[str, Any]) -> str:
    """The learned-control page's part: what the learned groups are worth against the table and the bound."""
    lines = [f"Generated by `{COMMAND}` (`docs/results/yardsticks/learned.md`).\n"]
    for units, entry in report["bundles"].items():
        lines.append(f"**{units} muscles, test grid:**\n")
        lines += [f"- {s}" for s in learned_sentences(entry)] + [""]
        lines.append(normalized_table({v: e["normalized"] for v, e in entry["valves"].items()
                                       if "normalized" in e}) + "\n")
        lines += targets_markdown(entry, units)
    return "\n".join(lines)


def figure(report: Mapping[str, Any], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bundles = list(report["bundles"].items())
    fig, axes = plt.subplots(1, len(bundles), figsize=(6.0 * len(bundles) + 2.6, 5.2), squeeze=False)
    colors = {"orv": "tab:blue", "mvs": "tab:orange"}
    markers = {RUNGS[0]: "h", RUNGS[1]: "o", RUNGS[2]: "s", RUNGS[3]: "D", RUNGS[4]: "v", RUNGS[5]: "P",
               RUNGS[6]: "*", RUNGS[7]: "X"}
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
        ax.set_ylim(top=max(ax.get_ylim()[1], 0.585))
        ax.set_ylabel("mean efficiency")
        ax.set_title(f"{units} muscles: ORV (blue) against MVS (orange)")
        ax.grid(alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="center right")
    fig.tight_layout(rect=(0.0, 0.0, 1.0 - 2.4 / fig.get_figwidth(), 1.0))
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
                    "mean_return": float(np.mean([row_return(r) for r in rs]))})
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
    ap.add_argument("--readme", type=Path, default=README, help="the README whose yardsticks block is rewritten")
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if the README's block is stale")
    args = ap.parse_args(argv)
    report = build()
    if not report["bundles"]:
        raise SystemExit("no bundle has its evaluation rows")
    readme = args.readme.read_text()
    new_readme = replace_readme_block(readme, readme_block(report))
    if args.check:
        if new_readme != readme:
            print(f"{args.readme}: the yardsticks block is stale; run {COMMAND}")
            return 1
        return 0
    atomic_write_text(args.readme, new_readme)
    atomic_write_text(args.out / "yardsticks.json", json.dumps(report, indent=1) + "\n")
    atomic_write_text(args.out / "summary.md", summary_markdown(report))
    atomic_write_text(args.out / "learned.md", learned_markdown(report))
    figure(report, args.figures / "valves_every_rung.png")
    print(f"wrote {args.out / 'yardsticks.json'}, {args.out / 'summary.md'}, {args.figures / 'valves_every_rung.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
