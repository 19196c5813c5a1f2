"""Fast path against the reference path, and the fast path's own convergence.

    python benchmarks/agreement.py                 # writes benchmarks/results/agreement.json
    python benchmarks/agreement.py --random-only   # only section 3 (random actions)

1. Smooth commands (the baseline controller in closed loop): for the
   reference case and the 45 deg / 2.2 kg case, both valves, the largest
   arm-angle difference over all control instants, the relative IAE
   difference, and the fast path's substeps per control step.
2. Convergence: the relative IAE change when the largest substep is halved,
   the tolerance is halved, or the orifice transition pressure is halved.
3. Random exploration: ``RANDOM_EPISODES`` episodes per valve of the env in
   direct mode (default kwargs, ``reset(seed=s)``) driven by uniform random
   actions drawn from ``default_rng(1000 + s)``. In direct mode the valve
   commands are the scaled actions (no feedback), so the commands do not
   depend on the integrator: they are replayed open loop from the episode's
   initial state on the episode's plant through the fast path
   (``FastIntegrator``, bit-identical to the env) and through the reference
   path (Radau, rtol 1e-9). Per episode: max |angle error| over the control
   instants, and the muscle-pressure errors (percentiles over all instants
   and muscles). Yardstick: the same commands on the plant with the valve
   flow (``valve.nominal_flow_m3_s``) or the bulk modulus
   (``muscle.bulk_modulus_pa``) changed by 1 %, both runs with the fast path
   at a tight setting (``YARDSTICK_SOLVER``; its own error against the
   reference is recorded next to it), i.e. what a 1 % model change does to
   the same numbers. The reference runs (about 1 min per episode) are cached
   in ``results/random_reference.npz``, keyed by a hash of the plant, the
   initial state and the commands, so later runs (other integrator settings)
   are cheap.

4. Integrator variants on the same random episodes (not the default), next
   to the default ("ros2") and measured in the same process: errors (episode
   max angle error, muscle-pressure error percentiles), substeps and replay
   wall time. ``method="known_spool"``: the spools integrated apart and fed
   to the rest's ROS2 step as a known input (``fast.advance_known_spool``);
   ``method="exact_spool"``: exact (closed-form) spools, substeps ending at
   port edges, step control on the arm and fluid volumes
   (``fast.advance_exact_spool``). The smooth-command cases of section 1 are
   also run with ``exact_spool`` (``agreement_variants``).

tests/test_solvers.py asserts the limits; this script records the measured values.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from _common import load_average, write_json  # noqa: E402  (also puts this checkout first on sys.path)

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))  # this checkout's orv_gym, not an installed one

from orv_gym import ENV_IDS  # noqa: E402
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
RANDOM_EPISODES = 8
YARDSTICK_SOLVER = SolverParams(substeps=16, tolerance=0.02)
YARDSTICK_FACTORS = {"valve_flow_1pct": ("valve.nominal_flow_m3_s", 1.01),
                     "bulk_modulus_1pct": ("muscle.bulk_modulus_pa", 1.01)}




DEFAULT_SOLVER = SolverParams()


def substeps_per_step(params, task, solver_params=DEFAULT_SOLVER):
    """Run the fast path once, counting substeps (through the integrator factory)."""
    made = {}
    original = S.make_integrator

    def counting(packed, solver, sp):
        made["integrator"] = FastIntegrator(packed, sp.substeps, sp.tolerance, method=sp.method)
        return made["integrator"]

    S.make_integrator = counting
    try:
        result = simulate_arm(params, task, solver_params=solver_params)
    finally:
        S.make_integrator = original
    return result, made["integrator"].substeps_taken / (len(result.trajectory.time) - 1)


# ---------------------------------------------------------------------------
# 3. random exploration


def random_episode(valve: str, seed: int, steps: int | None = None) -> dict:
    """The env's direct-mode episode under uniform random actions: plant, initial state, commands."""
    import gymnasium as gym

    import orv_gym  # noqa: F401

    env = gym.make(ENV_IDS[valve], action_mode="direct")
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


def reference_runs(episodes: list[dict], workers: int) -> dict[str, dict]:
    """Reference replays, from the cache where the key matches, else computed (and cached)."""
    cached: dict[str, dict] = {}
    if CACHE.exists():
        with np.load(CACHE) as z:
            for name in z.files:
                key, field = name.rsplit("__", 1)
                cached.setdefault(key, {})[field] = z[name]
    todo = [ep for ep in episodes if episode_key(ep) not in cached]
    if todo:
        print(f"reference: {len(todo)} episodes to compute ({workers} workers)")
        with ProcessPoolExecutor(workers) as pool:
            for key, out, wall in pool.map(_reference_job, todo):
                cached[key] = {"angles": out["angles"], "pressures": out["pressures"],
                               "status": np.array(out["status"]), "wall_s": np.array(wall)}
                print(f"  {key}: {wall:.0f} s")
        fd, tmp = tempfile.mkstemp(dir=CACHE.parent, suffix=".npz")
        os.close(fd)
        np.savez_compressed(tmp, **{f"{k}__{f}": v for k, d in cached.items() for f, v in d.items()})
        os.replace(tmp, CACHE)
    return {episode_key(ep): cached[episode_key(ep)] for ep in episodes}


def compare(a: dict, b: dict) -> dict:
    """Max angle error (deg) and muscle-pressure error percentiles (kPa) of a against b."""
    d_ang = np.degrees(np.abs(a["angles"] - b["angles"]))
    d_p = np.abs(a["pressures"] - b["pressures"]).ravel() / 1e3
    return {"max_angle_err_deg": float(np.nanmax(d_ang)), "final_angle_err_deg": float(d_ang[-1]),
            "pressure_err_kpa_p50": float(np.nanpercentile(d_p, 50)),
            "pressure_err_kpa_p90": float(np.nanpercentile(d_p, 90)),
            "pressure_err_kpa_p99": float(np.nanpercentile(d_p, 99)),
            "pressure_err_kpa_max": float(np.nanmax(d_p))}


def perturbed(packed_plant: np.ndarray, ep: dict, name: str, factor: float) -> tuple[np.ndarray, np.ndarray]:
    """The episode's plant with one parameter scaled (rebuilt from the preset and the task), and its initial state."""
    t = ep["task"]
    task = ArmTask(rise_deg=t["dtheta_deg"], tip_mass_kg=t["mass_kg"], period_s=t["period_s"], hold_s=t["hold_s"])
    plant = task.apply(preset("default", valve_type=ep["valve"]))
    assert np.array_equal(L.pack_params(plant), packed_plant), "episode plant is not the nominal task plant"
    group, field = name.split(".")
    changed = plant.with_overrides(**{name: getattr(getattr(plant, group), field) * factor}).validate()
    y0, _ = initial_state(changed, task.initial_angle_rad)
    return L.pack_params(changed), y0


def summary(values: list[float]) -> dict:
    return {"median": float(np.median(values)), "max": float(np.max(values)), "min": float(np.min(values))}


# name in the JSON -> FastIntegrator method
VARIANTS = {"default": "ros2", "known_spool": "known_spool", "exact_spool": "exact_spool"}


def variant_section(episodes: list[dict], refs: dict, solver: SolverParams = DEFAULT_SOLVER) -> dict:
    """The default fast path and its variants on the same episodes: errors, substeps, wall time."""
    out: dict = {}
    for name, method in VARIANTS.items():
        for valve in ENV_IDS:
            rows = []
            for ep in (e for e in episodes if e["valve"] == valve):
                warm = FastIntegrator(ep["packed"], solver.substeps, solver.tolerance, method=method)
                replay(ep["packed"], ep["y0"], ep["commands"][:2], warm)
                integ = FastIntegrator(ep["packed"], solver.substeps, solver.tolerance, method=method)
                t0 = time.perf_counter()
                res = replay(ep["packed"], ep["y0"], ep["commands"], integ)
                wall = time.perf_counter() - t0
                c = compare(res, refs[episode_key(ep)])
                rows.append({"seed": ep["seed"], "max_angle_err_deg": c["max_angle_err_deg"],
                             "pressure_err_kpa_p50": c["pressure_err_kpa_p50"],
                             "pressure_err_kpa_p99": c["pressure_err_kpa_p99"],
                             "substeps_per_step": integ.substeps_taken / len(ep["commands"]),
                             "replay_us_per_step": wall / len(ep["commands"]) * 1e6})
            out[f"{name}/{valve}"] = {
                "method": method,
                "episodes": rows,
                "max_angle_err_deg": summary([r["max_angle_err_deg"] for r in rows]),
                "pressure_err_kpa_p50": summary([r["pressure_err_kpa_p50"] for r in rows]),
                "pressure_err_kpa_p99": summary([r["pressure_err_kpa_p99"] for r in rows]),
                "substeps_per_step_mean": float(np.mean([r["substeps_per_step"] for r in rows])),
                "replay_us_per_step_median": float(np.median([r["replay_us_per_step"] for r in rows])),
            }
            o = out[f"{name}/{valve}"]
            print(f"variant {name:12s} {valve}: episode max angle error median {o['max_angle_err_deg']['median']:.4f} "
                  f"max {o['max_angle_err_deg']['max']:.4f} deg, pressure error p99 median "
                  f"{o['pressure_err_kpa_p99']['median']:.1f} kPa, {o['substeps_per_step_mean']:.0f} substeps/step, "
                  f"{o['replay_us_per_step_median']:.0f} us/step (replay)")
    for name in VARIANTS:
        if name == "default":
            continue
        for valve in ENV_IDS:
            out[f"{name}_over_default_wall/{valve}"] = (out[f"{name}/{valve}"]["replay_us_per_step_median"]
                                                        / out[f"default/{valve}"]["replay_us_per_step_median"])
    return out


def random_section(episodes_per_valve: int, workers: int, solver: SolverParams = DEFAULT_SOLVER) -> dict:
    episodes = [random_episode(v, s) for v in ENV_IDS for s in range(episodes_per_valve)]
    refs = reference_runs(episodes, workers)
    rows = []
    for ep in episodes:
        ref = refs[episode_key(ep)]
        fast_int = FastIntegrator(ep["packed"], solver.substeps, solver.tolerance)
        fast = replay(ep["packed"], ep["y0"], ep["commands"], fast_int)
        if solver == SolverParams():
            assert np.array_equal(fast["angles"], ep["env_angles"]), "replay is not the env's trajectory"
        row = {"valve": ep["valve"], "seed": ep["seed"], "task": ep["task"], "steps": len(ep["commands"]),
               "terminated": ep["terminated"], "fast_substeps_per_step": fast_int.substeps_taken / len(ep["commands"]),
               "reference_wall_s": float(ref["wall_s"]), **compare(fast, ref)}
        tight = lambda packed: FastIntegrator(packed, YARDSTICK_SOLVER.substeps, YARDSTICK_SOLVER.tolerance)  # noqa: E731
        nominal = replay(ep["packed"], ep["y0"], ep["commands"], tight(ep["packed"]))
        row["yardstick_solver_vs_reference"] = compare(nominal, ref)
        for label, (name, factor) in YARDSTICK_FACTORS.items():
            pp, y0p = perturbed(ep["packed"], ep, name, factor)
            row[label] = compare(replay(pp, y0p, ep["commands"], tight(pp)), nominal)
        rows.append(row)
        print(f"{ep['valve']} seed {ep['seed']}: max angle err {row['max_angle_err_deg']:.4f} deg, pressure err p50/p99 "
              f"{row['pressure_err_kpa_p50']:.2f}/{row['pressure_err_kpa_p99']:.1f} kPa, "
              f"{row['fast_substeps_per_step']:.0f} substeps/step; 1% flow: {row['valve_flow_1pct']['max_angle_err_deg']:.3f} deg, "
              f"1% bulk: {row['bulk_modulus_1pct']['max_angle_err_deg']:.3f} deg")
    out = {"episodes_per_valve": episodes_per_valve, "solver": vars(solver) if hasattr(solver, "__dict__") else str(solver),
           "yardstick_solver": {"substeps": YARDSTICK_SOLVER.substeps, "tolerance": YARDSTICK_SOLVER.tolerance},
           "episodes": rows, "summary": {}}
    for valve in ENV_IDS:
        rs = [r for r in rows if r["valve"] == valve]
        out["summary"][valve] = {
            "max_angle_err_deg": summary([r["max_angle_err_deg"] for r in rs]),
            "pressure_err_kpa_p50": summary([r["pressure_err_kpa_p50"] for r in rs]),
            "pressure_err_kpa_p99": summary([r["pressure_err_kpa_p99"] for r in rs]),
            "fast_substeps_per_step": summary([r["fast_substeps_per_step"] for r in rs]),
            "yardstick_solver_max_angle_err_deg": summary([r["yardstick_solver_vs_reference"]["max_angle_err_deg"] for r in rs]),
            **{f"{label}_max_angle_err_deg": summary([r[label]["max_angle_err_deg"] for r in rs])
               for label in YARDSTICK_FACTORS},
            **{f"{label}_pressure_err_kpa_p50": summary([r[label]["pressure_err_kpa_p50"] for r in rs])
               for label in YARDSTICK_FACTORS},
            **{f"{label}_pressure_err_kpa_p99": summary([r[label]["pressure_err_kpa_p99"] for r in rs])
               for label in YARDSTICK_FACTORS},
        }
        s = out["summary"][valve]
        s["pressure_err_kpa_max"] = summary([r["pressure_err_kpa_max"] for r in rs])
        print(f"{valve}: episode max angle error median {s['max_angle_err_deg']['median']:.3f} deg, "
              f"max {s['max_angle_err_deg']['max']:.3f} deg; yardstick 1% flow median "
              f"{s['valve_flow_1pct_max_angle_err_deg']['median']:.3f}, 1% bulk median "
              f"{s['bulk_modulus_1pct_max_angle_err_deg']['median']:.3f} deg")
    out["variants"] = variant_section(episodes, refs, solver)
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


# the smooth-command cases run with the variants too (against the same reference runs)
SMOOTH_VARIANTS = ("exact_spool",)


def smooth_sections() -> tuple[list, list, dict]:
    rows = []
    variant_rows: dict[str, list] = {m: [] for m in SMOOTH_VARIANTS}
    for valve in ("orv", "mvs"):
        params = preset("default", valve_type=valve)
        for task in (ArmTask(rise_deg=20.0), ArmTask(rise_deg=45.0)):
            fast, substeps = substeps_per_step(params, task)
            ref = simulate_arm(params, task, solver="reference")
            for method in SMOOTH_VARIANTS:
                var, var_substeps = substeps_per_step(params, task, SolverParams(method=method))
                variant_rows[method].append(smooth_row(valve, task, var, ref, var_substeps))
                v = variant_rows[method][-1]
                print(f"  variant {method} {valve} {task.rise_deg:.0f} deg: max angle diff {v['max_angle_diff_deg']:.4f} "
                      f"deg, IAE rel diff {v['iae_rel_diff']:+.2e}, {var_substeps:.1f} substeps/step")
            rows.append({**smooth_row(valve, task, fast, ref, substeps), "reference_wall_s": ref.wall_time_s})
            print(f"{valve} {task.rise_deg:.0f} deg: max angle diff {rows[-1]['max_angle_diff_deg']:.4f} deg, "
                  f"IAE rel diff {rows[-1]['iae_rel_diff']:+.2e}, {substeps:.1f} substeps/step")
    base = SolverParams()
    sensitivity = []
    for valve in ("orv", "mvs"):
        params = preset("default", valve_type=valve)
        iae = simulate_arm(params).metrics["iae"]
        half_h = simulate_arm(params, solver_params=SolverParams(substeps=2 * base.substeps)).metrics["iae"]
        half_tol = simulate_arm(params, solver_params=SolverParams(tolerance=base.tolerance / 2)).metrics["iae"]
        half_dp = simulate_arm(preset("default", valve_type=valve, **{
            "valve.transition_pressure_pa": params.valve.transition_pressure_pa / 2})).metrics["iae"]
        sensitivity.append({
            "valve": valve, "iae": iae,
            "halved_max_substep_rel": half_h / iae - 1.0,
            "halved_tolerance_rel": half_tol / iae - 1.0,
            "halved_transition_pressure_rel": half_dp / iae - 1.0,
        })
        print(f"{valve}: halving substep {sensitivity[-1]['halved_max_substep_rel']:+.2e}, "
              f"tolerance {sensitivity[-1]['halved_tolerance_rel']:+.2e}, "
              f"dp_tr {sensitivity[-1]['halved_transition_pressure_rel']:+.2e} (relative IAE change)")
    return rows, sensitivity, variant_rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--random-only", action="store_true", help="only section 3; keep sections 1-2 from the JSON")
    ap.add_argument("--episodes", type=int, default=RANDOM_EPISODES)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    started = time.perf_counter()
    base = SolverParams()
    out = {"solver_params": vars(base) if hasattr(base, "__dict__") else str(base),
           "load_average_start": load_average()}
    if args.random_only and OUT.exists():
        old = json.loads(OUT.read_text())
        out["agreement"], out["sensitivity"] = old["agreement"], old["sensitivity"]
        out["agreement_variants"] = old.get("agreement_variants", {})
    else:
        out["agreement"], out["sensitivity"], out["agreement_variants"] = smooth_sections()
    out["random_actions"] = random_section(args.episodes, args.workers)
    out["load_average_end"] = load_average()
    out["wall_s"] = time.perf_counter() - started
    write_json(OUT, out)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
