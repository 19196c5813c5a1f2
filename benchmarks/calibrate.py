"""Rerun the calibration of docs/model.md: which model variant reproduces the study's reference case.

    python benchmarks/calibrate.py            # writes benchmarks/results/calibration.{md,json}
    python benchmarks/calibrate.py --procs 1

The reference case is ``ArmTask()`` (20 deg half-cosine rise in 0.5 s ending at
0 deg, 2.2 kg tip mass). Swept, for both valves, as dotted-name overrides of
``preset("default", valve_type=...)``:

* ``arm.inertia_model``           in {"tip_gravity_only", "rigid"}
* ``valve.nominal_pressure_drop_pa`` in {350e3, 3.5e6, 10e6, 20e6, 40e6} (the study's
  table, the G761 rating, and smaller flow coefficients up to the calibrated one)
* ``valve.crossflow_rule``        in {"max", "min", "none"} (ORV only: the MVS
  has no cross-flow, so it runs once per dp_N with the preset's rule)
* ``arm.bundle_offset_m``         in {0.0135, 0.014, 0.0145}

Per row: the recruitment angle (first entry of ``metrics["recruit_angles_deg"]``,
or "at start" if the recruitment state is already 2 at t = 0), the dip
(``metrics["dip_deg"]``: largest reference - angle in the 0.15 s after a
recruitment), the overshoot over that same window (largest angle - reference;
computed here from the trajectory, to tell a dip from an overshoot), IAE,
max |error|, efficiency, and the status of the two hardest grid tasks
(45 deg with 2.2 kg and with 1.0 kg).

Per (inertia model, x_b0): does the whole condition grid (rises 20..45 deg,
masses 1.0..2.2 kg) stay inside the muscle's strain window? ``task.apply``
is called for every grid task (it raises ParameterError otherwise).

The row that equals the current ``preset("default")`` is marked with ``*``
(its values are read from the preset, not assumed).

Fit: with the default's inertia, rule and x_b0, the dp_N at which the ORV
dips 2.00 deg (bisection on log dp_N), and what the MVS does there. The dip
is the same under both controller laws (the corrected law changes nothing
before the recruited muscle is taut); the rows use the default (corrected) law.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from orv_gym.atomic_files import atomic_write_text  # noqa: E402
from orv_gym.metrics import DIP_WINDOW_S, recruitment_events  # noqa: E402
from orv_gym.params import ParameterError, preset  # noqa: E402
from orv_gym.simulation import ArmTask, condition_grid, simulate_arm  # noqa: E402

RESULTS = REPO / "benchmarks" / "results"

STUDY_FACTS = (
    "recruitment of muscle 2 begins at about -13 deg",
    "the ORV dips about 2 deg at recruitment (the study's reference-case run is the ORV's)",
    "a dip, not an overshoot",
    "the MVS's dwell is longer than the ORV's",
)
STUDY_RECRUIT_DEG = -13.0
STUDY_DIP_DEG = 2.0

INERTIA_MODELS = ("tip_gravity_only", "rigid")
PRESSURE_DROPS_PA = (350e3, 3.5e6, 10e6, 20e6, 40e6)
CROSSFLOW_RULES = ("max", "min", "none")
BUNDLE_OFFSETS_M = (0.0135, 0.014, 0.0145)
EXTREME_TASKS = (ArmTask(rise_deg=45.0, tip_mass_kg=2.2), ArmTask(rise_deg=45.0, tip_mass_kg=1.0))


# ---------------------------------------------------------------------------
# the rows


def variants() -> list[dict]:
    rows = []
    for inertia, dp, xb0 in itertools.product(INERTIA_MODELS, PRESSURE_DROPS_PA, BUNDLE_OFFSETS_M):
        for rule in CROSSFLOW_RULES:
            rows.append({"valve": "orv", "inertia": inertia, "dp_pa": dp, "rule": rule, "xb0_m": xb0})
        rows.append({"valve": "mvs", "inertia": inertia, "dp_pa": dp, "rule": None, "xb0_m": xb0})
    return rows


def params_for(row: dict):
    overrides = {
        "arm.inertia_model": row["inertia"],
        "valve.nominal_pressure_drop_pa": row["dp_pa"],
        "arm.bundle_offset_m": row["xb0_m"],
    }
    if row["rule"] is not None:
        overrides["valve.crossflow_rule"] = row["rule"]
    return preset("default", valve_type=row["valve"], **overrides)


def overshoot_after_recruitment_deg(traj, t_end: float) -> float | None:
    """Largest angle - reference (deg) in the dip window after any recruitment (positive = overshoot)."""
    events = [i for i in recruitment_events(traj.time, traj.recruitment) if traj.time[i] <= t_end + 1e-12]
    if not events:
        return None
    worst = -math.inf
    for i in events:
        mask = (traj.time >= traj.time[i] - 1e-12) & (traj.time <= traj.time[i] + DIP_WINDOW_S + 1e-12)
        worst = max(worst, float(np.max(traj.angle[mask] - traj.reference[mask])))
    return math.degrees(worst)


def recruitment_sequence(traj) -> str:
    """Every change of the recruitment state, e.g. '2@0.000 -> 1@0.269 -> 2@0.500' (state@time s)."""
    rec = traj.recruitment
    changes = np.nonzero(rec[1:] != rec[:-1])[0] + 1
    parts = [f"{int(rec[0])}@0.000"] + [f"{int(rec[i])}@{traj.time[i]:.3f}" for i in changes]
    return " -> ".join(parts)


def dip_window_s(traj, t_end: float) -> float | None:
    """Length of the shortest post-recruitment window metrics.dip_deg looked at (< 0.15 s: cut off by t_end)."""
    events = [i for i in recruitment_events(traj.time, traj.recruitment) if traj.time[i] <= t_end + 1e-12]
    if not events:
        return None
    return min(min(DIP_WINDOW_S, float(traj.time[-1] - traj.time[i])) for i in events)


def run_row(row: dict) -> dict:
    """One calibration row: the reference case plus the two extreme grid tasks."""
    out = dict(row)
    started = time.perf_counter()
    try:
        params = params_for(row)
        task = ArmTask()
        r = simulate_arm(params, task)
        m = r.metrics
        traj = r.trajectory
        if traj.recruitment[0] >= 2:
            recruit = "at start"
        elif m["recruit_angles_deg"]:
            recruit = float(m["recruit_angles_deg"][0])
        else:
            recruit = None  # never recruited within the rise
        out.update(
            status=r.status,
            recruit_deg=recruit,
            dip_deg=m["dip_deg"],
            overshoot_deg=overshoot_after_recruitment_deg(traj, task.period_s),
            overshoot_rise_deg=math.degrees(float(np.max(traj.angle - traj.reference))),
            recruitment_sequence=recruitment_sequence(traj),
            dip_window_s=dip_window_s(traj, task.period_s),
            iae_rad_s=m["iae"],
            max_abs_error_deg=m["max_abs_error_deg"],
            final_error_deg=m["final_error_deg"],
            efficiency=m["efficiency"],
            dwell_s=m["dwell_s"],
            late_error_deg=m["late_error_deg"],
            reslack_count=m["reslack_count"],
        )
    except (ParameterError, RuntimeError, ValueError) as exc:
        out.update(status=f"error: {exc}")
    extremes = {}
    for t in EXTREME_TASKS:
        key = f"{t.rise_deg:g}deg_{t.tip_mass_kg:g}kg"
        try:
            extremes[key] = simulate_arm(params_for(row), t).status
        except (ParameterError, RuntimeError, ValueError) as exc:
            extremes[key] = f"error: {exc}"
    out["extreme_status"] = extremes
    out["wall_s"] = time.perf_counter() - started
    return out


def window_check(inertia: str, xb0: float) -> dict:
    """Does every condition-grid task pass ``task.apply`` (strain window at start and end)?"""
    base = preset("default", **{"arm.inertia_model": inertia, "arm.bundle_offset_m": xb0})
    tasks = condition_grid()
    failures = []
    for t in tasks:
        try:
            t.apply(base)
        except ParameterError as exc:
            failures.append({"rise_deg": t.rise_deg, "tip_mass_kg": t.tip_mass_kg, "error": str(exc)})
    return {"inertia": inertia, "xb0_m": xb0, "tasks": len(tasks), "apply_failures": failures}


def _window_job(args):
    return window_check(*args)


# ---------------------------------------------------------------------------
# the current default and the comparison with the study


def default_values() -> dict:
    d = preset("default")
    return {
        "inertia": d.arm.inertia_model,
        "dp_pa": d.valve.nominal_pressure_drop_pa,
        "rule": d.valve.crossflow_rule,
        "xb0_m": d.arm.bundle_offset_m,
        "valve_type": d.valve_type,
    }


def is_default(row: dict, dflt: dict) -> bool:
    same = (
        row["inertia"] == dflt["inertia"]
        and math.isclose(row["dp_pa"], dflt["dp_pa"])
        and math.isclose(row["xb0_m"], dflt["xb0_m"])
    )
    return same and (row["rule"] is None or row["rule"] == dflt["rule"])


def shape(row: dict) -> str:
    """'dip' if the post-recruitment error is a lag, 'overshoot' if the arm runs ahead more than it lags."""
    dip, over = row.get("dip_deg"), row.get("overshoot_deg")
    if dip is None or over is None:
        return "n/a"
    win = row.get("dip_window_s")
    if win is not None and win < DIP_WINDOW_S - 1e-9:
        return "n/a (window cut)"
    if dip > 0 and dip >= over:
        return "dip"
    return "overshoot"


def close_to_study(row: dict) -> bool:
    """Crude agreement flag (ORV rows): recruit within 1 deg of -13, dip in [1.5, 2.5] deg, and a dip."""
    rec, dip = row.get("recruit_deg"), row.get("dip_deg")
    return (
        row["valve"] == "orv" and isinstance(rec, float) and abs(rec - STUDY_RECRUIT_DEG) <= 1.0
        and dip is not None and 1.5 <= dip <= 2.5 and shape(row) == "dip"
        and row.get("dip_window_s") is not None and row["dip_window_s"] >= DIP_WINDOW_S - 1e-9
    )


# ---------------------------------------------------------------------------
# output


def fmt(value, spec: str, none: str = "n/a") -> str:
    if value is None:
        return none
    if isinstance(value, str):
        return value
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return format(value, spec)


def markdown(rows: list[dict], windows: list[dict], dflt: dict, meta: dict) -> str:
    lines = ["# Calibration rerun (benchmarks/calibrate.py)", ""]
    lines.append("Study facts to compare against:")
    lines += [f"- {fact}" for fact in STUDY_FACTS]
    lines += [
        "",
        f"Reference case: ArmTask() = {ArmTask()}.",
        f"Current default (`preset(\"default\")`): inertia_model={dflt['inertia']}, "
        f"nominal_pressure_drop_pa={dflt['dp_pa']:g}, crossflow_rule={dflt['rule']}, "
        f"bundle_offset_m={dflt['xb0_m']:g}. Rows equal to it are marked `*`.",
        f"Code: HEAD {meta.get('git_head')}, dirty files {meta.get('dirty_files')}; run took "
        f"{meta['wall_s']:.1f} s with {meta['procs']} processes.",
        "",
        "Columns: recruit = angle (deg) where the recruitment state first rises to 2; dip = largest "
        "reference - angle (deg) in the 0.15 s after recruitment; over = largest angle - reference (deg) "
        "in the same window; over rise = largest angle - reference (deg) anywhere in the rise; "
        "recruitment = every change of the recruitment state as state@time (s); a dip/over window "
        "shorter than 0.15 s (recruitment near the end of the rise) is flagged `(w=...)`; IAE in rad s over the 0.5 s rise; eff = W_bundle / E_in; "
        "dwell = recruitment to the recruited muscle taut (s); late = largest |error| (deg) from 0.15 s "
        "after recruitment to the end; re-slack = times the recruited muscle went slack again; "
        "45/2.2, 45/1.0 = status of those grid tasks; study? = ORV rows: recruit within 1 deg of -13, "
        "dip in [1.5, 2.5] deg over a full 0.15 s window, and a dip.",
        "",
        "| | valve | inertia | dp_N (kPa) | rule | x_b0 (mm) | status | recruit (deg) | dip (deg) | "
        "over (deg) | shape | over rise (deg) | recruitment | dwell (s) | late (deg) | re-slack | "
        "IAE (rad s) | max abs err (deg) | eff | 45/2.2 | 45/1.0 | study? |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ext = r.get("extreme_status", {})
        win = r.get("dip_window_s")
        flag = f" (w={win:.3f} s)" if win is not None and win < DIP_WINDOW_S - 1e-9 else ""
        lines.append(
            "| " + " | ".join([
                "*" if r["is_default"] else "",
                r["valve"].upper(),
                r["inertia"],
                f"{r['dp_pa'] / 1e3:g}",
                r["rule"] or "-",
                f"{r['xb0_m'] * 1e3:g}",
                str(r.get("status")),
                fmt(r.get("recruit_deg"), ".2f", none="none"),
                fmt(r.get("dip_deg"), ".2f") + flag,
                fmt(r.get("overshoot_deg"), ".2f") + flag,
                shape(r),
                fmt(r.get("overshoot_rise_deg"), ".2f"),
                str(r.get("recruitment_sequence")),
                fmt(r.get("dwell_s"), ".3f"),
                fmt(r.get("late_error_deg"), ".2f"),
                str(r.get("reslack_count")),
                fmt(r.get("iae_rad_s"), ".5f"),
                fmt(r.get("max_abs_error_deg"), ".2f"),
                fmt(r.get("efficiency"), ".3f"),
                str(ext.get("45deg_2.2kg")),
                str(ext.get("45deg_1kg")),
                "yes" if r["close_to_study"] else "",
            ]) + " |"
        )
    lines += [
        "",
        "## Condition grid inside the muscle window",
        "",
        "Every task of condition_grid() (rises 20..45 deg x masses 1.0..2.2 kg) through `task.apply`; "
        "the 45 deg statuses are those of all rows with that inertia model and x_b0 (both valves, "
        "both dp_N, all rules).",
        "",
        "| inertia | x_b0 (mm) | task.apply passes | 45 deg / 2.2 kg | 45 deg / 1.0 kg |",
        "|---|---|---|---|---|",
    ]
    for w in windows:
        lines.append(
            f"| {w['inertia']} | {w['xb0_m'] * 1e3:g} | {w['tasks'] - len(w['apply_failures'])}/{w['tasks']} | "
            f"{w['extreme_45_2.2']} | {w['extreme_45_1.0']} |"
        )
        for f in w["apply_failures"]:
            lines.append(f"|  | | fails: {f['rise_deg']:g} deg / {f['tip_mass_kg']:g} kg: {f['error']} | | |")
    return "\n".join(lines) + "\n"


def summarize_statuses(statuses: list[str]) -> str:
    counts: dict[str, int] = {}
    for s in statuses:
        counts[s] = counts.get(s, 0) + 1
    if list(counts) == ["ok"]:
        return f"ok ({counts['ok']}/{len(statuses)})"
    return ", ".join(f"{k}: {v}" for k, v in counts.items()) + " (NOT all ok)"


def git_meta() -> dict:
    import subprocess

    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "orv_gym"], cwd=REPO,
                               capture_output=True, text=True).stdout.split("\n")
        return {"git_head": head, "dirty_files": [d.strip() for d in dirty if d.strip()]}
    except (OSError, subprocess.CalledProcessError):
        return {"git_head": None, "dirty_files": None}


def fit_orv_dip(dflt: dict, target_deg: float = STUDY_DIP_DEG, lo_pa: float = 3.5e6, hi_pa: float = 80e6) -> dict:
    """dp_N (default inertia, rule, x_b0) at which the ORV's reference-case dip is ``target_deg``."""
    def row(valve, dp):
        return run_row({"valve": valve, "inertia": dflt["inertia"], "dp_pa": dp,
                        "rule": dflt["rule"] if valve == "orv" else None, "xb0_m": dflt["xb0_m"]})

    f_lo, f_hi = row("orv", lo_pa)["dip_deg"] - target_deg, row("orv", hi_pa)["dip_deg"] - target_deg
    if not (f_lo < 0.0 < f_hi):
        return {"found": False, "dip_at_bounds_deg": [f_lo + target_deg, f_hi + target_deg]}
    for _ in range(30):
        mid = math.sqrt(lo_pa * hi_pa)
        f_mid = row("orv", mid)["dip_deg"] - target_deg
        if f_mid < 0.0:
            lo_pa = mid
        else:
            hi_pa = mid
        if hi_pa / lo_pa < 1.001:
            break
    dp = math.sqrt(lo_pa * hi_pa)
    return {"found": True, "dp_pa": dp, "orv": row("orv", dp), "mvs": row("mvs", dp)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--procs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--md", type=Path, default=RESULTS / "calibration.md")
    ap.add_argument("--json", type=Path, default=RESULTS / "calibration.json")
    args = ap.parse_args(argv)

    print("Study facts to compare against:")
    for fact in STUDY_FACTS:
        print(f"  - {fact}")
    print(flush=True)

    started = time.perf_counter()
    # compile / load numba's cache once here, so the workers (forked) start warm
    simulate_arm(preset("default"))
    rows = variants()
    window_jobs = list(itertools.product(INERTIA_MODELS, BUNDLE_OFFSETS_M))
    with mp.Pool(args.procs) as pool:
        results = pool.map(run_row, rows, chunksize=1)
        windows = pool.map(_window_job, window_jobs)
    wall = time.perf_counter() - started

    dflt = default_values()
    for r in results:
        r["is_default"] = is_default(r, dflt)
        r["shape"] = shape(r)
        r["close_to_study"] = close_to_study(r)
    for w in windows:
        mine = [r for r in results if r["inertia"] == w["inertia"] and math.isclose(r["xb0_m"], w["xb0_m"])]
        w["extreme_45_2.2"] = summarize_statuses([r["extreme_status"]["45deg_2.2kg"] for r in mine])
        w["extreme_45_1.0"] = summarize_statuses([r["extreme_status"]["45deg_1kg"] for r in mine])
    n_default = sum(r["is_default"] for r in results)
    fit = fit_orv_dip(dflt)

    meta = {**git_meta(), "wall_s": wall, "procs": args.procs}
    text = markdown(results, windows, dflt, meta)
    if fit["found"]:
        o, v = fit["orv"], fit["mvs"]
        text += (
            f"\n## Fit: the ORV's 2 deg dip\n\nWith the default inertia, rule and x_b0, the ORV dips "
            f"{STUDY_DIP_DEG:.2f} deg at dp_N = {fit['dp_pa'] / 1e6:.2f} MPa (recruit {o['recruit_deg']:.2f} deg, "
            f"dwell {o['dwell_s']:.3f} s, late error {o['late_error_deg']:.2f} deg, re-slack {o['reslack_count']}). "
            f"The MVS there: dip {v['dip_deg']:.2f} deg, dwell {v['dwell_s']:.3f} s, late error "
            f"{v['late_error_deg']:.2f} deg, re-slack {v['reslack_count']}. The default uses "
            f"{dflt['dp_pa'] / 1e6:g} MPa.\n"
        )
    else:
        text += f"\n## Fit: no dp_N in range gives the ORV a 2 deg dip: {fit}\n"
    if n_default != 2:
        text += (f"\nNOTE: {n_default} rows match the current default (expected 2, one per valve): "
                 "the default lies outside the swept values.\n")
    print(text)
    atomic_write_text(args.md, text)
    payload = {
        "study_facts": list(STUDY_FACTS),
        "reference_case": dataclasses.asdict(ArmTask()),
        "default": dflt,
        "meta": meta,
        "rows": results,
        "grid_window": windows,
        "fit_orv_dip": fit,
    }
    atomic_write_text(args.json, json.dumps(payload, indent=2, default=str) + "\n")
    print(f"wrote {args.md} and {args.json} in {wall:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
