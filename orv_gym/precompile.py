"""Compile the simulation once per install: numba's on-disk cache filled before the first env is made.

    python -m orv_gym.precompile          # or: orv-precompile

A new process then loads every compiled kernel from the cache (about 1 s to
the first env step on an idle machine, ``benchmarks/bench_coldstart.py``)
instead of compiling it (about 30 s of one core). The cache is numba's own
(``__pycache__`` beside the sources, or ``NUMBA_CACHE_DIR``), built here from
the project's files for this machine's CPU: numba keys each entry by CPU name
and features, so a cache copied to another CPU is never loaded there (numba
compiles again, correctly). Editing the model or the solvers makes the
affected entries stale; rerun this command (or let the first use compile).

What is compiled: for every registered env version, the env step kernel of
its solver (one compiled env step per solver loop, which the single env and,
with ``vector``, the batched kernel call; the threaded batch runs the serial
kernel on blocks of rows, nothing more to compile), the observation, and with
``simulate`` what :func:`orv_gym.simulation.simulate_arm` adds (the baseline
controller's Python side and a thin entry to the loop the env kernels already
compiled). ``benchmarks/bench_coldstart.py`` times it, and docs/performance.md
("Cold start") says where the time goes.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence

import numpy as np


def precompile(versions: Sequence[str] | None = None, vector: bool = True, simulate: bool = True) -> dict[str, float]:
    """Compile (or load from the cache) what the envs and the simulation of ``versions`` run; seconds per part."""
    import gymnasium as gym

    import orv_gym  # noqa: F401  (registers the envs)

    from .params import preset
    from .simulation import ArmTask, simulate_arm
    from .versions import VERSIONS, env_id

    seconds: dict[str, float] = {}
    for version in versions or tuple(VERSIONS):
        t0 = time.perf_counter()
        _reset_and_step(gym.make(env_id("orv", version), action_mode="residual"))
        seconds[f"{version}/env"] = time.perf_counter() - t0
        if vector:
            from .envs.vector import ORVArmVectorEnv

            t0 = time.perf_counter()
            for parallel in (False, True):
                _reset_and_step(ORVArmVectorEnv(2, parallel=parallel, version=version, action_mode="residual"))
            seconds[f"{version}/vector"] = time.perf_counter() - t0
        if simulate:
            t0 = time.perf_counter()
            info = VERSIONS[version]
            short = ArmTask(rise_deg=20.0, period_s=0.01, hold_s=0.0)
            simulate_arm(preset(info.preset_name), short, controller=info.controller)
            seconds[f"{version}/simulate"] = time.perf_counter() - t0
    return seconds


def _reset_and_step(env) -> None:
    """One reset and one zero-action step (what compiles or loads an env's kernels), then close."""
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    env.close()


def main(argv: Sequence[str] | None = None) -> None:
    from .versions import VERSIONS

    parser = argparse.ArgumentParser(prog="orv-precompile", description=__doc__.split("\n")[0])
    parser.add_argument("--versions", default=",".join(VERSIONS), help="env versions to compile for (comma list)")
    parser.add_argument("--no-vector", action="store_true", help="skip the batched env's kernels")
    parser.add_argument("--no-simulate", action="store_true", help="skip the simulate_arm path")
    args = parser.parse_args(argv)
    versions = [v for v in args.versions.split(",") if v]
    unknown = sorted(set(versions) - set(VERSIONS))
    if unknown:
        parser.error(f"unknown env versions {unknown}; known: {sorted(VERSIONS)}")
    t0 = time.perf_counter()
    for part, s in precompile(versions, vector=not args.no_vector, simulate=not args.no_simulate).items():
        print(f"  {part:14s} {s:6.1f} s")
    print(f"orv_gym: compiled (or loaded) in {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
