"""Where a substep of the default solver's compiled work goes, under random direct actions.

    python benchmarks/profile_step.py            # -> benchmarks/results/profile_step.json
    python benchmarks/profile_step.py --steps 100 --repeats 3
    python benchmarks/profile_step.py --callgrind --nrt   # the file's callgrind and nrt_comparison sections

For each valve, one direct-mode episode of the ``-v1`` env under uniform
random actions (``agreement.random_episode``, reset seed 1000) is replayed
open loop through the exact-spool loop (``advance_exact_spool``), in three ways:

1. *timed*: the compiled loop over the episode's control steps (min over
   ``--repeats``): the cost of a control step, and of a try of a substep
   (accepted or rejected);
2. *counted*: the same replay with the loop's Python source run
   (``py_func``) and its calls counted (bit for bit the same trajectory: the
   callees are the compiled ones): tries, accepted substeps, port-edge
   searches and how many times they advanced the spool, spool evaluations;
3. *in parts*: every try recorded in (2) (state, commands, size) is replayed
   by a compiled driver that runs the try's parts up to a given one
   (the spool over the try and the port-edge search; + the Jacobian
   evaluation; + the factorization of W; + the two stages; + the error norm
   and the update), min over ``--repeats``; each part's cost is the
   difference to the part before. The parts' sum is checked against (1).

Wall-clock times on a shared machine move with the load (recorded in the
file); the counts do not, and neither do instruction counts:
``--callgrind`` reruns (1) and (3) under valgrind's callgrind (instructions
executed, switched on only around each timed replay by client requests from
a small C helper built with the system's C compiler), which is what the
shares in the file's ``callgrind`` section are computed from.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import load_average, machine_info, source_fingerprint, write_json
from agreement import random_episode
from numba import njit

from orv_gym.integrate import exact_spool as X
from orv_gym.integrate.fast import FastIntegrator
from orv_gym.integrate.rosenbrock import accept_substep, factor_w, stage_views, work_start
from orv_gym.model import layout as L
from orv_gym.model.plain import plain
from orv_gym.model.system import evaluate, ledger_jacobian_offset
from orv_gym.versions import LATEST_VERSION, VERSIONS

OUT = Path(__file__).parent / "results" / "profile_step.json"
PARTS = ("spool_and_port_edges", "evaluate_with_jacobian", "factor_w", "two_stages", "error_norm_and_update")


@njit(cache=True)
def replay_tries(Y, Q, U, H, upto, p, scale, ws, jac, wrr, piv, wss, y, quad):
    """The parts (up to ``upto``, 1..5) of each recorded try of advance_exact_spool, in its order of calls.

    Runs on copies (``y``, ``quad``) of the recorded state; returns a checksum
    so that nothing is optimized away.
    """
    N = y.shape[0]
    n = int(p[L.P_N_UNITS])
    orv = int(p[L.P_VALVE_TYPE]) == L.VALVE_ORV
    ns = 1 if orv else n
    i_s = 2 + n
    width = p[L.P_XMAX]
    lo_edge = -width
    hi_edge = (2.0 * (n - 1) + 1.0) * width if orv else width
    f0, k1, k2, ystage, tmp, g0, g1 = stage_views(ws, N)
    o = ws.shape[0] - X.exact_spool_tail_size(ns)
    work = ws[work_start(N):o]
    sp = ws[o:o + 3 * ns]
    sc = ws[o + 3 * ns:o + 6 * ns]
    buf = ws[o + 6 * ns:o + 6 * ns + 3]
    sw = ws[o + 6 * ns + 3:o + 6 * ns + 39]
    for j in range(ns):
        sc[3 * j] = scale[i_s + j]
        sc[3 * j + 1] = scale[i_s + ns + j]
        sc[3 * j + 2] = scale[i_s + 2 * ns + j]
    o_lj = ledger_jacobian_offset(n)
    check = 0.0
    for k in range(Y.shape[0]):
        for r in range(N):
            y[r] = Y[k, r]
        for r in range(quad.shape[0]):
            quad[r] = Q[k, r]
        u = U[k]
        h = H[k]
        for j in range(ns):
            X._spool_at(y, u[j], h, p, sc[3 * j:3 * j + 3], sw, j, ns, i_s, sp[3 * j:3 * j + 3])
        h_edge = h
        j_edge = -1
        for j in range(ns):
            e = X.next_port_edge(y[i_s + j], sp[3 * j], width, lo_edge, hi_edge)
            if e == e:
                te = X._time_to_edge(y, u[j], h, sp[3 * j], j, e, p, sc[3 * j:3 * j + 3], sw, ns, i_s, buf)
                if te < h_edge:
                    h_edge = te
                    j_edge = j
        if j_edge >= 0:
            h = h_edge
            for j in range(ns):
                X._spool_at(y, u[j], h, p, sc[3 * j:3 * j + 3], sw, j, ns, i_s, sp[3 * j:3 * j + 3])
        check += sp[0]
        if upto < 2:
            continue
        st = evaluate(y, u, p, f0, g0, jac, plain(True), h, work)
        check += f0[0] + st
        if upto < 3:
            continue
        factor_w(jac, h, n, ns, wrr, piv, wss)
        check += wrr[0, 0]
        if upto < 4:
            continue
        X.known_spool_stages(y, u, h, p, f0, k1, k2, ystage, sp, g1, jac, wrr, piv, wss, tmp, work, n, ns, i_s)
        check += k2[0]
        if upto < 5:
            continue
        err = X.error_norm_volumes(ystage, scale, n, i_s, ns)
        if err <= 1.0:
            accept_substep(y, quad, k1, k2, g0, g1, work, o_lj, h, p, sp, i_s, ns, plain(0), st)
        check += err + y[0]
    return check


class Recorder:
    """Wraps the exact-spool module's callees to count calls and record each try's start (y, quad, u, h)."""

    NAMES = ("_spool_at", "next_port_edge", "_time_to_edge", "factor_w", "accept_substep")

    def __init__(self) -> None:
        self.counts = dict.fromkeys(self.NAMES + ("_spool_at_in_edge_search", "edge_searches_cutting"), 0)
        self.tries: list[tuple[np.ndarray, np.ndarray, np.ndarray, float]] = []
        self._pending: tuple[np.ndarray, np.ndarray, float] | None = None
        self._quad: np.ndarray | None = None
        self._u: np.ndarray | None = None
        self._in_edge = False
        self._originals = {name: getattr(X, name) for name in self.NAMES}

    def install(self) -> None:
        orig = self._originals

        def spool_at(y, u_j, tau, p, sc_j, sw, j, ns, i_s, out):
            if self._in_edge:
                self.counts["_spool_at_in_edge_search"] += 1
            else:
                self.counts["_spool_at"] += 1
                if self._pending is None and j == 0:
                    self._pending = (y.copy(), tau)
            return orig["_spool_at"](y, u_j, tau, p, sc_j, sw, j, ns, i_s, out)

        def next_port_edge(*args):
            self.counts["next_port_edge"] += 1
            return orig["next_port_edge"](*args)

        def time_to_edge(y, u_j, h, s_end, j, edge, p, sc_j, sw, ns, i_s, buf):
            self.counts["_time_to_edge"] += 1
            self._in_edge = True
            try:
                te = orig["_time_to_edge"].py_func(y, u_j, h, s_end, j, edge, p, sc_j, sw, ns, i_s, buf)
            finally:
                self._in_edge = False
            if te < h:
                self.counts["edge_searches_cutting"] += 1
            return te

        def factor_w_(*args):
            # once per try, after its spools and port edges: the try's start is complete
            self.counts["factor_w"] += 1
            y0, h0 = self._pending
            self.tries.append((y0, self._quad.copy(), self._u.copy(), h0))
            self._pending = None
            return orig["factor_w"](*args)

        def accept(*args):
            self.counts["accept_substep"] += 1
            return orig["accept_substep"](*args)

        for name, fn in (("_spool_at", spool_at), ("next_port_edge", next_port_edge), ("_time_to_edge", time_to_edge),
                         ("factor_w", factor_w_), ("accept_substep", accept)):
            setattr(X, name, fn)

    def uninstall(self) -> None:
        for name, fn in self._originals.items():
            setattr(X, name, fn)


def integrator_for(packed: np.ndarray) -> FastIntegrator:
    info = VERSIONS[LATEST_VERSION]
    return FastIntegrator(packed, info.solver_substeps, method=info.solver_method)


def replay(ep: dict, loop, integ: FastIntegrator) -> tuple[np.ndarray, int]:
    """The episode's commands through ``loop`` (compiled or its py_func) with the integrator's scratch."""
    y, quad = ep["y0"].copy(), np.zeros(L.N_QUAD)
    integ.reset()
    dt = 1e-3
    steps = 0
    for u in ep["commands"]:
        status, taken = loop(y, quad, np.ascontiguousarray(u, dtype=float), dt, dt / integ.substeps, integ._h_first,
                             integ.params, integ._scale, integ._ws, integ._jac, integ._wrr, integ._piv, integ._wss)
        steps += taken
        if status >= 2:
            break
    return y, steps


CALLGRIND_HELPER = r"""
#include <valgrind/callgrind.h>
void cg_on(void) { CALLGRIND_ZERO_STATS; CALLGRIND_START_INSTRUMENTATION; }
void cg_off(const char *name) { CALLGRIND_STOP_INSTRUMENTATION; CALLGRIND_DUMP_STATS_AT(name); }
"""


class Counter:
    """Wall-clock timing of a replay (the minimum over repeats), or its instructions under callgrind."""

    def __init__(self, helper: str | None) -> None:
        self.lib = ctypes.CDLL(helper) if helper else None

    def measure(self, name: str, fn, repeats: int) -> float:
        if self.lib is not None:
            self.lib.cg_on()
            fn()
            self.lib.cg_off(name.encode())
            return float("nan")  # read from the dump files by the parent
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            best = min(best, time.perf_counter() - t0)
        return best


def profile_valve(valve: str, steps: int, repeats: int, counter: Counter | None = None) -> dict:
    ep = random_episode(valve, 1000, steps=steps)
    packed = ep["packed"]
    integ = integrator_for(packed)
    n_steps = len(ep["commands"])
    counter = counter or Counter(None)
    # 1. timed: the compiled loop
    y_compiled, substeps = replay(ep, X.advance_exact_spool, integ)
    best = counter.measure(f"{valve}/loop", lambda: replay(ep, X.advance_exact_spool, integ), repeats)
    # 2. counted: the loop's source with counting callees
    rec = Recorder()
    rec.install()
    try:
        y_counted = ep["y0"].copy()
        quad = np.zeros(L.N_QUAD)
        integ.reset()
        for u in ep["commands"]:
            rec._quad = quad
            rec._u = np.ascontiguousarray(u, dtype=float)
            X.advance_exact_spool.py_func(y_counted, quad, rec._u, 1e-3,
                                          1e-3 / integ.substeps, integ._h_first, integ.params, integ._scale,
                                          integ._ws, integ._jac, integ._wrr, integ._piv, integ._wss)
    finally:
        rec.uninstall()
    same = bool(np.array_equal(y_compiled, y_counted))
    tries = rec.tries
    Y = np.array([t[0] for t in tries])
    Q = np.array([t[1] for t in tries])
    U = np.array([t[2] for t in tries])
    H = np.array([t[3] for t in tries])
    # 3. in parts
    y, quad = np.zeros(Y.shape[1]), np.zeros(L.N_QUAD)
    args = (packed, integ._scale, integ._ws, integ._jac, integ._wrr, integ._piv, integ._wss, y, quad)
    cumulative = []
    for upto in range(1, len(PARTS) + 1):
        replay_tries(Y[:2], Q[:2], U[:2], H[:2], upto, *args)  # compiled (or loaded) before timing
        t_best = counter.measure(f"{valve}/upto{upto}", lambda k=upto: replay_tries(Y, Q, U, H, k, *args), repeats)
        cumulative.append(t_best / len(tries))
    parts_us = [1e6 * (c - (cumulative[i - 1] if i else 0.0)) for i, c in enumerate(cumulative)]
    per_try_us = 1e6 * best / len(tries)
    c = rec.counts
    if counter.lib is not None:
        return {"valve": valve, "control_steps": n_steps, "tries": len(tries)}
    return {
        "valve": valve, "control_steps": n_steps, "bit_identical_counted_replay": same,
        "loop_us_per_control_step": round(1e6 * best / n_steps, 2),
        "loop_us_per_try": round(per_try_us, 3),
        "per_control_step": {
            "tries": round(len(tries) / n_steps, 2),
            "accepted_substeps": round(c["accept_substep"] / n_steps, 2),
            "rejected_tries": round((len(tries) - c["accept_substep"]) / n_steps, 2),
            "port_edge_searches": round(c["_time_to_edge"] / n_steps, 2),
            "port_edge_searches_that_cut_the_try": round(c["edge_searches_cutting"] / n_steps, 2),
            "spool_evaluations_in_the_loop": round(c["_spool_at"] / n_steps, 2),
            "spool_evaluations_in_edge_searches": round(c["_spool_at_in_edge_search"] / n_steps, 2),
        },
        "substeps_compiled_replay": substeps,
        "parts_us_per_try": {name: round(v, 3) for name, v in zip(PARTS, parts_us)},
        "parts_share": {name: round(v / sum(parts_us), 3) for name, v in zip(PARTS, parts_us)},
        "parts_sum_over_loop": round(sum(parts_us) / per_try_us, 3),
    }


def callgrind_section(steps: int) -> dict:
    """Instructions per control step and per try of each part: this script's replays rerun under callgrind.

    numba keys its cache by CPU name and features, which valgrind's CPU
    emulation reports differently: the run under valgrind is told this
    machine's (NUMBA_CPU_NAME / NUMBA_CPU_FEATURES), so that it loads the code
    compiled natively (by this process, before) instead of compiling under
    valgrind.
    """
    from numba.core.registry import cpu_target

    _, cpu_name, features = cpu_target.target_context.codegen().magic_tuple()
    with tempfile.TemporaryDirectory(prefix="orv_gym_callgrind_") as tmp:
        src, lib = Path(tmp) / "cg.c", Path(tmp) / "libcg.so"
        src.write_text(CALLGRIND_HELPER)
        subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-o", str(lib), str(src)], check=True)
        env = {**os.environ, "NUMBA_CPU_NAME": cpu_name, "NUMBA_CPU_FEATURES": features}
        cmd = ["valgrind", "--tool=callgrind", "--instr-atstart=no", f"--callgrind-out-file={tmp}/cg.out",
               sys.executable, __file__, "--steps", str(steps), "--inside-callgrind", str(lib)]
        done = subprocess.run(cmd, env=env, capture_output=True, text=True)
        if done.returncode != 0:
            return {"error": done.stderr[-2000:]}
        counts = json.loads(done.stdout.strip().splitlines()[-1])
        instructions: dict[str, int] = {}
        for dump in Path(tmp).glob("cg.out.*"):
            text = dump.read_text()
            trigger = next((ln for ln in text.splitlines() if ln.startswith("desc: Trigger:")), "")
            name = trigger.split("Client Request: ")[-1].strip()
            total = next((ln for ln in text.splitlines() if ln.startswith("totals:")), None)
            if total and "/" in name:
                instructions[name] = int(total.split()[1])
    out = {"cpu_name": cpu_name}
    for valve, c in counts.items():
        loop = instructions[f"{valve}/loop"]
        cumulative = [instructions[f"{valve}/upto{k}"] / c["tries"] for k in range(1, len(PARTS) + 1)]
        parts = [v - (cumulative[i - 1] if i else 0.0) for i, v in enumerate(cumulative)]
        out[valve] = {
            "instructions_per_control_step": round(loop / c["control_steps"]),
            "instructions_per_try": round(loop / c["tries"]),
            "parts_instructions_per_try": {name: round(v) for name, v in zip(PARTS, parts)},
            "parts_share": {name: round(v / sum(parts), 3) for name, v in zip(PARTS, parts)},
            "parts_sum_over_loop": round(sum(parts) * c["tries"] / loop, 3),
        }
    return out


def loop_only(steps: int, repeats: int) -> dict:
    """Section (1) alone, for each valve: the timed compiled loop and a hash of the final state."""
    import hashlib

    out = {}
    for valve in ("orv", "mvs"):
        ep = random_episode(valve, 1000, steps=steps)
        integ = integrator_for(ep["packed"])
        y, substeps = replay(ep, X.advance_exact_spool, integ)
        best = Counter(None).measure(f"{valve}/loop", lambda ep=ep, integ=integ: replay(ep, X.advance_exact_spool, integ),
                                     repeats)
        out[valve] = {"loop_us_per_control_step": round(1e6 * best / len(ep["commands"]), 2), "substeps": substeps,
                      "final_state_sha256": hashlib.sha256(y.tobytes()).hexdigest()}
    return out


def nrt_section(steps: int, repeats: int) -> dict:
    """The timed loop compiled with numba's reference counting (``ORV_GYM_NUMBA_NRT=1``, orv_gym/compiled.py)
    against the default (without), each in a fresh process on its own numba cache: the same state bit for bit?"""
    runs = {}
    for label, nrt in (("without_nrt", "0"), ("with_nrt", "1"), ("without_nrt_again", "0")):
        with tempfile.TemporaryDirectory(prefix="orv_gym_nrt_") as cache:
            env = {**os.environ, "ORV_GYM_NUMBA_NRT": nrt, "NUMBA_CACHE_DIR": cache}
            cmd = [sys.executable, __file__, "--steps", str(steps), "--repeats", str(repeats), "--loop-only"]
            done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
            runs[label] = json.loads(done.stdout.strip().splitlines()[-1])
    out: dict = {"runs": runs}
    for valve in ("orv", "mvs"):
        without = min(runs[k][valve]["loop_us_per_control_step"] for k in ("without_nrt", "without_nrt_again"))
        with_nrt = runs["with_nrt"][valve]["loop_us_per_control_step"]
        out[valve] = {"us_per_control_step_with_nrt": with_nrt, "us_per_control_step_without_nrt": without,
                      "time_saved_fraction": round(1.0 - without / with_nrt, 3),
                      "same_final_state": len({r[valve]["final_state_sha256"] for r in runs.values()}) == 1}
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=300, help="control steps of the episode per valve")
    ap.add_argument("--repeats", type=int, default=5, help="timed repeats (the minimum is kept)")
    ap.add_argument("--callgrind", action="store_true", help="also count instructions under valgrind's callgrind")
    ap.add_argument("--nrt", action="store_true",
                    help="also time the loop compiled with numba's reference counting (fresh processes and caches)")
    ap.add_argument("--inside-callgrind", default=None, help=argparse.SUPPRESS)  # the run under valgrind
    ap.add_argument("--loop-only", action="store_true", help=argparse.SUPPRESS)  # a child of --nrt
    args = ap.parse_args(argv)
    if args.loop_only:
        print(json.dumps(loop_only(args.steps, args.repeats)))
        return
    if args.inside_callgrind:
        counter = Counter(args.inside_callgrind)
        print(json.dumps({valve: profile_valve(valve, args.steps, 1, counter) for valve in ("orv", "mvs")}))
        return
    data = {"machine": machine_info(source=source_fingerprint()), "load_average_start": load_average(),
            "version": LATEST_VERSION, "solver": VERSIONS[LATEST_VERSION].solver_method,
            "parts": dict(zip(PARTS, (
                "the spools over the try (exact where linear), the port-edge search (regula falsi on the exact "
                "spool) and the spools again over a try cut at an edge",
                "the right-hand side with its Jacobian (model/system.py evaluate)",
                "W = I - gamma h J: dense LU of the arm/muscles/power-unit block, 3 x 3 inverses of the spools",
                "the two ROS2 stages: two solves with W and the right-hand side at the second stage",
                "the error norm on the arm and the fluid volumes, and the state and ledger update")))}
    for valve in ("orv", "mvs"):
        data[valve] = profile_valve(valve, args.steps, args.repeats)
        print(valve, data[valve]["loop_us_per_control_step"], "us/step", data[valve]["parts_share"], flush=True)
    if args.callgrind:
        data["callgrind"] = callgrind_section(args.steps)
        print("callgrind", data["callgrind"], flush=True)
    if args.nrt:
        data["nrt_comparison"] = nrt_section(args.steps, args.repeats)
        print("nrt", {v: data["nrt_comparison"][v] for v in ("orv", "mvs")}, flush=True)
    data["load_average_end"] = load_average()
    write_json(OUT, data)


if __name__ == "__main__":
    main()
