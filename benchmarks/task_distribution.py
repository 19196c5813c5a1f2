"""How many muscles the baseline recruits under a task distribution (the benchmark task; bundles of three).

    python benchmarks/task_distribution.py            # -> benchmarks/results/task_distribution.json
    python benchmarks/task_distribution.py --episodes 100
    python benchmarks/task_distribution.py --units 3  # -> benchmarks/results/task_distribution_units3.json

For each valve and each mass range (two muscles: the envs' default,
1.4..2.2 kg, and the study's grid range, 1.0..2.2 kg; three muscles: the
candidate ranges of ``UNITS3_RANGES``, the proposed one among them; rises
20..45 deg, 0.5 s), ``--episodes`` episodes with seeds 0..N-1 run the
baseline (residual mode, zero action, ``k_th = 1``) in the env itself. Per
episode the largest recruitment state the baseline reaches
(``info["recruitment_state"]``) is the number of muscles it recruits; the
result gives, per range, the share of episodes recruiting at least 2, 3, ...
muscles (``recruiting_fraction`` is the share recruiting muscle 2) and of
failed roll-outs, of the episodes recruiting muscle k during the rise (not
already at the start: a heavy mass needs two muscles just to hold the arm)
and of the muscles recruited at the start. Also reported: the named grids'
shares, and (three muscles) a mass scan: per rise, the lightest mass on a
0.1 kg grid that recruits 2 and 3 muscles, and that starts with them.

The proposed range for bundles of three (``PROPOSED_UNITS3_MASS_RANGE_KG``,
docs/model.md section 13) is chosen by the rule printed at the end and
recorded in the result: every episode recruits at least two muscles (so the
first priming decision, the two-muscle task's, is in every episode) and the
third muscle is recruited in about half of them (so the second priming
decision is needed in half and wasted in the other half), with no failures.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from _common import machine_info, source_fingerprint, write_json  # noqa: E402

from orv_gym import ENV_IDS  # noqa: E402  (importing orv_gym registers the ids)
from orv_gym.controller import pack_controller, required_pressure  # noqa: E402
from orv_gym.model import layout as L  # noqa: E402
from orv_gym.params import ControllerParams  # noqa: E402
from orv_gym.tasks import (  # noqa: E402
    BENCHMARK_MASS_RANGE_KG,
    BENCHMARK_MASSES_KG,
    GRIDS,
    PAPER_MASSES_KG,
    PAPER_RISES_DEG,
    UNITS3_MASS_RANGE_KG,
    UNITS3_VALIDATION_CONDITIONS,
    ArmTask,
)

RESULTS = REPO / "benchmarks" / "results"
RISES = (min(PAPER_RISES_DEG), max(PAPER_RISES_DEG))
# the -v0 envs' task and the -v1 envs' (the study's grid range, orv_gym.tasks.STUDY_MASS_RANGE_KG)
RANGES_UNITS2 = {"v0 benchmark task": BENCHMARK_MASS_RANGE_KG,
                 "v1 benchmark task (the study's grid range)": (min(PAPER_MASSES_KG), max(PAPER_MASSES_KG))}
# candidate mass ranges for a bundle of three, the proposed one (orv_gym.tasks.UNITS3_MASS_RANGE_KG) among them
UNITS3_RANGES = {
    "v0 benchmark task (two muscles)": BENCHMARK_MASS_RANGE_KG,
    "2.2..4.4": (2.2, 4.4),
    "1.8..3.6": (1.8, 3.6),
    "2.0..3.6": (2.0, 3.6),
    "proposed": UNITS3_MASS_RANGE_KG,
}
SCAN_MASSES_KG = tuple(float(v) for v in np.round(np.arange(1.0, 6.0 + 1e-9, 0.1), 6))
SCAN_RISES_DEG = (20.0, 27.5, 35.0, 45.0)
AGENT_DT_S = 0.005  # the shipped learned policies' agent period


def p_req_climb(env, rise: float, mass: float, supply_pa: float, window_s: float = AGENT_DT_S) -> float:
    """The largest rise of the baseline's required pressure P_req within ``window_s``, in units of ``supply_pa``.

    P_req is the feedforward's (the inverse ideal plant along the reference, orv_gym.controller); at state k
    the next muscle primes at P_req >= (k - 1 + k_th) P_s.
    """
    base = env.unwrapped
    task = ArmTask(rise_deg=rise, tip_mass_kg=mass, period_s=base.period_range[0])
    model = task.apply(base.nominal)
    cp = pack_controller(model, ControllerParams(), base.control_dt, task.initial_angle_rad, task.rise_rad,
                         task.period_s)
    p = L.pack_params(model)
    t = np.arange(0.0, task.period_s + 1e-12, base.control_dt)
    p_req = np.array([required_pressure(x, cp, p)[0] for x in t])
    steps = int(round(window_s / base.control_dt))
    return float(np.max(p_req[steps:] - p_req[:-steps]) / supply_pa)


def recruited(env, options=None, seed=None) -> tuple[int, int, bool, float]:
    """(muscles recruited at the start, the most the baseline recruits in the episode, whether it failed,
    the lowest supply pressure of the episode in Pa).

    A heavy tip mass needs several muscles just to hold the arm at the start: the baseline's recruitment
    state at the reset (the observation's ``k / n`` entry) is already above 1 there.
    """
    obs, _ = env.reset(seed=seed, options=options)
    base = env.unwrapped
    start = int(round(float(obs[base.obs_layout.recruitment]) * base.n_units))
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    most, supply = start, math.inf
    while True:
        _, _, terminated, truncated, info = env.step(zero)
        most = max(most, int(info["recruitment_state"]))
        supply = min(supply, float(info["supply_pressure_pa"]))
        if terminated or truncated:
            return start, most, bool(terminated), supply


def shares(runs: list[tuple[int, int, bool, float]], units: int) -> dict:
    """Shares of the episodes: recruiting at least / exactly k muscles, recruiting muscle k during the rise."""
    n = len(runs)
    return {"recruited_at_least": {str(k): sum(c >= k for _, c, _, _ in runs) / n for k in range(2, units + 1)},
            "recruited_exactly": {str(k): sum(c == k for _, c, _, _ in runs) / n for k in range(1, units + 1)},
            "recruited_during_the_rise": {str(k): sum(s < k <= c for s, c, _, _ in runs) / n
                                          for k in range(2, units + 1)},
            "starting_with": {str(k): sum(s == k for s, _, _, _ in runs) / n for k in range(1, units + 1)},
            "recruiting_fraction": sum(c >= 2 for _, c, _, _ in runs) / n,
            "failed_fraction": sum(f for _, _, f, _ in runs) / n}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=400)
    ap.add_argument("--units", type=int, choices=(2, 3), default=2, help="muscles in the bundle (default 2)")
    ap.add_argument("--out", type=Path, default=None,
                    help="result file (default benchmarks/results/task_distribution.json, "
                         "task_distribution_units<N>.json for N > 2)")
    args = ap.parse_args(argv)
    out_path = args.out or RESULTS / ("task_distribution.json" if args.units == 2
                                      else f"task_distribution_units{args.units}.json")
    ranges = RANGES_UNITS2 if args.units == 2 else UNITS3_RANGES
    started = time.perf_counter()
    out: dict = {"episodes": args.episodes, "units": args.units, "dtheta_deg": list(RISES),
                 "machine": machine_info(source=source_fingerprint()), "distributions": {}, "grids": {}}
    for valve, env_id in ENV_IDS.items():
        for name, masses in ranges.items():
            env = gym.make(env_id, action_mode="residual", units=args.units, mass_kg=masses, dtheta_deg=RISES)
            runs = [recruited(env, seed=i) for i in range(args.episodes)]
            out["distributions"][f"{valve}, {name}"] = {
                "mass_kg": list(masses), "dtheta_deg": list(RISES), **shares(runs, args.units),
            }
            d = out["distributions"][f"{valve}, {name}"]
            print(f"{valve} {name} {masses}: at least k muscles {d['recruited_at_least']}, during the rise "
                  f"{d['recruited_during_the_rise']}, starting with {d['starting_with']}, "
                  f"failed {d['failed_fraction']:.3f}", flush=True)
        if args.units == 2:
            env = gym.make(env_id, action_mode="residual")
            for grid, masses in (("paper", PAPER_MASSES_KG), ("benchmark", BENCHMARK_MASSES_KG)):
                hits = [recruited(env, options={"dtheta_deg": r, "mass_kg": m})[1] >= 2
                        for r in PAPER_RISES_DEG for m in masses]
                out["grids"][f"{valve}, {grid}"] = {"conditions": len(hits), "recruiting": int(sum(hits))}
                print(f"{valve} {grid} grid: {sum(hits)}/{len(hits)} conditions recruit", flush=True)
            continue
        env = gym.make(env_id, action_mode="residual", units=args.units, mass_kg=(min(SCAN_MASSES_KG),
                       max(SCAN_MASSES_KG)), dtheta_deg=(min(SCAN_RISES_DEG), max(SCAN_RISES_DEG)))
        scan = {}
        climb = 0.0
        for rise in SCAN_RISES_DEG:
            most = []
            for m in SCAN_MASSES_KG:
                most.append(recruited(env, options={"dtheta_deg": rise, "mass_kg": m}))
                if UNITS3_MASS_RANGE_KG[0] <= m <= UNITS3_MASS_RANGE_KG[1]:
                    climb = max(climb, p_req_climb(env, rise, m, most[-1][3]))
            scan[f"{rise:g}"] = {
                "lightest_recruiting": {str(k): next((m for m, (_, c, _, _) in zip(SCAN_MASSES_KG, most) if c >= k), None)
                                        for k in range(2, args.units + 1)},
                "lightest_starting_with": {str(k): next((m for m, (s, _, _, _) in zip(SCAN_MASSES_KG, most) if s >= k),
                                                        None) for k in range(2, args.units + 1)}}
        out.setdefault("mass_scan_kg", {})[valve] = scan
        # the shared threshold's one approximation (docs/model.md section 13): within one agent period the
        # old stage's k_th applies to a new stage, whose priming starts >= 0.4 P_s above where it began
        out.setdefault("max_p_req_climb_per_agent_period_in_supply", {})[valve] = climb
        print(f"{valve}: P_req climbs at most {climb:.3f} P_s (lowest supply of the episode) within "
              f"{AGENT_DT_S * 1e3:g} ms on the proposed range", flush=True)
        print(f"{valve} lightest mass recruiting / starting with k muscles, per rise: {scan}", flush=True)
        for grid, conditions in (*((g, [(r, m) for r in GRIDS[g][0] for m in GRIDS[g][1]])
                                   for g in ("benchmark_units3", "test_units3")),
                                 ("validation_units3", list(UNITS3_VALIDATION_CONDITIONS))):
            runs = [recruited(env, options={"dtheta_deg": r, "mass_kg": m}) for r, m in conditions]
            out["grids"][f"{valve}, {grid}"] = {"conditions": len(runs), **shares(runs, args.units)}
            print(f"{valve} {grid} grid: {out['grids'][f'{valve}, {grid}']['recruited_at_least']}", flush=True)
    if args.units > 2:
        top = str(args.units)
        proposal = {
            valve: out["distributions"][f"{valve}, proposed"] for valve in ENV_IDS
        }
        out["proposal"] = {
            "mass_kg": list(UNITS3_MASS_RANGE_KG), "dtheta_deg": list(RISES),
            "rule": f"every episode recruits at least {args.units - 1} muscles, muscle {args.units} in about half "
                    "(share in 0.35..0.65), no failed roll-out, for both valves",
            "met": all(p["recruited_at_least"][str(args.units - 1)] == 1.0
                       and 0.35 <= p["recruited_at_least"][top] <= 0.65 and p["failed_fraction"] == 0.0
                       for p in proposal.values()),
            "per_valve": proposal,
        }
        print(f"proposed {UNITS3_MASS_RANGE_KG} kg: rule {'met' if out['proposal']['met'] else 'NOT met'} "
              f"({out['proposal']['rule']})")
    out["wall_s"] = time.perf_counter() - started
    write_json(out_path, out)
    print(f"wrote {out_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
