"""Tune the per-task k_th tables (orv_gym.yardsticks.table) and score them against the global k_th.

For one valve and bundle size:

1. sweep the baseline at k_th 0.400, 0.405, ..., 1.000 (121 values, threshold mode) on
   * the tuning grid: 12 rises x 17 masses (two muscles) covering the task distribution with a margin
     (rises 18.75..46.25 deg, masses 0.85..2.45 kg; three muscles: 12 x 16, 1.525..3.775 kg), offset so that no
     point is a test-grid condition or the reference case;
   * a validation draw: 48 tasks uniform over the env's task distribution (seed 2601), disjoint from the rest;
     the interpolation scheme and its cliff guard are chosen on it (lowest mean objective);
   * the test grid and the reference case: scored only, never tuned on;
   * the generalization draw: 40 tasks uniform over the task distribution plus 8 with masses up to 10 % beyond
     its range (seed 2602): scored only, never tuned or selected on (the off-grid check of learned policies);
2. write the table (docs/results/yardsticks/kth_table_<valve>_n<units>.npz) and its report
   (docs/results/yardsticks/kth_table_<valve>_n<units>.json): the sweep's cost, the scheme selection, and for
   every scored set the table, the global k_th (docs/results/learned/search/kth_<valve>_best.json) and the
   best constant k_th of each condition chosen on that condition itself (an upper bound for any table), with
   mean return, IAE and efficiency; and the family over energy weights (the table's frontier).

    python benchmarks/kth_table.py --valve orv --units 2      # about 6 min of one core
    python benchmarks/kth_table.py --valve mvs --units 3

Every k_th a table picks is on the sweep's grid, so its score on a scored set is read off that set's sweep
exactly (the roll-out is the same episode); tests/test_kth_table.py replays some through gym.make.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orv_gym.atomic_files import atomic_write_text  # noqa: E402
from orv_gym.tasks import (  # noqa: E402
    REFERENCE_CONDITION,
    TEST_MASSES_KG,
    TEST_RISES_DEG,
    UNITS3_MASS_RANGE_KG,
    UNITS3_TEST_MASSES_KG,
)
from orv_gym.versions import LATEST_VERSION, VERSIONS  # noqa: E402
from orv_gym.yardsticks.kth_sweep import make_sweep_env, rollout_constant_kth  # noqa: E402
from orv_gym.yardsticks.table import SCHEMES, KthTable, objective_of  # noqa: E402

OUT = ROOT / "docs" / "results" / "yardsticks"
KTH_GRID = np.round(np.arange(0.4, 1.0 + 1e-9, 0.005), 6)
GUARDS = (0.0, 0.005, 0.01, 0.02, 0.03)
ENERGY_WEIGHTS = (0.0, 1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3, 1.0)  # the family; 1e-3 is the env's default
RISE_RANGE_DEG = (20.0, 45.0)
TUNING_RISES_DEG = tuple(18.75 + 2.5 * i for i in range(12))
VALIDATION_SEED, GENERALIZATION_SEED = 2601, 2602
N_VALIDATION, N_GENERALIZATION, N_BEYOND = 48, 40, 8


def mass_range(units: int) -> tuple[float, float]:
    return UNITS3_MASS_RANGE_KG if units == 3 else VERSIONS[LATEST_VERSION].mass_range_kg


def tuning_masses(units: int) -> tuple[float, ...]:
    if units == 3:
        return tuple(round(1.525 + 0.15 * j, 6) for j in range(16))
    return tuple(round(0.85 + 0.1 * j, 6) for j in range(17))


def test_conditions(units: int) -> list[tuple[float, float]]:
    masses = UNITS3_TEST_MASSES_KG if units == 3 else TEST_MASSES_KG
    return [REFERENCE_CONDITION] + [(r, m) for r in TEST_RISES_DEG for m in masses]


def draw(units: int, seed: int, n: int, beyond: int = 0) -> list[tuple[float, float]]:
    """``n`` tasks uniform over the task distribution, then ``beyond`` with masses up to 10 % past its ends."""
    rng = np.random.default_rng(seed)
    lo, hi = mass_range(units)
    out = [(round(float(rng.uniform(*RISE_RANGE_DEG)), 4), round(float(rng.uniform(lo, hi)), 4)) for _ in range(n)]
    for i in range(beyond):
        side = hi + rng.uniform(0.0, 0.1 * hi) if i % 2 == 0 else lo - rng.uniform(0.0, 0.1 * lo)
        out.append((round(float(rng.uniform(*RISE_RANGE_DEG)), 4), round(float(side), 4)))
    return out


def sweep(valve: str, units: int, conditions, venv) -> dict[str, np.ndarray]:
    fields = ("iae", "energy_supply_j", "work_j", "energy_in_j", "failed", "episode_return")
    out = {f: [] for f in fields}
    for rise, mass in conditions:
        r = rollout_constant_kth(valve, rise, mass, KTH_GRID, units=units, venv=venv)
        for f in fields:
            out[f].append(getattr(r, f))
    return {f: np.asarray(v) for f, v in out.items()}


def scores(J: np.ndarray, data: dict[str, np.ndarray], picks: np.ndarray) -> dict[str, float]:
    """Mean objective, return, IAE and efficiency of one k_th index per condition (data: a set's sweep)."""
    rows = np.arange(len(picks))
    eff = data["work_j"][rows, picks] / data["energy_in_j"][rows, picks]
    return {
        "mean_objective": float(J[rows, picks].mean()),
        "mean_return": float(data["episode_return"][rows, picks].mean()),
        "mean_iae": float(data["iae"][rows, picks].mean()),
        "mean_efficiency": float(eff.mean()),
        "failures": int(data["failed"][rows, picks].sum()),
    }


def global_kth(valve: str) -> float:
    best = json.loads((ROOT / "docs/results/learned/search" / f"kth_{valve}_best.json").read_text())
    return float(best["best"]["params"]["kth"])


def global_scores(valve, units, conditions, kth, w, table) -> dict[str, float]:
    """The baseline at one fixed k_th on every condition (its own roll-outs: k_th is off the sweep's grid)."""
    rs = [rollout_constant_kth(valve, r, m, [kth], units=units) for r, m in conditions]
    iae = np.array([x.iae[0] for x in rs])
    e = np.array([x.energy_supply_j[0] for x in rs])
    failed = np.array([x.failed[0] for x in rs])
    J = objective_of(iae, e, failed, table.reward_tracking, w, table.reward_failure)
    return {"kth": float(rs[0].kth[0]), "mean_objective": float(J.mean()),
            "mean_return": float(np.mean([x.episode_return[0] for x in rs])), "mean_iae": float(iae.mean()),
            "mean_efficiency": float(np.mean([x.efficiency[0] for x in rs])), "failures": int(failed.sum()),
            "per_condition_return": [float(x.episode_return[0]) for x in rs]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--valve", choices=("orv", "mvs"), required=True)
    ap.add_argument("--units", type=int, choices=(2, 3), default=2)
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--quick", action="store_true", help="a 3 x 3 tuning grid and 3 tasks a set (a smoke run)")
    args = ap.parse_args(argv)
    valve, units = args.valve, args.units
    t0 = time.perf_counter()
    venv = make_sweep_env(valve, len(KTH_GRID), units=units)
    rises, masses = TUNING_RISES_DEG, tuning_masses(units)
    n_val, n_gen, n_beyond = N_VALIDATION, N_GENERALIZATION, N_BEYOND
    if args.quick:
        rises, masses, n_val, n_gen, n_beyond = rises[::5], masses[::7], 3, 2, 1
    sets = {
        "tuning": [(r, m) for r in rises for m in masses],
        "validation": draw(units, VALIDATION_SEED, n_val),
        "test": test_conditions(units)[: 3 if args.quick else None],
        "generalization": draw(units, GENERALIZATION_SEED, n_gen, n_beyond),
    }
    test_keys = {(float(r), float(m)) for r, m in sets["test"]}
    for name in ("tuning", "validation", "generalization"):
        clash = [c for c in sets[name] if (float(c[0]), float(c[1])) in test_keys]
        if clash:
            raise SystemExit(f"{name} set holds test conditions {clash}")
    data, cost = {}, {}
    for name, conds in sets.items():
        t = time.perf_counter()
        data[name] = sweep(valve, units, conds, venv)
        cost[name] = {"conditions": len(conds), "rollouts": len(conds) * len(KTH_GRID),
                      "wall_s": round(time.perf_counter() - t, 2)}
        print(f"{valve} n={units} {name}: {len(conds)} conditions in {cost[name]['wall_s']} s", flush=True)
    venv.close()
    shape = (len(rises), len(masses), len(KTH_GRID))
    tune = {k: v.reshape(shape) for k, v in data["tuning"].items()}
    base = KthTable(valve=valve, units=units, version=LATEST_VERSION, rises_deg=np.array(rises),
                    masses_kg=np.array(masses), kth=KTH_GRID.copy(), iae=tune["iae"],
                    energy_supply_j=tune["energy_supply_j"], work_j=tune["work_j"], energy_in_j=tune["energy_in_j"],
                    failed=tune["failed"].astype(bool), energy_weights=ENERGY_WEIGHTS)
    w0 = base.reward_energy

    def set_objective(name, w):
        d = data[name]
        return objective_of(d["iae"], d["energy_supply_j"], d["failed"], base.reward_tracking, w, base.reward_failure)

    def picks_of(table, name, w):
        J = table.objective(w)
        return np.array([table.choose_index(r, m, objective=J) for r, m in sets[name]])

    # --- the scheme and its guard, chosen on the validation draw at the env's weight
    selection = []
    Jval = set_objective("validation", w0)
    for scheme in SCHEMES:
        for guard in GUARDS:
            if scheme == "nearest" and guard > 0:
                continue
            cand = replace(base, scheme=scheme, guard=guard)
            s = scores(Jval, data["validation"], picks_of(cand, "validation", w0))
            selection.append({"scheme": scheme, "guard": guard, **s})
    best = min(selection, key=lambda s: (s["mean_objective"], s["scheme"], s["guard"]))
    table = replace(base, scheme=best["scheme"], guard=best["guard"],
                    notes={"tuning_grid": {"rises_deg": list(rises), "masses_kg": list(masses)},
                           "selected_on": f"validation draw, {len(sets['validation'])} tasks, seed {VALIDATION_SEED}",
                           "made_by": f"python benchmarks/kth_table.py --valve {valve} --units {units}"})
    table_path = table.save(args.out / f"kth_table_{valve}_n{units}.npz")

    # --- scores on every set: the table, the per-condition best (chosen on the condition), the global k_th
    kg = global_kth(valve)
    report_sets = {}
    for name in ("validation", "test", "generalization"):
        J = set_objective(name, w0)
        picks = picks_of(table, name, w0)
        oracle = np.argmin(J, axis=1)
        entry = {
            "conditions": [list(c) for c in sets[name]],
            "table": {**scores(J, data[name], picks), "kth": [float(KTH_GRID[i]) for i in picks],
                      "per_condition_return": [float(data[name]["episode_return"][i, p]) for i, p in enumerate(picks)]},
            "per_condition_best": {**scores(J, data[name], oracle), "kth": [float(KTH_GRID[i]) for i in oracle],
                                   "per_condition_return": [float(data[name]["episode_return"][i, p])
                                                            for i, p in enumerate(oracle)]},
            "global_kth": global_scores(valve, units, sets[name], kg, w0, table),
        }
        tbl = np.array(entry["table"]["per_condition_return"])
        glb = np.array(entry["global_kth"]["per_condition_return"])
        entry["table_vs_global"] = {"better": int((tbl > glb + 1e-12).sum()), "worse": int((tbl < glb - 1e-12).sum()),
                                    "mean_return_gain": float((tbl - glb).mean())}
        report_sets[name] = entry
    # --- the family over energy weights on the test grid: the table's own (IAE, efficiency) frontier
    family = []
    for w in ENERGY_WEIGHTS:
        picks = picks_of(table, "test", w)
        family.append({"energy_weight": w, **scores(set_objective("test", w), data["test"], picks),
                       "kth": [float(KTH_GRID[i]) for i in picks]})
    report = {
        "valve": valve, "units": units, "version": LATEST_VERSION, "table_file": table_path.name,
        "kth_grid": {"start": float(KTH_GRID[0]), "stop": float(KTH_GRID[-1]), "step": 0.005, "values": len(KTH_GRID)},
        "reward": {"tracking": table.reward_tracking, "energy": w0, "failure": table.reward_failure},
        "scheme": table.scheme, "guard": table.guard, "selection": selection, "global_kth": kg,
        "cost": {**cost, "total_wall_s": round(time.perf_counter() - t0, 1), "cpu": os.cpu_count(),
                 "loadavg_1min": round(os.getloadavg()[0], 2)},
        "sets": report_sets, "family": family,
        "command": f"python benchmarks/kth_table.py --valve {valve} --units {units}",
    }
    path = atomic_write_text(args.out / f"kth_table_{valve}_n{units}.json", json.dumps(report, indent=1) + "\n")
    for name, e in report_sets.items():
        print(f"{name}: table {e['table']['mean_objective']:.4f} (scheme {table.scheme}, guard {table.guard}), "
              f"per-condition best {e['per_condition_best']['mean_objective']:.4f}, "
              f"global k_th {kg:.3f} {e['global_kth']['mean_objective']:.4f}")
    print(f"wrote {table_path} and {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
