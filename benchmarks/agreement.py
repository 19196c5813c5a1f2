"""Fast path against the reference path, and the fast path's own convergence: every accuracy figure.

    python benchmarks/agreement.py                       # -> benchmarks/results/agreement.json (latest version)
    python benchmarks/agreement.py --env-version v0      # -> benchmarks/results/agreement_v0.json
    python benchmarks/agreement.py --reference-only      # only fill the reference cache (long: Radau)
    python benchmarks/agreement.py --cached-only         # section 3 on the episodes already referenced

One command regenerates every accuracy number of docs/performance.md and
docs/model.md section 9 for an env version (its plant preset, baseline design
and default solver, ``orv_gym.versions``); the fast-path methods compared are
``--methods`` (default: the new default "exact_spool" and the previous "ros2").

1. Smooth commands (the baseline controller in closed loop): for the
   reference case and the 45 deg / 2.2 kg case, both valves, each method's
   largest arm-angle difference over all control instants, relative IAE
   difference, recruitment instants and substeps per control step.
2. Convergence of the version's default method: the relative IAE change when
   the largest substep is halved, the tolerance is halved, or the orifice
   transition pressure is halved.
3. Random exploration: episodes of the env in direct mode (default kwargs,
   ``reset(seed=s)``) driven by uniform random actions drawn from
   ``default_rng(1000 + s)``, on two disjoint sets of reset seeds: ``tune``
   (``TUNE_SEEDS``, the only ones looked at while choosing the solvers'
   settings) and ``eval`` (``EVAL_SEEDS``, never used for tuning; the stated
   figures). In direct mode the valve commands are the scaled actions (no
   feedback), so they do not depend on the integrator: they are replayed open
   loop from the episode's initial state on the episode's plant through each
   method (``FastIntegrator``; the version's default is checked bit-identical
   to the env) and through the reference path (Radau, rtol 1e-9). Per episode:
   max |angle error| over the control instants, muscle-pressure error
   percentiles, substeps and replay time; per set and valve: the distribution
   over episodes (percentiles and a histogram). Yardstick (eval set): the same
   commands on the plant with the valve flow or the bulk modulus changed by
   1 %, both with the fast path at a tight setting (``YARDSTICK_SOLVER``, its
   own error against the reference recorded next to it).

The reference runs (minutes per random-action episode) are cached in
``results/random_reference.npz``, keyed by a hash of the packed plant, the
initial state and the commands (the smooth cases: of the plant, the task and
the baseline design), and saved as each one ends: a rerun on a recalibrated
plant recomputes only what changed, an interrupted one resumes.
tests/test_solvers.py and tests/test_exact_spool.py assert the limits; this
script records the measured values.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace
from pathlib import Path

import numpy as np
from _common import load_average, machine_info, source_fingerprint, write_json  # noqa: E402  (also puts this checkout first on sys.path)

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))  # this checkout's orv_gym, not an installed one

from orv_gym import ENV_IDS_BY_VERSION, LATEST_VERSION, VERSIONS  # noqa: E402
from orv_gym import simulation as S  # noqa: E402
from orv_gym.envs.info import task_from_info  # noqa: E402
from orv_gym.integrate.fast import FastIntegrator  # noqa: E402
from orv_gym.integrate.reference import ReferenceIntegrator  # noqa: E402
from orv_gym.model import layout as L  # noqa: E402
from orv_gym.model.initial import initial_state  # noqa: E402
from orv_gym.model.system import muscle_pressures  # noqa: E402
from orv_gym.params import SolverParams, preset  # noqa: E402
from orv_gym.simulation import ArmTask, simulate_arm  # noqa: E402

OUT = Path(__file__).parent / "results" / "agreement.json"
CACHE = Path(__file__).parent / "results" / "random_reference.npz"
# the random-action episodes' reset seeds: the integrators' settings were chosen on TUNE_SEEDS only;
# EVAL_SEEDS were not looked at while tuning (their figures are the ones docs/performance.md states)
TUNE_SEEDS = "0-7"
EVAL_SEEDS = "1000-1031"
# the default, the previous default, the default with half the largest substep (0.125 ms), and with its
# error scales doubled (solver_tolerance=2: the accuracy a faster setting costs; not a default)
METHODS_COMPARED = ("exact_spool", "ros2", "exact_spool@8", "exact_spool~2")
YARDSTICK_SOLVER = SolverParams(substeps=16, tolerance=0.02)
YARDSTICK_FACTORS = {"valve_flow_1pct": ("valve.nominal_flow_m3_s", 1.01),
                     "bulk_modulus_1pct": ("muscle.bulk_modulus_pa", 1.01)}




DEFAULT_SOLVER = SolverParams()


def substeps_per_step(params, task, solver_params=DEFAULT_SOLVER, controller=None):
    """Run the fast path once, counting substeps (through the integrator factory)."""
    made = {}
    original = S.make_integrator

    def counting(packed, solver, sp):
        made["integrator"] = FastIntegrator(packed, sp.substeps, sp.tolerance, method=sp.method)
        return made["integrator"]

    S.make_integrator = counting
    try:
        result = simulate_arm(params, task, controller=controller, solver_params=solver_params)
    finally:
        S.make_integrator = original
    return result, made["integrator"].substeps_taken / (len(result.trajectory.time) - 1)


# ---------------------------------------------------------------------------
# 3. random exploration


def random_episode(valve: str, seed: int, steps: int | None = None, version: str = LATEST_VERSION) -> dict:
    """The env's direct-mode episode under uniform random actions: plant, initial state, commands."""
    import gymnasium as gym

    import orv_gym  # noqa: F401

    env = gym.make(ENV_IDS_BY_VERSION[version][valve], action_mode="direct")
    _, info = env.reset(seed=seed)
    base = env.unwrapped
    y0, packed, task = base._y.copy(), base._p_plant.copy(), task_from_info(info)
    rng = np.random.default_rng(1000 + seed)
    commands, angles = [], [float(y0[0])]
    while steps is None or len(commands) < steps:
        _, _, terminated, truncated, step_info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        commands.append(step_info["valve_command_v"].copy())
        angles.append(step_info["angle_rad"])
        if terminated or truncated:
            break
    return {"valve": valve, "seed": seed, "task": task, "y0": y0, "packed": packed,
            "commands": np.asarray(commands), "env_angles": np.asarray(angles), "terminated": bool(terminated)}


def replay(packed, y0, commands, integrator, dt: float = 1e-3) -> dict:
    """Open-loop replay of the commands: angle and muscle pressures at every control instant."""
    n = int(packed[L.P_N_UNITS])
    y, quad = y0.copy(), np.zeros(L.N_QUAD)
    angles = np.full(len(commands) + 1, np.nan)
    pressures = np.full((len(commands) + 1, n), np.nan)
    buf = np.zeros(n)
    angles[0] = y[0]
    muscle_pressures(y, packed, buf)
    pressures[0] = buf
    status = 0
    for k, u in enumerate(commands):
        status = integrator.advance(y, quad, np.ascontiguousarray(u, dtype=float), dt)
        angles[k + 1] = y[0]
        muscle_pressures(y, packed, buf)
        pressures[k + 1] = buf
        if status >= 2:
            break
    return {"angles": angles, "pressures": pressures, "status": status}


def episode_key(ep: dict) -> str:
    h = hashlib.sha256()
    for a in (ep["packed"], ep["y0"], ep["commands"]):
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return f"{ep['valve']}_{ep['seed']}_{h.hexdigest()[:16]}"


def _reference_job(ep: dict) -> tuple[str, dict, float]:
    t0 = time.perf_counter()
    out = replay(ep["packed"], ep["y0"], ep["commands"], ReferenceIntegrator(ep["packed"]))
    return episode_key(ep), out, time.perf_counter() - t0


def _load_cache() -> dict[str, dict]:
    cached: dict[str, dict] = {}
    if CACHE.exists():
        with np.load(CACHE) as z:
            for name in z.files:
                key, field = name.rsplit("__", 1)
                cached.setdefault(key, {})[field] = z[name]
    return cached


def _save_cache(cached: dict[str, dict]) -> None:
    fd, tmp = tempfile.mkstemp(dir=CACHE.parent, suffix=".npz")
    os.close(fd)
    np.savez_compressed(tmp, **{f"{k}__{f}": v for k, d in sorted(cached.items()) for f, v in d.items()})
    os.replace(tmp, CACHE)


def reference_runs(episodes: list[dict], workers: int, prune: bool = False) -> dict[str, dict]:
    """Reference replays, from the cache where the key matches, else computed (and cached as each one ends).

    The key hashes the packed plant, the initial state and the commands: a rerun
    on a new plant or with other actions recomputes only the episodes that
    changed. ``prune``: drop cached episodes not in ``episodes`` (keeps the
    committed file small).
    """
    cached = _load_cache()
    keys = [episode_key(ep) for ep in episodes]
    # seed by seed, both valves in turn: an interrupted run leaves both valves' first seeds done
    todo = sorted((ep for ep, key in zip(episodes, keys) if key not in cached), key=lambda e: (e["seed"], e["valve"]))
    if todo:
        print(f"reference: {len(todo)} of {len(episodes)} episodes to compute ({workers} workers)", flush=True)
        with ProcessPoolExecutor(workers) as pool:
            for future in as_completed([pool.submit(_reference_job, ep) for ep in todo]):
                key, out, wall = future.result()
                cached[key] = {"angles": out["angles"], "pressures": out["pressures"],
                               "status": np.array(out["status"]), "wall_s": np.array(wall)}
                cached = {**_load_cache(), **cached}  # what another run saved meanwhile stays
                _save_cache(cached)
                print(f"  {key}: {wall:.0f} s", flush=True)
    if prune and set(cached) != set(keys):
        cached = {k: cached[k] for k in keys}
        _save_cache(cached)
    return {key: cached[key] for key in keys}


def compare(a: dict, b: dict) -> dict:
    """Max angle error (deg) and muscle-pressure error percentiles (kPa) of a against b."""
    d_ang = np.degrees(np.abs(a["angles"] - b["angles"]))
    d_p = np.abs(a["pressures"] - b["pressures"]).ravel() / 1e3
    return {"max_angle_err_deg": float(np.nanmax(d_ang)), "final_angle_err_deg": float(d_ang[-1]),
            "pressure_err_kpa_p50": float(np.nanpercentile(d_p, 50)),
            "pressure_err_kpa_p90": float(np.nanpercentile(d_p, 90)),
            "pressure_err_kpa_p99": float(np.nanpercentile(d_p, 99)),
            "pressure_err_kpa_max": float(np.nanmax(d_p))}


def perturbed(packed_plant: np.ndarray, ep: dict, name: str, factor: float, preset_name: str) -> tuple[np.ndarray, np.ndarray]:
    """The episode's plant with one parameter scaled (rebuilt from the preset and the task), and its initial state."""
    t = ep["task"]
    task = ArmTask(rise_deg=t["dtheta_deg"], tip_mass_kg=t["mass_kg"], period_s=t["period_s"], hold_s=t["hold_s"])
    plant = task.apply(preset(preset_name, valve_type=ep["valve"]))
    assert np.array_equal(L.pack_params(plant), packed_plant), "episode plant is not the nominal task plant"
    group, field = name.split(".")
    changed = plant.with_overrides(**{name: getattr(getattr(plant, group), field) * factor}).validate()
    y0, _ = initial_state(changed, task.initial_angle_rad)
    return L.pack_params(changed), y0


# episode max angle error (deg): the percentiles and the histogram bins of the summaries
PERCENTILES = (10, 25, 50, 75, 90, 95)
HISTOGRAM_EDGES_DEG = (0.0, 0.001, 0.01, 0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 2.0, float("inf"))


def summary(values: list[float]) -> dict:
    return {"median": float(np.median(values)), "max": float(np.max(values)), "min": float(np.min(values))}


def distribution(values: list[float]) -> dict:
    """Median, max, mean, percentiles and a histogram (fixed bins) of per-episode values."""
    v = np.asarray(values, dtype=float)
    counts, _ = np.histogram(v, bins=np.asarray(HISTOGRAM_EDGES_DEG))
    return {"n": int(v.size), **summary(values), "mean": float(v.mean()),
            "percentiles": {f"p{q}": float(np.percentile(v, q)) for q in PERCENTILES},
            "histogram": {"edges": [e if np.isfinite(e) else "inf" for e in HISTOGRAM_EDGES_DEG],
                          "counts": [int(c) for c in counts]}}


def solver_of(spec: str) -> SolverParams:
    """``METHOD[@SUBSTEPS][~TOLERANCE]`` -> SolverParams.

    ``"exact_spool"``: the method at its defaults; ``"exact_spool@8"``: with 8 substeps (h_max 0.125 ms);
    ``"exact_spool~2"``: with its error scales doubled (the env's ``solver_tolerance=2``).
    """
    rest, _, tolerance = spec.partition("~")
    method, _, substeps = rest.partition("@")
    kwargs: dict = {"method": method}
    if substeps:
        kwargs["substeps"] = int(substeps)
    if tolerance:
        kwargs["tolerance"] = float(tolerance)
    return SolverParams(**kwargs)


def method_rows(episodes: list[dict], refs: dict, spec: str) -> list[dict]:
    """One fast-path method (``solver_of(spec)``) on every episode: errors against the reference, substeps, time."""
    solver = solver_of(spec)
    method = solver.method
    rows = []
    for ep in episodes:
        warm = FastIntegrator(ep["packed"], solver.substeps, solver.tolerance, method=method)
        replay(ep["packed"], ep["y0"], ep["commands"][:2], warm)
        integ = FastIntegrator(ep["packed"], solver.substeps, solver.tolerance, method=method)
        t0 = time.perf_counter()
        res = replay(ep["packed"], ep["y0"], ep["commands"], integ)
        wall = time.perf_counter() - t0
        rows.append({"valve": ep["valve"], "seed": ep["seed"], "task": ep["task"], "steps": len(ep["commands"]),
                     "terminated": ep["terminated"], **compare(res, refs[episode_key(ep)]),
                     "substeps_per_step": integ.substeps_taken / len(ep["commands"]),
                     "replay_us_per_step": wall / len(ep["commands"]) * 1e6,
                     "_angles": res["angles"]})
    return rows


def method_summary(rows: list[dict]) -> dict:
    return {
        "max_angle_err_deg": distribution([r["max_angle_err_deg"] for r in rows]),
        "pressure_err_kpa_p50": summary([r["pressure_err_kpa_p50"] for r in rows]),
        "pressure_err_kpa_p99": summary([r["pressure_err_kpa_p99"] for r in rows]),
        "pressure_err_kpa_max": summary([r["pressure_err_kpa_max"] for r in rows]),
        "substeps_per_step_mean": float(np.mean([r["substeps_per_step"] for r in rows])),
        "replay_us_per_step_median": float(np.median([r["replay_us_per_step"] for r in rows])),
    }


def yardsticks(ep: dict, ref: dict, preset_name: str) -> dict:
    """What a 1 % model change does to the same numbers (fast path at a tight setting), and that setting's own error."""
    def tight(packed):
        return FastIntegrator(packed, YARDSTICK_SOLVER.substeps, YARDSTICK_SOLVER.tolerance, method="ros2")

    nominal = replay(ep["packed"], ep["y0"], ep["commands"], tight(ep["packed"]))
    row = {"yardstick_solver_vs_reference": compare(nominal, ref)}
    for label, (name, factor) in YARDSTICK_FACTORS.items():
        pp, y0p = perturbed(ep["packed"], ep, name, factor, preset_name)
        row[label] = compare(replay(pp, y0p, ep["commands"], tight(pp)), nominal)
    return row


def random_section(version: str, seed_sets: dict[str, list[int]], methods: tuple[str, ...], workers: int,
                   with_yardsticks: str | None, cached_only: bool = False) -> dict:
    """Section 3: every method on every seed set's episodes, both valves, against the cached reference runs.

    ``cached_only``: leave out the episodes whose reference run is not cached yet (listed in the JSON)
    instead of computing them.
    """
    info = VERSIONS[version]
    episodes = {name: [random_episode(v, s, version=version) for v in ("orv", "mvs") for s in seeds]
                for name, seeds in seed_sets.items()}
    missing: dict[str, list[str]] = {}
    if cached_only:
        cached = _load_cache()
        for name, eps in episodes.items():
            missing[name] = [f"{e['valve']}_{e['seed']}" for e in eps if episode_key(e) not in cached]
            episodes[name] = [e for e in eps if episode_key(e) in cached]
    every = [ep for eps in episodes.values() for ep in eps]
    refs = reference_runs(every, workers, prune=not cached_only)
    solver = SolverParams()
    out: dict = {"env_version": version, "version_solver_method": info.solver_method,
                 "seed_sets": {k: [min(v), max(v)] for k, v in seed_sets.items()},
                 "action_rng": "numpy default_rng(1000 + reset seed), uniform on the action space",
                 "solver": {"substeps": solver.substeps, "tolerance": solver.tolerance},
                 "episodes_per_valve": {name: {v: sum(e["valve"] == v for e in eps) for v in ("orv", "mvs")}
                                        for name, eps in episodes.items()},
                 "left_out_without_reference": missing, "methods": {}}
    for method in methods:
        for set_name, eps in episodes.items():
            for valve in ("orv", "mvs"):
                rows = method_rows([e for e in eps if e["valve"] == valve], refs, method)
                if not rows:
                    continue  # --cached-only, no reference run of this set and valve yet
                if method == info.solver_method:
                    for r, ep in zip(rows, (e for e in eps if e["valve"] == valve)):
                        assert np.array_equal(r["_angles"], ep["env_angles"]), "replay is not the env's trajectory"
                for r in rows:
                    del r["_angles"]
                o = {**method_summary(rows), "episodes": rows}
                out["methods"][f"{method}/{set_name}/{valve}"] = o
                d = o["max_angle_err_deg"]
                print(f"{method:12s} {set_name:5s} {valve}: episode max angle error p50 {d['median']:.3f} "
                      f"p90 {d['percentiles']['p90']:.3f} max {d['max']:.3f} deg, "
                      f"{o['substeps_per_step_mean']:.1f} substeps/step, {o['replay_us_per_step_median']:.0f} us/step",
                      flush=True)
    if with_yardsticks:
        out["yardsticks"] = {}
        for valve in ("orv", "mvs"):
            rows = [{"seed": ep["seed"], **yardsticks(ep, refs[episode_key(ep)], info.preset_name)}
                    for ep in episodes[with_yardsticks] if ep["valve"] == valve]
            if not rows:
                continue
            out["yardsticks"][valve] = {
                "seed_set": with_yardsticks,
                **{f"{label}_max_angle_err_deg": distribution([r[label]["max_angle_err_deg"] for r in rows])
                   for label in (*YARDSTICK_FACTORS, "yardstick_solver_vs_reference")},
                **{f"{label}_pressure_err_kpa_p99": summary([r[label]["pressure_err_kpa_p99"] for r in rows])
                   for label in YARDSTICK_FACTORS},
                "episodes": rows}
            y = out["yardsticks"][valve]
            print(f"yardsticks {valve}: 1% flow median {y['valve_flow_1pct_max_angle_err_deg']['median']:.3f} deg, "
                  f"1% bulk median {y['bulk_modulus_1pct_max_angle_err_deg']['median']:.3f} deg", flush=True)
    out["reference_wall_s"] = summary([float(refs[episode_key(ep)]["wall_s"]) for ep in every]) if every else None
    return out


# ---------------------------------------------------------------------------


def smooth_row(valve: str, task: ArmTask, fast, ref, substeps: float) -> dict:
    """One smooth-command case: largest angle difference, IAE difference, recruitment, substeps."""
    diff = np.degrees(np.abs(fast.trajectory.angle - ref.trajectory.angle))
    return {
        "valve": valve, "rise_deg": task.rise_deg, "tip_mass_kg": task.tip_mass_kg,
        "max_angle_diff_deg": float(diff.max()),
        "iae_fast": fast.metrics["iae"], "iae_reference": ref.metrics["iae"],
        "iae_rel_diff": fast.metrics["iae"] / ref.metrics["iae"] - 1.0,
        "same_recruitment_instants": bool(np.array_equal(fast.trajectory.recruitment, ref.trajectory.recruitment)),
        "fast_substeps_per_step": substeps,
    }


SMOOTH_TASKS = (ArmTask(rise_deg=20.0), ArmTask(rise_deg=45.0))


def smooth_reference(params, task: ArmTask, controller, cached: dict) -> tuple[dict, bool]:
    """The reference path's closed-loop run of one smooth case, from the cache when plant, task and design match."""
    h = hashlib.sha256(L.pack_params(task.apply(params)).tobytes())
    h.update(repr((task, controller)).encode())
    key = f"smooth_{params.valve_type}_{task.rise_deg:.0f}_{h.hexdigest()[:16]}"
    if key in cached:
        return cached[key], False
    ref = simulate_arm(params, task, controller=controller, solver="reference")
    cached[key] = {"angles": ref.trajectory.angle, "recruitment": ref.trajectory.recruitment,
                   "iae": np.array(ref.metrics["iae"]), "wall_s": np.array(ref.wall_time_s)}
    return cached[key], True


def smooth_sections(version: str, methods: tuple[str, ...]) -> tuple[dict, list]:
    """Sections 1 and 2: every method on the smooth cases against the reference, the default's convergence."""
    info = VERSIONS[version]
    cached = _load_cache()
    rows: dict[str, list] = {m: [] for m in methods}
    new = False
    for valve in ("orv", "mvs"):
        params = preset(info.preset_name, valve_type=valve)
        for task in SMOOTH_TASKS:
            ref, computed = smooth_reference(params, task, info.controller, cached)
            new = new or computed
            for method in methods:
                fast, substeps = substeps_per_step(params, task, solver_of(method), info.controller)
                diff = np.degrees(np.abs(fast.trajectory.angle - ref["angles"]))
                rows[method].append({
                    "valve": valve, "rise_deg": task.rise_deg, "tip_mass_kg": task.tip_mass_kg,
                    "max_angle_diff_deg": float(diff.max()),
                    "iae_fast": fast.metrics["iae"], "iae_reference": float(ref["iae"]),
                    "iae_rel_diff": fast.metrics["iae"] / float(ref["iae"]) - 1.0,
                    "same_recruitment_instants": bool(np.array_equal(fast.trajectory.recruitment, ref["recruitment"])),
                    "fast_substeps_per_step": substeps, "reference_wall_s": float(ref["wall_s"])})
                r = rows[method][-1]
                print(f"smooth {method:12s} {valve} {task.rise_deg:.0f} deg: max angle diff {r['max_angle_diff_deg']:.4f} deg, "
                      f"IAE rel diff {r['iae_rel_diff']:+.2e}, {substeps:.1f} substeps/step", flush=True)
    if new:
        _save_cache({**_load_cache(), **{k: v for k, v in cached.items() if k.startswith("smooth_")}})
    base = SolverParams(method=info.solver_method)
    sensitivity = []
    for valve in ("orv", "mvs"):
        params = preset(info.preset_name, valve_type=valve)

        def iae(plant, solver=base):
            return simulate_arm(plant, controller=info.controller, solver_params=solver).metrics["iae"]

        nominal = iae(params)
        sensitivity.append({
            "valve": valve, "method": base.method, "iae": nominal,
            "halved_max_substep_rel": iae(params, replace(base, substeps=2 * base.substeps)) / nominal - 1.0,
            "halved_tolerance_rel": iae(params, replace(base, tolerance=base.tolerance / 2)) / nominal - 1.0,
            "halved_transition_pressure_rel": iae(preset(info.preset_name, valve_type=valve, **{
                "valve.transition_pressure_pa": params.valve.transition_pressure_pa / 2})) / nominal - 1.0,
        })
        r = sensitivity[-1]
        print(f"{valve}: halving substep {r['halved_max_substep_rel']:+.2e}, tolerance {r['halved_tolerance_rel']:+.2e}, "
              f"dp_tr {r['halved_transition_pressure_rel']:+.2e} (relative IAE change)", flush=True)
    return rows, sensitivity


def seed_range(text: str) -> list[int]:
    """``"1000-1031"`` -> [1000, ..., 1031]; ``"3"`` -> [3]."""
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--env-version", default=LATEST_VERSION, choices=sorted(VERSIONS),
                    help="the plant, baseline design and default solver of this env version")
    ap.add_argument("--tune-seeds", type=seed_range, default=seed_range(TUNE_SEEDS),
                    help=f"reset seeds the integrators were tuned on (default {TUNE_SEEDS})")
    ap.add_argument("--eval-seeds", type=seed_range, default=seed_range(EVAL_SEEDS),
                    help=f"reset seeds not used while tuning (default {EVAL_SEEDS})")
    ap.add_argument("--methods", default=",".join(METHODS_COMPARED),
                    help="fast-path methods to measure; METHOD@N: with N substeps per control period")
    ap.add_argument("--random-only", action="store_true", help="only section 3; keep sections 1-2 from the JSON")
    ap.add_argument("--reference-only", action="store_true", help="only fill the reference cache (section 3)")
    ap.add_argument("--cached-only", action="store_true",
                    help="section 3 on the episodes whose reference is cached; the others are listed, not computed")
    ap.add_argument("--workers", type=int, default=2, help="processes for the reference runs")
    ap.add_argument("--out", type=Path, default=None, help="default: results/agreement.json (latest version) "
                    "or results/agreement_<version>.json")
    args = ap.parse_args(argv)
    seed_sets = {"tune": args.tune_seeds, "eval": args.eval_seeds}
    if args.reference_only:
        episodes = [random_episode(v, s, version=args.env_version)
                    for seeds in seed_sets.values() for v in ("orv", "mvs") for s in seeds]
        reference_runs(episodes, args.workers)
        return
    out_path = args.out or OUT.with_name("agreement.json" if args.env_version == LATEST_VERSION
                                         else f"agreement_{args.env_version}.json")
    methods = tuple(dict.fromkeys(m.strip() for m in args.methods.split(",")))
    started = time.perf_counter()
    out = {"machine": machine_info(source=source_fingerprint()), "env_version": args.env_version,
           "methods": list(methods), "default_method": VERSIONS[args.env_version].solver_method}
    if args.random_only and out_path.exists():
        old = json.loads(out_path.read_text())
        out["smooth"], out["sensitivity"] = old["smooth"], old["sensitivity"]
    else:
        out["smooth"], out["sensitivity"] = smooth_sections(args.env_version, methods)
    out["random_actions"] = random_section(args.env_version, seed_sets, methods, args.workers, with_yardsticks="eval",
                                           cached_only=args.cached_only)
    out["load_average_end"] = load_average()
    out["wall_s"] = time.perf_counter() - started
    write_json(out_path, out)
    print(f"wrote {out_path}")


if __name__ == "__main__":
    main()
