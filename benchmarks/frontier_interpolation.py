"""How fine the baseline's k_th sweep must be for the frontier's interpolation (docs/model.md, section 13).

    python benchmarks/frontier_interpolation.py            # -> benchmarks/results/frontier_interpolation.json
    python benchmarks/frontier_interpolation.py --units 3 --mass 2.2 4.4 --out benchmarks/results/frontier_interpolation_units3.json

Runs the corrected baseline at every k_th of a fine sweep (default 0.2..1 in
steps of 0.005 - twice as fine as the default -, with 0.991..0.999 and 0.9995 near 1, where the ORV's curve
turns) on the evaluation conditions (default the held-out test grid), both
valves, on one worker. The fine points' frontier is the truth; for each
candidate sweep (the package's default, ``FRONTIER_KTH_SWEEP``, and coarser
and finer uniform ones) the frontier of its points alone is compared with it:

* at the fine sweep's Pareto points the candidate left out: the candidate's
  IAE at the point's efficiency over the point's IAE (> 1: the candidate
  overstates the baseline's IAE there, so a policy's ratio at that efficiency
  would be flattered by this factor), and the point's efficiency minus the
  candidate's efficiency at the point's IAE (> 0: a policy's efficiency gain
  would be flattered by this much);
* over the fine frontier's efficiency range (400 efficiencies): the same IAE
  factor against the fine frontier's interpolation;
* per condition, the matched baseline (the candidate's two neighbouring
  k_th values blended with the frontier's log-IAE weights at a held-out
  point's efficiency; the reference of the worst-condition ratios) over the
  held-out point's own IAE on that condition.

Also recorded: the wall time of the default sweep's episodes (one worker), the
cost ``evaluate.py --frontier`` adds to an evaluation on this grid.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from _common import load_average, machine_info, source_fingerprint, write_json  # noqa: E402

from orv_gym import evaluation  # noqa: E402
from orv_gym.atomic_files import atomic_write_text  # noqa: E402
from orv_gym.evaluation.frontier import (  # noqa: E402
    FRONTIER_KTH_SWEEP,
    Frontier,
    baseline_points,
    parse_kth_sweep,
)
from orv_gym.versions import LATEST_VERSION  # noqa: E402

RESULTS = REPO / "benchmarks" / "results"
FINE = "0.2:1:0.005,0.991:0.999:0.001,0.9995"
CANDIDATES = {
    "default": ",".join(f"{k:g}" for k in FRONTIER_KTH_SWEEP),
    "0.4:1:0.1 + 0.2, 0.3": "0.2,0.3,0.4:1:0.1",
    "0.4:1:0.05 + 0.2, 0.3": "0.2,0.3,0.4:1:0.05",
    "0.4:1:0.025 + 0.2, 0.3": "0.2,0.3,0.4:1:0.025",
    "0.4:1:0.02 + 0.2, 0.3": "0.2,0.3,0.4:1:0.02",
}


def compare(fine: Frontier, coarse: Frontier, dense: int = 400) -> dict:
    """The candidate frontier ``coarse`` against the ``fine`` one (module docstring); factors >= 1, gaps >= 0."""
    coarse_kth = {p.kth for p in coarse.points}
    held = [p for p in fine.pareto if p.kth not in coarse_kth]
    factors = [coarse.iae_at(p.efficiency) / p.iae for p in held]
    eff_errors = [p.efficiency - coarse.efficiency_at(p.iae) for p in held]
    lo, hi = fine.efficiency_range
    grid = np.linspace(lo, hi, dense) if hi > lo else np.array([lo])
    dense_factors = np.array([coarse.iae_at(e) / fine.iae_at(e) for e in grid])
    # the matched baseline per condition: the candidate's blend at a held-out point's efficiency against the point
    cond = [(coarse.matched_condition_iae(p.efficiency, c) / p.condition_iae[c], p.kth, c)
            for p in held for c in p.condition_iae]
    worst = max(cond, key=lambda x: abs(math.log(x[0])), default=None)
    factors_c = [x[0] for x in cond]
    return {
        "held_out_pareto_points": len(held),
        "max_flattering_iae_factor": max([1.0, *factors]),
        "max_conservative_iae_factor": 1.0 / min([1.0, *factors]),
        "max_flattering_efficiency": max([0.0, *eff_errors]),
        "max_conservative_efficiency": -min([0.0, *eff_errors]),
        "dense_max_flattering_iae_factor": max(1.0, float(dense_factors.max())),
        "dense_max_flattering_at_efficiency": float(grid[int(np.argmax(dense_factors))]),
        "dense_max_conservative_iae_factor": 1.0 / min(1.0, float(dense_factors.min())),
        "dense_factor_quantiles_5_50_95_99": np.quantile(dense_factors, [0.05, 0.5, 0.95, 0.99]).tolist(),
        "matched_condition_max_flattering_factor": max([1.0, *factors_c]),
        "matched_condition_max_conservative_factor": 1.0 / min([1.0, *factors_c]),
        "matched_condition_factor_quantiles_5_50_95": (np.quantile(factors_c, [0.05, 0.5, 0.95]).tolist()
                                                       if cond else []),
        "matched_condition_largest_error": ({"factor": worst[0], "held_out_kth": worst[1],
                                             "condition": f"{worst[2][0]:g}/{worst[2][1]:g}"} if worst else None),
    }


def analyse(rows: list[dict], conditions: list[tuple[float, float]], candidates: dict[str, list[float]]) -> dict:
    out: dict = {}
    for valve in sorted({r["valve"] for r in rows}):
        sel = [r for r in rows if r["valve"] == valve]
        fine = Frontier(baseline_points(sel, valve, conditions))
        entry: dict = {"fine": fine.to_json(), "candidates": {}}
        for name, kths in candidates.items():
            use = [r for r in sel if any(abs(r["kth"] - k) < 1e-12 for k in kths)]
            coarse = Frontier(baseline_points(use, valve, conditions))
            entry["candidates"][name] = {"kth": kths, "points": len(kths), "pareto_kth": [p.kth for p in coarse.pareto],
                                         **compare(fine, coarse)}
        out[valve] = entry
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--version", default=LATEST_VERSION, help="env version (default: the latest)")
    ap.add_argument("--units", type=int, default=2, help="muscles in the bundle (default 2)")
    ap.add_argument("--grid", default="test", help="evaluation grid (default: the held-out test grid)")
    ap.add_argument("--dtheta", type=float, nargs="+", default=None, help="rises (replace the grid's)")
    ap.add_argument("--mass", type=float, nargs="+", default=None, help="tip masses (replace the grid's)")
    ap.add_argument("--fine", default=FINE, help=f"the fine sweep (default {FINE})")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=RESULTS / "frontier_interpolation.json")
    ap.add_argument("--rows", type=Path, default=None, help="also write every roll-out's row here (results.csv format)")
    args = ap.parse_args(argv)
    started = time.perf_counter()
    conditions = evaluation.make_grid(args.grid, args.dtheta, args.mass)
    candidates = {name: parse_kth_sweep(text) for name, text in CANDIDATES.items()}
    kths = sorted(set(parse_kth_sweep(args.fine)).union(*candidates.values()), reverse=True)
    specs = [(evaluation.baseline_spec(k, version=args.version, units=args.units), ["orv", "mvs"]) for k in kths]
    jobs = evaluation.make_jobs(specs, conditions, workers=args.workers, experiment="frontier")
    results, _ = evaluation.run_jobs(jobs, workers=args.workers, progress=False)
    rows = [r for res in results for r in res.rows]
    if args.rows:
        atomic_write_text(args.rows, evaluation.csv_text(rows))
    default = set(FRONTIER_KTH_SWEEP)
    default_s = sum(res.wall_s for job, res in zip(jobs, results) if job.spec.kth in default)
    all_s = sum(res.wall_s for res in results)
    keys = [(c.dtheta_deg, c.mass_kg) for c in conditions]
    failures = sum(r["status"] != "ok" for r in rows)
    out = {
        "settings": {"version": args.version, "units": args.units, "grid": args.grid,
                     "conditions": [list(k) for k in keys], "fine_sweep": args.fine, "fine_kth": kths,
                     "candidates": CANDIDATES, "workers": args.workers},
        "machine": machine_info(source=source_fingerprint()),
        "failures": failures,
        "default_sweep": {"kth": list(FRONTIER_KTH_SWEEP), "episodes": 2 * len(default) * len(conditions),
                          "episode_wall_s_one_worker": default_s,
                          "s_per_episode": default_s / (2 * len(default) * len(conditions))},
        "fine_sweep_episode_wall_s": all_s,
        "valves": analyse(rows, keys, candidates),
    }
    out["wall_s"] = time.perf_counter() - started
    out["load_average_end"] = load_average()
    write_json(args.out, out)
    for valve, entry in out["valves"].items():
        for name, c in entry["candidates"].items():
            print(f"{valve} {name:22s} {c['points']:3d} k_th: IAE at matched efficiency flattered by <= "
                  f"{c['max_flattering_iae_factor']:.3f}x (conservative <= {c['max_conservative_iae_factor']:.3f}x; "
                  f"dense {c['dense_max_flattering_iae_factor']:.3f}x), efficiency gain by <= "
                  f"{c['max_flattering_efficiency']:.4f}; matched baseline per condition "
                  f"{c['matched_condition_max_flattering_factor']:.3f}x / "
                  f"{c['matched_condition_max_conservative_factor']:.3f}x")
    print(f"default sweep: {len(default)} k_th x 2 valves x {len(conditions)} conditions in "
          f"{default_s:.1f} s on one worker; {failures} failed roll-outs")
    print(f"wrote {args.out}")
    return 0 if math.isfinite(default_s) else 1


if __name__ == "__main__":
    sys.exit(main())
