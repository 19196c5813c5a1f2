"""What torch's thread count does to training the small MLPs of the shipped defaults.

    python benchmarks/bench_threads.py       # -> benchmarks/results/bench_threads.json
    python benchmarks/bench_threads.py --quick

For each thread count (1, and torch's default on this machine,
``torch.get_num_threads()`` at start-up) in a fresh process: SAC with the
shipped ``orv_gym/hyperparams/sac.yml`` networks (128 x 128) on ORVArm-v0
in its shipped env kwargs, ``learning_starts`` steps collected untimed,
then ``updates`` gradient updates (``model.train``) timed, and the same for
PPO's update epoch (``n_steps`` 1024, 10 epochs, batch 128). Reports the
milliseconds per SAC gradient step and per PPO update, median of
``repeats``, with the load average: on a loaded 2-core machine more threads
than free cores oversubscribe. ``train.py`` uses one thread unless
``--torch-threads N`` says otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from _common import REPO, machine_info, source_fingerprint, write_json

CHILD = r"""
import json, statistics, sys, time
threads, updates, repeats = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
import torch
default = torch.get_num_threads()
if threads > 0:
    torch.set_num_threads(threads)
import gymnasium as gym
import orv_gym
from stable_baselines3 import PPO, SAC
from orv_gym.training.config import constructor_kwargs, load_hyperparams
out = {"threads": torch.get_num_threads(), "default_threads": default}
hp = load_hyperparams(None, "orv_gym/ORVArm-v0", "sac")
env = gym.make("orv_gym/ORVArm-v0", **hp["env_kwargs"])
kw = {k: v for k, v in hp.items() if k not in ("n_timesteps", "n_envs", "policy", "normalize", "env_kwargs")}
kw["learning_starts"] = 300
model = SAC("MlpPolicy", env, seed=0, device="cpu", **constructor_kwargs(kw))
model.learn(total_timesteps=301)
times = []
for _ in range(repeats):
    t0 = time.perf_counter()
    model.train(gradient_steps=updates, batch_size=model.batch_size)
    times.append((time.perf_counter() - t0) / updates)
out["sac_ms_per_gradient_step"] = round(statistics.median(times) * 1e3, 3)
hp = load_hyperparams(None, "orv_gym/ORVArm-v0", "ppo")
kw = {k: v for k, v in hp.items() if k not in ("n_timesteps", "n_envs", "policy", "normalize", "env_kwargs")}
model = PPO("MlpPolicy", env, seed=0, device="cpu", **constructor_kwargs(kw))
model.learn(total_timesteps=kw["n_steps"])  # one rollout + one update (untimed warm-up)
times = []
for _ in range(repeats):
    t0 = time.perf_counter()
    model.train()
    times.append(time.perf_counter() - t0)
out["ppo_ms_per_update"] = round(statistics.median(times) * 1e3, 1)
print(json.dumps(out))
"""


def run(threads: int, updates: int, repeats: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", CHILD, str(threads), str(updates), str(repeats)],
                          capture_output=True, text=True, cwd=REPO, env=env, check=True)
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    row["load_average"] = list(os.getloadavg())
    row["wall_s"] = round(time.perf_counter() - t0, 1)
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="100 SAC updates, 1 repeat")
    p.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "bench_threads.json"))
    args = p.parse_args()
    updates, repeats = (100, 1) if args.quick else (300, 3)
    rows = [run(0, updates, repeats)]  # torch's default
    rows.append(run(1, updates, repeats))
    for row in rows:
        print(row)
    default, one = rows
    data = {
        "machine": machine_info(source=source_fingerprint()),
        "sac_updates": updates, "repeats": repeats, "results": rows,
        "sac_speedup_1_thread": round(default["sac_ms_per_gradient_step"] / one["sac_ms_per_gradient_step"], 2),
        "ppo_speedup_1_thread": round(default["ppo_ms_per_update"] / one["ppo_ms_per_update"], 2),
    }
    write_json(Path(args.out), data)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
