"""The Python side of ``env.step``, before and after (issue 12, item 3).

    python benchmarks/bench_overhead.py --before /tmp/old   # a checkout of the old code (git archive)

Each tree is measured in its own subprocess (its own ``orv_gym``), the two
alternating, ``ROUNDS`` times; per tree the median over rounds. In each
subprocess, for ``ENV_ID`` in direct mode with a constant action (-0.2)
action (smooth: the physics is the same in both trees) after ``reset(seed=0)``:

* ``step_unwrapped_us``: ``env.unwrapped.step`` per call;
* ``kernel_us``: the time inside the compiled step call (the env's ``_env_step``, or
  ``kernel.KERNELS[..].env_step`` in trees that look it up at every step, or
  ``kernel.env_step`` in trees before the per-loop entry points) during
  those steps (a timer around it, its own cost subtracted), call overhead
  (argument unboxing) included;
* ``python_us`` = step - kernel: action validation, bookkeeping, reward, the info dict;
* ``empty_call_us``: one ``kernel.env_step`` call that runs no control period
  (m = 0): what the call itself costs (unboxing the arguments, plus building
  an observation);
* ``call_unboxing_us``: the same arguments passed to a compiled function
  that does nothing (the dispatch and argument unboxing alone);
* ``info_us``: building the info dict once;
* ``wrapped_step_us``: ``env.step`` with the default wrappers; Pendulum-v1's
  ``env.step`` in the same process (``pendulum_us``) for the ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from _common import write_json

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "benchmarks" / "results" / "bench_overhead.json"
ROUNDS = 5
STEPS = 400
ENV_ID = "orv_gym/ORVArm-v1"  # both trees must register it (the Python side does not depend on the solver)

CHILD = r'''
import sys, time, gc, json
sys.path.insert(0, sys.argv[1])
import numpy as np, gymnasium as gym
import orv_gym
import orv_gym.envs.kernel as K
assert orv_gym.__file__.startswith(sys.argv[1]), orv_gym.__file__
STEPS = int(sys.argv[2])
env = gym.make(sys.argv[3], action_mode="direct")
u = env.unwrapped
a = np.full(env.action_space.shape, -0.2, np.float32)  # holds the arm, no termination
pend = gym.make("Pendulum-v1")
pa = np.zeros(1, np.float32)

def timer_cost():
    t0 = time.perf_counter()
    for _ in range(10000):
        time.perf_counter(); time.perf_counter()
    return (time.perf_counter() - t0) / 10000

PER_LOOP = hasattr(K, "KERNELS")  # the compiled step per fast-path loop (K.KERNELS[code].env_step)
CODE = int(u._C[K.C_METHOD]) if PER_LOOP and hasattr(u, "_C") else 0
STEP_KERNEL = K.KERNELS[CODE].env_step if PER_LOOP else K.env_step

def run_unwrapped():
    u.reset(seed=0)
    spent = [0.0]
    orig = STEP_KERNEL
    def timed(*args):
        t0 = time.perf_counter()
        r = orig(*args)
        spent[0] += time.perf_counter() - t0
        return r
    t0 = time.perf_counter()
    for _ in range(STEPS):
        u.step(a)
    plain = time.perf_counter() - t0
    u.reset(seed=0)
    OWN = hasattr(u, "_env_step")  # trees whose env looks its compiled step up once, at construction
    if OWN:
        u._env_step = timed
    elif PER_LOOP:
        kernels = K.KERNELS
        K.KERNELS = tuple(k._replace(env_step=timed) if i == CODE else k for i, k in enumerate(kernels))
    else:
        K.env_step = timed
    try:
        for _ in range(STEPS):
            u.step(a)
    finally:
        if OWN:
            u._env_step = orig
        elif PER_LOOP:
            K.KERNELS = kernels
        else:
            K.env_step = orig
    return plain / STEPS, spent[0] / STEPS

def run_wrapped(e, act):
    e.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(STEPS):
        e.step(act)
    return (time.perf_counter() - t0) / STEPS

def empty_call():
    u.reset(seed=0)
    obs = np.empty(u.observation_space.shape, np.float32)
    av = np.asarray(a, dtype=np.float64)
    if hasattr(u, "_C"):
        call = lambda: STEP_KERNEL(u._F, u._C, av, obs, 0, u._k)
    else:
        call = lambda: K.env_step(
            u._y, u._quad, av, u._mode, u.residual_scale_v, 0.4, 0, u._k,
            u.control_dt, u._task, u._p_plant, u._p_model, u._cp, u._cs, u._scale,
            u._h_first, u._h_max, u._ws, u._jac, u._wrr, u._piv, u._wss,
            u._noise, u._noise_on, u._p_meas, u._p_true, u._u, u._action_v, u._sig,
            u._err, u.preview_s, obs, u._obs_lo, u._obs_hi, u._supply_scale)
    call()
    t0 = time.perf_counter()
    for _ in range(20000):
        call()
    empty = (time.perf_counter() - t0) / 20000
    # the same arguments into a compiled function that does nothing: the argument unboxing alone
    from numba import njit
    noop = njit(lambda *args: 0)
    if hasattr(u, "_C"):
        args = (u._F, u._C, av, obs, 0, u._k)
    else:
        args = (u._y, u._quad, av, u._mode, u.residual_scale_v, 0.4, 0, u._k,
            u.control_dt, u._task, u._p_plant, u._p_model, u._cp, u._cs, u._scale,
            u._h_first, u._h_max, u._ws, u._jac, u._wrr, u._piv, u._wss,
            u._noise, u._noise_on, u._p_meas, u._p_true, u._u, u._action_v, u._sig,
            u._err, u.preview_s, obs, u._obs_lo, u._obs_hi, u._supply_scale)
    noop(*args)
    t0 = time.perf_counter()
    for _ in range(20000):
        noop(*args)
    return empty, (time.perf_counter() - t0) / 20000

def info():
    t0 = time.perf_counter()
    for _ in range(20000):
        u._info()
    return (time.perf_counter() - t0) / 20000

run_unwrapped(); run_wrapped(env, a); run_wrapped(pend, pa)
gc.disable()
tc = timer_cost()
step, kern = run_unwrapped()
kern -= tc
res = {"step_unwrapped_us": step * 1e6, "kernel_us": kern * 1e6, "python_us": (step - kern) * 1e6,
       "info_us": info() * 1e6,
       "wrapped_step_us": run_wrapped(env, a) * 1e6, "pendulum_us": run_wrapped(pend, pa) * 1e6}
res["empty_call_us"], res["call_unboxing_us"] = (v * 1e6 for v in empty_call())
res["wrapped_over_pendulum"] = res["wrapped_step_us"] / res["pendulum_us"]
print(json.dumps(res))
'''


def measure(tree: Path, steps: int = STEPS) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, str(tree), str(steps), ENV_ID], capture_output=True, text=True,
                         cwd="/tmp")
    if out.returncode:
        raise RuntimeError(f"{tree}: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", type=Path, required=True, help="checkout of the code before the change")
    ap.add_argument("--rounds", type=int, default=ROUNDS)
    ap.add_argument("--steps", type=int, default=STEPS, help="steps per timed loop (more: less noise on a loaded machine)")
    args = ap.parse_args(argv)
    trees = {"before": args.before.resolve(), "after": REPO}
    load_start = [round(v, 2) for v in os.getloadavg()]
    runs = {k: [] for k in trees}
    for _ in range(args.rounds):
        for k, tree in trees.items():
            runs[k].append(measure(tree, args.steps))
    result = {"load_average_start": load_start, "rounds": args.rounds, "steps": args.steps,
              "git_head": subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True,
                                         text=True).stdout.strip()}
    for k, rs in runs.items():
        result[k] = {key: statistics.median(r[key] for r in rs) for key in rs[0]}
        result[k]["all"] = rs
    result["load_average_end"] = [round(v, 2) for v in os.getloadavg()]
    for key in ("python_us", "empty_call_us", "call_unboxing_us", "info_us", "wrapped_over_pendulum"):
        print(f"{key:24s} before {result['before'][key]:8.2f}   after {result['after'][key]:8.2f}")
    result["before_tree"], result["env_id"] = str(trees["before"]), ENV_ID
    write_json(OUT, result)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
