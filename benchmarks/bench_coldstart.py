"""What the first use of the envs costs with an empty numba cache, and where that time goes.

    python benchmarks/bench_coldstart.py                    # -> benchmarks/results/bench_coldstart.json
    python benchmarks/bench_coldstart.py --env-version v0
    python benchmarks/bench_coldstart.py --before /tmp/old   # also the first step and the compile step of
                                                             # an old checkout (git archive <rev>), interleaved

Measured both ways a fresh install can go: without a compile step (the first
process compiles: "cold", then "warm" on the same cache) and with the
install's compile step (``python -m orv_gym.precompile`` on an empty cache,
timed, then a user's first process: "after_precompile"; and two training
workers on that cache).

Runs a fresh Python process twice on one new, empty ``NUMBA_CACHE_DIR`` (the
shared cache in ``__pycache__`` is neither read nor touched): first cold (numba
compiles everything and writes the cache), then warm (it loads the cache).
Each process times ``import orv_gym``, ``gym.make`` of the version's ORVArm in residual
mode, the first ``reset`` and the first ``step``, and records numba's
compile events (``numba.core.event``, "numba:compile") to list the
functions compiled and the seconds spent in each top-level compilation
(nested compilations are inside their caller's time), the compilations that
took longest without the ones nested in them (``self_compiles``, with how
many times each function was compiled: once per distinct argument types,
literal constants included) and the time numba held its LLVM lock
(optimizing and emitting machine code; the rest is numba's own typing and
lowering).

Every part records its child process's CPU seconds (user + system, from
``resource.getrusage``) beside its wall time, and the load average when it
started: on the shared 2-core machine the wall times move with the other
jobs, the CPU seconds much less (an idle machine's wall time is about the CPU
time; the compile step is single-threaded).

Then, each on its own empty cache, two ``SubprocVecEnv`` workers (SB3's
default start method) reset and stepped once: as SB3's ``make_vec_env``
builds them (every worker compiles at the same time), and as
``orv_gym.training.make_vec_env`` does (one env warmed up in the parent,
the workers load the cache).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import REPO, machine_info, source_fingerprint, write_json

from orv_gym import ENV_IDS_BY_VERSION, LATEST_VERSION, VERSIONS

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
from numba.core import event
compiles, stack, llvm = [], [], [0.0, 0, 0.0]
class Listener(event.Listener):
    def on_start(self, ev):
        stack.append([ev.data["dispatcher"].py_func.__qualname__, ev.data["dispatcher"].py_func.__module__,
                      time.perf_counter(), 0.0])
    def on_end(self, ev):
        name, module, start, nested = stack.pop()
        s = time.perf_counter() - start
        if stack:
            stack[-1][3] += s
        # s: with the compilations nested in it; self_s: without them
        compiles.append({"function": f"{module}.{name}", "s": round(s, 3), "self_s": round(s - nested, 3),
                         "depth": len(stack)})
class LLVM(event.Listener):  # time spent holding numba's LLVM lock (optimizing and emitting machine code)
    def on_start(self, ev):
        if llvm[1] == 0:
            llvm[2] = time.perf_counter()
        llvm[1] += 1
    def on_end(self, ev):
        llvm[1] -= 1
        if llvm[1] == 0:
            llvm[0] += time.perf_counter() - llvm[2]
event.register("numba:compile", Listener())
event.register("numba:llvm_lock", LLVM())
import gymnasium as gym
import orv_gym
t_import = time.perf_counter()
env = gym.make(sys.argv[1], action_mode="residual", agent_dt=0.005)
t_make = time.perf_counter()
env.reset(seed=0)
t_reset = time.perf_counter()
env.step(env.action_space.sample())
t_step = time.perf_counter()
print(json.dumps({"import_s": t_import - t0, "make_s": t_make - t_import, "reset_s": t_reset - t_make,
                  "first_step_s": t_step - t_reset, "total_s": t_step - t0, "compiles": compiles,
                  "llvm_lock_s": llvm[0]}))
"""


POOL = r"""
import json, sys, time
import numpy as np
import orv_gym  # in the workers too: the forkserver preloads this file as __mp_main__

def main():
    t0 = time.perf_counter()
    kwargs = {"action_mode": "residual", "agent_dt": 0.005}
    if sys.argv[1] == "sb3":
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import SubprocVecEnv
        venv = make_vec_env(sys.argv[2], n_envs=2, seed=0, env_kwargs=kwargs, vec_env_cls=SubprocVecEnv)
    else:
        from orv_gym.training import make_vec_env
        venv = make_vec_env(sys.argv[2], 2, 0, kwargs, "subproc")
    venv.reset()
    venv.step(np.zeros((2, 1), dtype=np.float32))
    venv.close()
    print(json.dumps({"total_s": round(time.perf_counter() - t0, 2)}))

if __name__ == "__main__":
    main()
"""


def _child_cpu_s() -> float:
    """User + system CPU seconds of this process's finished children so far."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _timed_child(cmd: list[str], env: dict, root: Path = REPO) -> tuple[subprocess.CompletedProcess, dict]:
    """Run ``cmd`` to its end: the process, and its wall and CPU seconds and the load average at its start."""
    load = [round(v, 2) for v in os.getloadavg()]
    cpu0 = _child_cpu_s()
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, check=True)
    return proc, {"process_wall_s": round(time.perf_counter() - t0, 2), "process_cpu_s": round(_child_cpu_s() - cpu0, 2),
                  "load_average_at_start": load}


def pool(how: str, env_id: str, cache: str | None = None) -> dict:
    """Two SubprocVecEnv workers reset and stepped once, on ``cache`` (default: a new, empty one)."""
    with tempfile.TemporaryDirectory(prefix="numba-cold-") as fresh:
        script = Path(fresh) / "pool_child.py"
        script.write_text(POOL)
        env = {**os.environ, "NUMBA_CACHE_DIR": cache or fresh, "PYTHONPATH": str(REPO)}
        proc, timing = _timed_child([sys.executable, str(script), how, env_id], env)
    # process_cpu_s includes the workers' (reaped by the pool's parent before it exits)
    return {**json.loads(proc.stdout.strip().splitlines()[-1]), **timing}


def precompile(cache: str, version: str | None, root: Path = REPO) -> dict:
    """The install's compile step (``python -m orv_gym.precompile``) on ``cache``: its wall and CPU time."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(root)}
    args = ["--versions", version] if version else []
    proc, timing = _timed_child([sys.executable, "-m", "orv_gym.precompile", *args], env, root)
    return {"wall_s": timing["process_wall_s"], "cpu_s": timing["process_cpu_s"],
            "load_average_at_start": timing["load_average_at_start"], "versions": version or "all (the default)",
            "output": proc.stdout.strip().splitlines()}


def run(cache: str, env_id: str, root: Path = REPO) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(root)}
    proc, timing = _timed_child([sys.executable, "-c", CHILD, env_id], env, root)
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    row = {k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()}
    row.update(timing)
    row["note_printed"] = "compiling the simulation with numba" in proc.stderr
    top = [c for c in row["compiles"] if c["depth"] == 0]
    row["top_level_compiles"] = sorted(top, key=lambda c: -c["s"])
    # the compilations that took longest without those nested in them (how many times each function compiled)
    by_self: dict[str, list[float]] = {}
    for c in row["compiles"]:
        by_self.setdefault(c["function"], []).append(c.get("self_s", 0.0))
    row["self_compiles"] = sorted(({"function": f, "self_s": round(sum(v), 2), "times": len(v)}
                                   for f, v in by_self.items()), key=lambda c: -c["self_s"])[:25]
    row["n_compiled_functions"] = len(row.pop("compiles"))
    row["compile_s_top_level_sum"] = round(sum(c["s"] for c in top), 2)
    return row


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--env-version", default=LATEST_VERSION, choices=sorted(VERSIONS))
    ap.add_argument("--before", type=Path, default=None,
                    help="an old checkout: its cold first step and compile step are measured right after this one's")
    args = ap.parse_args(argv)
    env_id = ENV_IDS_BY_VERSION[args.env_version]["orv"]
    out = REPO / "benchmarks" / "results" / "bench_coldstart.json"
    data: dict = {"machine": machine_info(source=source_fingerprint()), "env_id": env_id}
    # 1. no compile step: numba compiles in the first process (JIT from an empty cache), then loads it
    with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
        data["cold"] = run(cache, env_id)
        data["warm"] = run(cache, env_id)
    if args.before:
        data["before"] = {"root": str(args.before)}
        with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
            data["before"]["cold"] = run(cache, env_id, args.before)
    # 2. with the install's compile step: precompile on an empty cache, then a user's first process, 2 workers
    with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
        data["precompile"] = precompile(cache, args.env_version)
        data["after_precompile"] = run(cache, env_id)
        data["subproc_pools"] = {"orv_gym_make_vec_env_2_workers_after_precompile": pool("orv_gym", env_id, cache)}
    if args.before:
        with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
            data["before"]["precompile"] = precompile(cache, args.env_version, args.before)
    # the install's compile step as it runs by default: every registered version
    with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
        data["precompile_all_versions"] = precompile(cache, None)
    data["subproc_pools"].update({"sb3_make_vec_env_2_workers_cold": pool("sb3", env_id),
                                  "orv_gym_make_vec_env_2_workers_cold": pool("orv_gym", env_id)})
    data["load_average_end"] = list(os.getloadavg())
    print(data["subproc_pools"])
    print("precompile", data["precompile"]["wall_s"], "s", data["precompile"]["cpu_s"], "s CPU; all versions",
          data["precompile_all_versions"]["wall_s"], "s")
    for name in ("cold", "warm", "after_precompile"):
        print(name, {k: v for k, v in data[name].items() if k != "top_level_compiles"})
    if args.before:
        for name in ("cold", "precompile"):
            row = data["before"][name]
            print("before:", name, row.get("process_wall_s", row.get("wall_s")), "s wall,",
                  row.get("process_cpu_s", row.get("cpu_s")), "s CPU")
    for c in data["cold"]["top_level_compiles"][:10]:
        print(f"  {c['s']:7.2f} s  {c['function']}")
    write_json(Path(out), data)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
