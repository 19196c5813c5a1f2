"""The evidence behind the corrected baseline's design (docs/model.md, section 7).

    python benchmarks/controller_design.py     # -> benchmarks/results/controller_design.{json,md}

For each controller variant, both valves: the reference case (re-slack count,
late error, dip, IAE), the study's 24-condition grid and the benchmark grid
(total re-slacks, largest late error, mean IAE) and the study's k_th sweep on
the reference case (re-slacks, IAE). Variants: the study's printed law; the
corrected law; the corrected law with its gain referral off
(``gain_reference_drop_pa`` so large that the factor is 1, leaving only the
ORV's cross-flow feedforward); and a sweep of the referral drop. (A pressure
floor for the recruited unit, holding the bundle-following flow at the
measured arm rate whenever its pressure fell below 10-80 kPa, was tried and
dropped: at the calibrated plant it added re-slacks on the grids.)
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from _common import write_json  # noqa: E402

from orv_gym.atomic_files import atomic_write_text  # noqa: E402
from orv_gym.params import ControllerParams, preset  # noqa: E402
from orv_gym.simulation import simulate_arm  # noqa: E402
from orv_gym.tasks import BENCHMARK_MASSES_KG, KTH_SWEEP, PAPER_RISES_DEG, ArmTask, condition_grid  # noqa: E402

RESULTS = REPO / "benchmarks" / "results"
OFF = 1e15  # a referral drop so large that the referral factor is 1

VARIANTS = {
    "study law": {"law": "study"},
    "corrected (default)": {},
    "corrected, referral off (ORV cross-flow feedforward only)": {"gain_reference_drop_pa": OFF},
    **{f"referral drop {d / 1e3:g} kPa": {"gain_reference_drop_pa": d} for d in (58e3, 100e3, 150e3, 300e3, 400e3)},
}


def evaluate(job):
    name, valve = job
    kwargs = VARIANTS[name]
    params = preset("default", valve_type=valve)
    ref = simulate_arm(params, ArmTask(), ControllerParams(**kwargs)).metrics
    grids = {}
    for grid, tasks in (("paper", condition_grid()),
                        ("benchmark", condition_grid(PAPER_RISES_DEG, BENCHMARK_MASSES_KG))):
        ms = [simulate_arm(params, t, ControllerParams(**kwargs)).metrics for t in tasks]
        rec = [m for m in ms if m["reslack_count"] is not None]
        grids[grid] = {
            "conditions": len(ms), "recruiting": len(rec),
            "reslack_total": int(sum(m["reslack_count"] for m in rec)),
            "conditions_with_reslack": int(sum(m["reslack_count"] > 0 for m in rec)),
            "late_error_max_deg": max((m["late_error_deg"] for m in rec if m["late_error_deg"] is not None),
                                      default=None),
            "mean_iae": float(np.mean([m["iae"] for m in ms])),
        }
    sweep = []
    for kth in KTH_SWEEP:
        m = simulate_arm(params, ArmTask(), ControllerParams(kth=kth, **kwargs)).metrics
        sweep.append({"kth": kth, "iae": m["iae"], "reslack_count": m["reslack_count"],
                      "late_error_deg": m["late_error_deg"]})
    keep = ("iae", "efficiency", "dip_deg", "dwell_s", "late_error_deg", "reslack_count", "max_abs_error_deg")
    return {"variant": name, "valve": valve, "settings": kwargs,
            "reference_case": {k: ref[k] for k in keep}, "grids": grids, "kth_sweep": sweep}


def fmt(v, spec):
    return "n/a" if v is None else format(v, spec)


def markdown(rows) -> str:
    lines = ["# Corrected baseline: design evidence (benchmarks/controller_design.py)", "",
             "Reference case 20 deg / 2.2 kg / 0.5 s, k_th = 1; grids: the study's 24 conditions and the "
             "benchmark grid (rises 20..45 deg x 1.4..2.2 kg, 30 conditions); late = largest |error| from "
             "0.15 s after recruitment to the end of the rise; re-slack = times the recruited muscle went "
             "slack again while the reference rises; k_th sweep re-slacks summed over the study's 7 values.", "",
             "| variant | valve | ref re-slack | ref late (deg) | ref dip (deg) | ref IAE | paper re-slack (conds) "
             "| paper late max (deg) | paper mean IAE | bench re-slack (conds) | bench mean IAE | k_th re-slacks "
             "| IAE k_th=0.8 / k_th=1 |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        rc, pg, bg, sw = r["reference_case"], r["grids"]["paper"], r["grids"]["benchmark"], r["kth_sweep"]
        by_kth = {s["kth"]: s["iae"] for s in sw}
        lines.append("| " + " | ".join([
            r["variant"], r["valve"].upper(), str(rc["reslack_count"]), fmt(rc["late_error_deg"], ".2f"),
            fmt(rc["dip_deg"], ".2f"), fmt(rc["iae"], ".5f"),
            f"{pg['reslack_total']} ({pg['conditions_with_reslack']})", fmt(pg["late_error_max_deg"], ".2f"),
            fmt(pg["mean_iae"], ".5f"), f"{bg['reslack_total']} ({bg['conditions_with_reslack']})",
            fmt(bg["mean_iae"], ".5f"), str(sum(s["reslack_count"] or 0 for s in sw)),
            fmt(by_kth[0.8] / by_kth[1.0], ".3f"),
        ]) + " |")
    return "\n".join(lines) + "\n"




def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--procs", type=int, default=2)
    args = ap.parse_args(argv)
    started = time.perf_counter()
    simulate_arm(preset("default"))  # compile / load the cache before forking
    jobs = [(name, valve) for name in VARIANTS for valve in ("orv", "mvs")]
    with mp.Pool(args.procs) as pool:
        rows = pool.map(evaluate, jobs, chunksize=1)
    text = markdown(rows)
    print(text)
    atomic_write_text(RESULTS / "controller_design.md", text)
    write_json(RESULTS / "controller_design.json", {"wall_s": time.perf_counter() - started, "rows": rows})
    print(f"wrote benchmarks/results/controller_design.{{md,json}} in {time.perf_counter() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
