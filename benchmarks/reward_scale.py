"""The per-task normalized tracking reward's table for each valve (orv_gym/training/reward_scale.py).

    python benchmarks/reward_scale.py    # -> benchmarks/results/reward_scale.json (about 75 s)

For the shipped PPO recipe's env kwargs (``orv_gym/hyperparams/ppo.yml``), the table the training computes:
the corrected baseline's lowest IAE over ``TABLE_KTHS`` on an 11 x 13 grid over the benchmark task's rises
and masses (with the time it takes, ``table_wall_s``), its geometric mean ``g`` and the resulting weight factors ``g / best_iae`` (clipped as in
training), and the factors on the held-out test grid's conditions. docs/model.md, section 13, quotes it.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from orv_gym import ENV_IDS, training
from orv_gym.atomic_files import atomic_write_text
from orv_gym.tasks import TEST_MASSES_KG, TEST_RISES_DEG
from orv_gym.training.reward_scale import DEFAULT_CLIP, baseline_iae_table

OUT = Path(__file__).resolve().parent / "results" / "reward_scale.json"


def main() -> None:
    result = {}
    for valve, env_id in ENV_IDS.items():
        env_kwargs = training.load_hyperparams(None, env_id, "ppo")["env_kwargs"]
        start = time.perf_counter()
        table = baseline_iae_table(env_id, env_kwargs)
        wall = time.perf_counter() - start
        g = table.geometric_mean
        factors = np.clip(g / table.best_iae, *DEFAULT_CLIP)
        # keys such as "22deg/1500g": no dots, so that the docs' {result} role can name them
        test = {f"{r:g}deg/{1000 * m:.0f}g": float(np.clip(g / table(r, m), *DEFAULT_CLIP)) for r in TEST_RISES_DEG for m in TEST_MASSES_KG}
        result[valve] = {
            "env_id": env_id, "env_kwargs": env_kwargs, "geometric_mean_iae_rad_s": g,
            "table_wall_s": wall,  # what each training process spends on it before its first step
            "factor_min": float(factors.min()), "factor_max": float(factors.max()),
            "share_of_grid_below_1": float(np.mean(factors < 1.0)), "test_condition_factors": test,
            "table": table.to_json(),
        }
        print(f"{valve}: g = {g:.3g} rad s, factors {factors.min():.3g}..{factors.max():.3g}, "
              f"{100 * np.mean(factors < 1.0):.0f} % of the grid below 1")
    atomic_write_text(OUT, json.dumps(result, indent=2))
    print(f"-> {OUT}")


if __name__ == "__main__":
    main()
