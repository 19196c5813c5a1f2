"""How often muscle 2 is recruited under the envs' task distribution (the benchmark task).

    python benchmarks/task_distribution.py            # -> benchmarks/results/task_distribution.json
    python benchmarks/task_distribution.py --episodes 100

For each valve and each mass range (the envs' default, 1.4..2.2 kg, and the
study's grid range, 1.0..2.2 kg; rises 20..45 deg, 0.5 s), ``--episodes``
episodes with seeds 0..N-1 run the baseline (residual mode, zero action) in
the env itself; an episode counts as recruiting if the baseline's recruitment
state reaches 2 (``info["recruitment_state"]``). Also reported: the
fraction on the study's 24-condition grid and on the benchmark grid.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from _common import write_json  # noqa: E402

from orv_gym import ENV_IDS  # noqa: E402  (importing orv_gym registers the ids)
from orv_gym.tasks import (  # noqa: E402
    BENCHMARK_MASS_RANGE_KG,
    BENCHMARK_MASSES_KG,
    PAPER_MASSES_KG,
    PAPER_RISES_DEG,
)

RESULTS = REPO / "benchmarks" / "results"
RANGES = {"benchmark (default)": BENCHMARK_MASS_RANGE_KG, "study grid range": (min(PAPER_MASSES_KG), max(PAPER_MASSES_KG))}


def recruits(env, options=None, seed=None) -> bool:
    env.reset(seed=seed, options=options)
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    while True:
        _, _, terminated, truncated, info = env.step(zero)
        if info["recruitment_state"] >= 2:
            return True
        if terminated or truncated:
            return False


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=400)
    ap.add_argument("--out", type=Path, default=RESULTS / "task_distribution.json")
    args = ap.parse_args(argv)
    started = time.perf_counter()
    out: dict = {"episodes": args.episodes, "distributions": {}, "grids": {}}
    for valve, env_id in ENV_IDS.items():
        for name, masses in RANGES.items():
            env = gym.make(env_id, action_mode="residual", mass_kg=masses)
            hits = sum(recruits(env, seed=i) for i in range(args.episodes))
            out["distributions"][f"{valve}, {name}"] = {
                "mass_kg": list(masses), "dtheta_deg": [min(PAPER_RISES_DEG), max(PAPER_RISES_DEG)],
                "recruiting_fraction": hits / args.episodes,
            }
            print(f"{valve} {name} {masses}: {hits}/{args.episodes} episodes recruit", flush=True)
        env = gym.make(env_id, action_mode="residual")
        for grid, masses in (("paper", PAPER_MASSES_KG), ("benchmark", BENCHMARK_MASSES_KG)):
            hits = [recruits(env, options={"dtheta_deg": r, "mass_kg": m}) for r in PAPER_RISES_DEG for m in masses]
            out["grids"][f"{valve}, {grid}"] = {"conditions": len(hits), "recruiting": int(sum(hits))}
            print(f"{valve} {grid} grid: {sum(hits)}/{len(hits)} conditions recruit", flush=True)
    out["wall_s"] = time.perf_counter() - started
    write_json(args.out, out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
