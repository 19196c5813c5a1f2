"""Speed of the simulation core (the fast path's default loop, closed loop, reference Radau path).

Read top to bottom; every number in the output JSON is produced by one of the
numbered sections below.

    python benchmarks/bench_sim.py            # full settings (a few minutes)
    python benchmarks/bench_sim.py --quick    # fewer repetitions
    python benchmarks/bench_sim.py --out benchmarks/results/bench_sim.json

Sections

0. machine info and load average (timings on a loaded 2-core box mean little;
   the load is stored with the numbers and a warning is printed if it is high);
1. first-call cost in a *fresh* process: numba compiles on the first call of
   each ``@njit`` function unless ``cache=True`` finds a valid cache file.
   Run twice with the repo's normal cache (the second run must load from the
   cache), and twice with an empty private ``NUMBA_CACHE_DIR`` (the first of
   these is a true cold compile, the second shows the cache it just wrote);
2. warm-up in this process (compile / cache load, not timed below);
3. per valve (ORV, MVS) on the reference case ``REFERENCE_CASE``:
   a. plant step only: the closed-loop input sequence of one ``simulate_arm``
      run (``trajectory.command``) replayed through ``FastIntegrator.advance``
      from the initial state; only the advance loop is timed. Also the same
      replay from inside one compiled loop (no Python dispatch per step), to
      separate the integrator's own cost from the Python call overhead;
   b. closed loop: ``simulate_arm`` end to end (controller, Python-side
      recording, metrics);
   c. reference path (``solver="reference"``), one run;
4. the whole condition grid (``condition_grid()``, 24 tasks) on the fast path
   for both valves;
5. verdict against the target "one control step in at most 20 us".

Timed loops run with the garbage collector disabled; each repeated
measurement reports the median (used for the verdict) and the minimum.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import inspect
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import _common as common  # noqa: E402
import numba  # noqa: E402
import scipy  # noqa: E402
from _common import load_average, source_fingerprint, write_json  # noqa: E402
from numba import njit  # noqa: E402

from orv_gym.integrate.fast import DEFAULT_METHOD, METHODS, FastIntegrator, advance_method  # noqa: E402
from orv_gym.model import layout as L  # noqa: E402
from orv_gym.model.initial import initial_state  # noqa: E402
from orv_gym.params import SolverParams, preset  # noqa: E402
from orv_gym.simulation import REFERENCE_CASE, condition_grid, simulate_arm  # noqa: E402

TARGET_US_PER_STEP = 20.0
# the loop FastIntegrator runs by default (SolverParams().method), as a compile-time constant of replay_compiled
LOOP_CODE = METHODS.index(DEFAULT_METHOD)
VALVES = ("orv", "mvs")
DEFAULT_OUT = REPO / "benchmarks" / "results" / "bench_sim.json"


# ---------------------------------------------------------------------------
# 0. machine info


def machine_info() -> dict:
    return common.machine_info(numpy=np.__version__, numba=numba.__version__, scipy=scipy.__version__,
                               numba_cache_dir_env=os.environ.get("NUMBA_CACHE_DIR"), source=source_fingerprint())


# ---------------------------------------------------------------------------
# 1. first-call (compile / cache-load) cost in a fresh process

FIRST_CALL_SNIPPET = r"""
import json, time
t0 = time.perf_counter()
from orv_gym.simulation import simulate_arm
from orv_gym.params import preset
t1 = time.perf_counter()
r = simulate_arm(preset("default"))
t2 = time.perf_counter()
r2 = simulate_arm(preset("default"))
t3 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_call_s": t2 - t1, "second_call_s": t3 - t2,
                  "status": r.status}))
"""


def fresh_process_first_call(env_extra: dict | None = None) -> dict:
    env = dict(os.environ)
    env.update(env_extra or {})
    started = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", FIRST_CALL_SNIPPET], cwd=REPO, env=env, capture_output=True, text=True
    )
    total = time.perf_counter() - started
    if proc.returncode != 0:
        return {"error": proc.stderr[-2000:], "process_wall_s": total}
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["process_wall_s"] = total
    return out


def first_call_section(include_cold: bool) -> dict:
    result = {"default_cache": [fresh_process_first_call() for _ in range(2)]}
    if include_cold:
        with tempfile.TemporaryDirectory(prefix="numba_cold_") as cache_dir:
            env = {"NUMBA_CACHE_DIR": cache_dir}
            result["empty_private_cache"] = [fresh_process_first_call(env) for _ in range(2)]
    return result


# ---------------------------------------------------------------------------
# helpers


def timed(fn, repeats: int) -> list[float]:
    """Wall seconds of ``fn()`` over ``repeats`` calls, GC disabled while timing."""
    times = []
    for _ in range(repeats):
        gc.collect()
        gc.disable()
        try:
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        finally:
            gc.enable()
    return times


def summarize(times: list[float], steps: int, sim_s: float) -> dict:
    med, best = statistics.median(times), min(times)
    return {
        "repeats": len(times),
        "wall_s_median": med,
        "wall_s_min": best,
        "steps": steps,
        "us_per_step_median": med / steps * 1e6,
        "us_per_step_min": best / steps * 1e6,
        "sim_s_per_wall_s_median": sim_s / med,
    }


@njit
def replay_compiled(y, quad, commands, steps, dt, h_max, h_first, p, scale, ws, jac, wrr, piv, wss):
    """The replay loop of section 3a inside one compiled function (no per-step dispatch).

    The scratch is spelled out (not ``*scratch``): numba would pass the loop's code through a tuple
    and lose it as a compile-time constant, which ``advance_method`` needs.
    """
    total = 0
    worst = 0
    for i in range(steps):
        st, n = advance_method(LOOP_CODE, y, quad, commands[i], dt, h_max, h_first, p, scale, ws, jac, wrr, piv,
                               wss)
        total += n
        if st > worst:
            worst = st
    return worst, total


def integrator_scratch(integ: FastIntegrator) -> tuple:
    """The arguments FastIntegrator.advance passes to its loop after h_max, read off ``advance_method``'s signature.

    ``advance_method(method, y, quad, u, dt, h_max, <rest>)``: each name in
    <rest> is the integrator's attribute ``_<name>`` (``p`` is ``params``), so
    this follows the integrator's scratch buffers if they change.
    """
    names = list(inspect.signature(advance_method).parameters)[1:]
    if names[:5] != ["y", "quad", "u", "dt", "h_max"]:
        raise RuntimeError(f"unexpected signature of integrate.fast.advance_method: {names}")
    return tuple(integ.params if n == "p" else getattr(integ, "_" + n) for n in names[5:])


# ---------------------------------------------------------------------------
# 3. one valve on the reference case


def plant_step(valve: str, repeats: int) -> dict:
    """3a: replay the recorded closed-loop inputs through FastIntegrator.advance."""
    sp = SolverParams()
    task = REFERENCE_CASE
    params = preset("default", valve_type=valve)
    run = simulate_arm(params, task, solver_params=sp)
    commands = np.ascontiguousarray(run.trajectory.command)
    steps = commands.shape[0] - 1  # the last sample's command is never applied
    plant = task.apply(params)
    packed = L.pack_params(plant)
    y0, _ = initial_state(plant, task.initial_angle_rad)
    dt = sp.control_dt_s

    state = {}

    def setup():
        state["y"] = y0.copy()
        state["quad"] = np.zeros(L.N_QUAD)
        state["integ"] = FastIntegrator(packed, sp.substeps, sp.tolerance)

    def loop():
        y, quad, integ = state["y"], state["quad"], state["integ"]
        for i in range(steps):
            integ.advance(y, quad, commands[i], dt)

    times = []
    for _ in range(repeats):
        setup()
        times += timed(loop, 1)
    integ = state["integ"]
    out = summarize(times, steps, steps * dt)
    out["mean_substeps_per_step"] = integ.substeps_taken / steps
    # the replay must reproduce the closed-loop run exactly (same integrator, same inputs)
    out["replay_max_abs_state_diff"] = float(np.max(np.abs(state["y"] - run.trajectory.states[-1])))
    out["replay_final_angle_deg"] = float(np.degrees(state["y"][0]))
    out["closed_loop_final_angle_deg"] = float(np.degrees(run.trajectory.angle[-1]))

    out["us_per_substep_median"] = out["wall_s_median"] / integ.substeps_taken * 1e6
    # untimed pass: how the substeps are spread over the control steps
    integ = FastIntegrator(packed, sp.substeps, sp.tolerance)
    y, quad = y0.copy(), np.zeros(L.N_QUAD)
    per_step = np.zeros(steps, dtype=np.int64)
    for i in range(steps):
        before = integ.substeps_taken
        integ.advance(y, quad, commands[i], dt)
        per_step[i] = integ.substeps_taken - before
    out["substeps_per_step_percentiles"] = {
        f"p{q}": float(np.percentile(per_step, q)) for q in (10, 50, 90, 99)
    }
    out["substeps_per_step_max"] = int(per_step.max())
    out["substeps_floor"] = sp.substeps  # h_max = control_dt / substeps
    out["substeps_per_step_by_50ms"] = [float(per_step[j:j + 50].mean()) for j in range(0, steps, 50)]

    # the same replay inside one compiled loop
    def compiled():
        integ = FastIntegrator(packed, sp.substeps, sp.tolerance)
        y, quad = y0.copy(), np.zeros(L.N_QUAD)
        state["compiled"] = replay_compiled(
            y, quad, commands, steps, dt, dt / sp.substeps, *integrator_scratch(integ)
        )
        state["y_compiled"] = y

    try:
        compiled()  # compile
    except Exception as exc:  # the integrator's internals changed: report, do not guess
        out["compiled_loop"] = {"error": f"{type(exc).__name__}: {exc}"}
        out["python_dispatch_us_per_step"] = None
        return out
    ctimes = timed(compiled, repeats)
    out["compiled_loop"] = summarize(ctimes, steps, steps * dt)
    out["compiled_loop"]["mean_substeps_per_step"] = state["compiled"][1] / steps
    out["compiled_loop"]["replay_max_abs_state_diff"] = float(
        np.max(np.abs(state["y_compiled"] - run.trajectory.states[-1]))
    )
    out["python_dispatch_us_per_step"] = out["us_per_step_median"] - out["compiled_loop"]["us_per_step_median"]
    return out


def closed_loop(valve: str, repeats: int) -> dict:
    """3b: simulate_arm end to end."""
    params = preset("default", valve_type=valve)
    holder = {}

    def run():
        holder["r"] = simulate_arm(params, REFERENCE_CASE)

    times = timed(run, repeats)
    r = holder["r"]
    steps = len(r.trajectory.time) - 1
    out = summarize(times, steps, r.sim_time_s)
    out["status"] = r.status
    out["inner_loop_wall_s_last"] = r.wall_time_s  # simulate_arm's own timer (loop only, no metrics)
    return out


def reference_path(valve: str) -> dict:
    """3c: one run of the reference (Radau) path."""
    params = preset("default", valve_type=valve)
    t0 = time.perf_counter()
    r = simulate_arm(params, REFERENCE_CASE, solver="reference")
    wall = time.perf_counter() - t0
    steps = len(r.trajectory.time) - 1
    return {
        "wall_s": wall,
        "steps": steps,
        "us_per_step": wall / steps * 1e6,
        "sim_s_per_wall_s": r.sim_time_s / wall,
        "status": r.status,
        "dip_deg": r.metrics["dip_deg"],
        "iae": r.metrics["iae"],
    }


# ---------------------------------------------------------------------------
# 4. the condition grid


def grid(repeats: int) -> dict:
    tasks = condition_grid()
    params = {v: preset("default", valve_type=v) for v in VALVES}
    holder = {}

    per_run_walls: list[list[float]] = []

    def run_all():
        results = []
        for v in VALVES:
            for task in tasks:
                results.append(simulate_arm(params[v], task))
        holder["results"] = results
        per_run_walls.append([r.wall_time_s for r in results])

    times = timed(run_all, repeats)
    results = holder["results"]
    walls = np.array(per_run_walls)  # (repeats, runs): simulate_arm's own loop timer
    steps = sum(len(r.trajectory.time) - 1 for r in results)
    sim_s = sum(r.sim_time_s for r in results)
    out = summarize(times, steps, sim_s)
    out["runs"] = len(results)
    out["tasks_per_valve"] = len(tasks)
    statuses: dict[str, int] = {}
    for r in results:
        statuses[r.status] = statuses.get(r.status, 0) + 1
    out["statuses"] = statuses
    out["per_run"] = [
        {"valve": r.valve, "rise_deg": t.rise_deg, "tip_mass_kg": t.tip_mass_kg, "status": r.status,
         "steps": len(r.trajectory.time) - 1, "inner_loop_wall_s_min": float(walls[:, j].min()),
         "us_per_step": float(walls[:, j].min()) / (len(r.trajectory.time) - 1) * 1e6}
        for j, (r, t) in enumerate(zip(results, [t for _ in VALVES for t in tasks]))
    ]
    return out


# ---------------------------------------------------------------------------
# output


def verdict(us: float) -> str:
    return ("MET" if us <= TARGET_US_PER_STEP else "NOT MET") + f" ({us:.1f} us)"


def print_report(res: dict) -> None:
    m = res["machine"]
    print(f"\nmachine: {m['cpu']}, {m['nproc']} cpus, {m['platform']}")
    print(f"python {m['python']}, numpy {m['numpy']}, numba {m['numba']}, scipy {m['scipy']}")
    print(f"load average at start {m['load_average_start']}, at end {res['load_average_end']}")
    src = m["source"]
    print(f"code: HEAD {str(src.get('git_head'))[:10]}, dirty {src.get('dirty_files')}, "
          f"orv_gym sha256 {src['orv_gym_sha256'][:12]}")

    print("\n1. first call in a fresh process (seconds)")
    print(f"   {'cache':<22}{'run':>4}{'import':>9}{'1st call':>10}{'2nd call':>10}{'process':>9}")
    for label, runs in res["first_call"].items():
        for i, r in enumerate(runs, 1):
            if "error" in r:
                print(f"   {label:<22}{i:>4}  ERROR: {r['error'][-200:]}")
                continue
            print(f"   {label:<22}{i:>4}{r['import_s']:>9.2f}{r['first_call_s']:>10.2f}"
                  f"{r['second_call_s']:>10.3f}{r['process_wall_s']:>9.2f}")
    print(f"   warm-up in this process: {res['warmup_s']:.2f} s")

    print("\n3. reference case (20 deg rise, 2.2 kg, 0.5 s = 500 control steps of 1 ms)")
    hdr = f"   {'measurement':<40}{'us/step med':>12}{'us/step min':>12}{'sim s/wall s':>13}{'substeps':>9}"
    print(hdr)
    for v in VALVES:
        r = res["reference_case"][v]
        a, c, b, ref = r["plant_step"], r["plant_step"]["compiled_loop"], r["closed_loop"], r["reference_path"]
        print(f"   {v.upper() + ' a. plant step (FastIntegrator.advance)':<40}{a['us_per_step_median']:>12.1f}"
              f"{a['us_per_step_min']:>12.1f}{a['sim_s_per_wall_s_median']:>13.1f}"
              f"{a['mean_substeps_per_step']:>9.2f}")
        if "error" in c:
            print(f"   {v.upper() + '    same, one compiled loop':<40}  unavailable: {c['error']}")
        else:
            print(f"   {v.upper() + '    same, one compiled loop':<40}{c['us_per_step_median']:>12.1f}"
                  f"{c['us_per_step_min']:>12.1f}{c['sim_s_per_wall_s_median']:>13.1f}"
                  f"{c['mean_substeps_per_step']:>9.2f}")
        print(f"   {v.upper() + ' b. closed loop (simulate_arm)':<40}{b['us_per_step_median']:>12.1f}"
              f"{b['us_per_step_min']:>12.1f}{b['sim_s_per_wall_s_median']:>13.1f}{'':>9}")
        print(f"   {v.upper() + ' c. reference path (1 run, ' + format(ref['wall_s'], '.1f') + ' s)':<40}"
              f"{ref['us_per_step']:>12.0f}{'':>12}{ref['sim_s_per_wall_s']:>13.4f}{'':>9}")
        pct = a["substeps_per_step_percentiles"]
        print(f"      substeps per control step: mean {a['mean_substeps_per_step']:.1f}, p10/p50/p90/p99 "
              f"{pct['p10']:.0f}/{pct['p50']:.0f}/{pct['p90']:.0f}/{pct['p99']:.0f}, max "
              f"{a['substeps_per_step_max']} (floor {a['substeps_floor']}); "
              f"{a['us_per_substep_median']:.2f} us per substep")
        if "error" in c:
            extra = ""
        else:
            extra = (f" (compiled: {c['replay_max_abs_state_diff']:.3g}); Python dispatch "
                     f"{a['python_dispatch_us_per_step']:.1f} us/step")
        print(f"      replay reproduces the closed-loop run: max |dy| = {a['replay_max_abs_state_diff']:.3g}"
              f"{extra}; statuses fast {b['status']}, reference {ref['status']}")

    g = res["grid"]
    print(f"\n4. condition grid, fast path: {g['runs']} runs ({g['tasks_per_valve']} tasks x 2 valves), "
          f"{g['steps']} steps")
    print(f"   total wall {g['wall_s_median']:.3f} s (median of {g['repeats']}, min {g['wall_s_min']:.3f} s), "
          f"{g['us_per_step_median']:.1f} us/step, {g['sim_s_per_wall_s_median']:.1f} sim s per wall s; "
          f"statuses {g['statuses']}")
    per = sorted(g["per_run"], key=lambda r: r["us_per_step"])
    print(f"   per run (simulate_arm inner loop, min over repeats): {per[0]['us_per_step']:.1f} us/step "
          f"({per[0]['valve']} {per[0]['rise_deg']:.0f} deg {per[0]['tip_mass_kg']} kg) to "
          f"{per[-1]['us_per_step']:.1f} us/step ({per[-1]['valve']} {per[-1]['rise_deg']:.0f} deg "
          f"{per[-1]['tip_mass_kg']} kg)")

    print(f"\n5. target: one control step in at most {TARGET_US_PER_STEP:.0f} us (median)")
    for line in res["verdicts"]:
        print(f"   {line}")
    for w in res["warnings"]:
        print(f"WARNING: {w}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON output (default %(default)s)")
    ap.add_argument("--no-cold", action="store_true",
                    help="skip the fresh-process runs with an empty private NUMBA_CACHE_DIR")
    args = ap.parse_args(argv)
    reps = {"plant": 5, "closed": 5, "grid": 1} if args.quick else {"plant": 30, "closed": 30, "grid": 5}

    res: dict = {"settings": {"quick": args.quick, "repeats": reps, "target_us_per_step": TARGET_US_PER_STEP,
                              "solver_params": dataclasses.asdict(SolverParams())},
                 "warnings": []}
    res["machine"] = machine_info()
    if res["machine"]["load_average_start"] and res["machine"]["load_average_start"][0] > 0.5:
        res["warnings"].append(f"load average {res['machine']['load_average_start']} at start: "
                               "other jobs may distort the timings")

    print("1. first-call cost in fresh processes ...", flush=True)
    res["first_call"] = first_call_section(include_cold=not args.no_cold)

    print("2. warm-up ...", flush=True)
    t0 = time.perf_counter()
    for v in VALVES:
        simulate_arm(preset("default", valve_type=v))
    res["warmup_s"] = time.perf_counter() - t0

    res["reference_case"] = {}
    for v in VALVES:
        print(f"3. {v}: plant step, closed loop, reference path ...", flush=True)
        res["reference_case"][v] = {
            "load_average_before": load_average(),
            "plant_step": plant_step(v, reps["plant"]),
            "closed_loop": closed_loop(v, reps["closed"]),
            "reference_path": reference_path(v),
        }
    print("4. condition grid ...", flush=True)
    res["grid"] = {"load_average_before": load_average(), **grid(reps["grid"])}
    res["load_average_end"] = load_average()

    verdicts = []
    for v in VALVES:
        r = res["reference_case"][v]
        verdicts.append(f"{v.upper()} plant step (FastIntegrator.advance from Python): "
                        f"{verdict(r['plant_step']['us_per_step_median'])}")
        cl = r["plant_step"]["compiled_loop"]
        if "us_per_step_median" in cl:
            verdicts.append(f"{v.upper()} plant step (one compiled loop): {verdict(cl['us_per_step_median'])}")
        verdicts.append(f"{v.upper()} closed loop (simulate_arm): {verdict(r['closed_loop']['us_per_step_median'])}")
    verdicts.append(f"condition grid, both valves (simulate_arm): {verdict(res['grid']['us_per_step_median'])}")
    res["verdicts"] = verdicts
    res["target_met"] = {
        f"{v}_{kind}": (res["reference_case"][v][kind]["us_per_step_median"] <= TARGET_US_PER_STEP)
        for v in VALVES for kind in ("plant_step", "closed_loop")
    }
    res["target_met"]["grid"] = res["grid"]["us_per_step_median"] <= TARGET_US_PER_STEP
    end = res["load_average_end"]
    if end and end[0] > 1.5:
        res["warnings"].append(f"load average {end} at end: other jobs may have distorted the timings")
    fresh = res["first_call"]["default_cache"]
    if len(fresh) == 2 and "first_call_s" in fresh[1] and fresh[1]["first_call_s"] > 1.0:
        res["warnings"].append("the second fresh process still took > 1 s for its first call: "
                               "numba's cache did not serve it")

    print_report(res)
    write_json(args.out, res)
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
