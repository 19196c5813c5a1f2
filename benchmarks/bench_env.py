"""Step cost of the Gymnasium environments, next to Pendulum-v1 and next to the bare plant.

    python benchmarks/bench_env.py            # full settings (about a minute)
    python benchmarks/bench_env.py --quick    # fewer episodes and repetitions
    python benchmarks/bench_env.py --out benchmarks/results/bench_env.json

Sections

0. machine info and load average (a loaded 2-core box gives meaningless
   numbers: the load is stored with them and a warning printed if high);
1. warm-up: every configuration runs one untimed episode (numba compile or
   cache load, first figure of the env checker, ...);
2. env step cost: ``gym.make(id)`` with its default wrappers (PassiveEnvChecker,
   OrderEnforcing, TimeLimit) for ``orv_gym/ORVArm-v1`` and ``orv_gym/MVSArm-v1``
   in every action mode with pre-drawn uniform random actions, plus two smooth
   policies: zero actions in residual mode (the baseline controller running
   inside the env) and the baseline's own actions in direct mode (recorded
   with ``BaselinePolicy`` in an untimed pass, then replayed). Next to them,
   in the same process and interleaved with them, ``gym.make("Pendulum-v1")``
   with pre-drawn random actions, and the unwrapped env (no wrappers) in
   direct mode. Only ``step`` is timed: each episode is reset untimed, then
   its steps run inside one timed block; the reset cost is reported apart.
   Each configuration is measured ``repeats`` times over the same seeded
   episodes (so every repeat does the same work); the median is used;
3. bare plant cost: the valve commands each env episode applied
   (``info["valve_command_v"]``, one per control step) replayed through
   ``FastIntegrator.advance`` from the same initial state on the same plant,
   timed the same way. The replay must land on the env's final state (checked);
   env minus plant is the cost of everything else in ``env.step`` (wrappers,
   argument handling, baseline controller, observation, info dict);
4. verdicts against issue 28's targets: direct mode with uniform random
   actions at most 4x Pendulum-v1's step cost, with the baseline's smooth
   commands at most 1.5x, residual and threshold modes (uniform random
   actions) at most 2x (default wrappers, per env id; issue 12's were 6x and 2x). The env ids are the
   latest version's (``-v1``, default solver "exact_spool"); the two
   direct-mode configurations also run with the previous default
   ``solver_method="ros2"`` (the ``-v0`` solver; keys ``<valve>/<config>/ros2``,
   sections 2-4, interleaved with the rest).

Timed loops run with the garbage collector disabled.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import load_average, machine_info  # noqa: E402  (also puts this checkout first on sys.path)

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import gymnasium as gym  # noqa: E402

import orv_gym  # noqa: E402  (registers the envs)
from agents.baseline import BaselinePolicy  # noqa: E402
from orv_gym.envs.info import task_from_info  # noqa: E402
from orv_gym.integrate.fast import FastIntegrator  # noqa: E402
from orv_gym.model import layout as L  # noqa: E402
from orv_gym.params import SolverParams  # noqa: E402

# step cost / Pendulum-v1 step cost (issue 28; issue 12's were 6x and 2x for the two direct-mode ones)
TARGETS = {"direct_random": 4.0, "direct_baseline_actions": 1.5, "residual_random": 2.0, "threshold_random": 2.0}
ENV_IDS = orv_gym.ENV_IDS
PENDULUM = "Pendulum-v1"
DEFAULT_OUT = REPO / "benchmarks" / "results" / "bench_env.json"
# name -> (action_mode, policy); policy: random | zero | baseline
CONFIGS = {
    "direct_random": ("direct", "random"),
    "residual_random": ("residual", "random"),
    "threshold_random": ("threshold", "random"),
    "residual_zero_baseline": ("residual", "zero"),
    "direct_baseline_actions": ("direct", "baseline"),
}
# the configurations also measured with another fast-path loop (the env's solver_method): the -v0 solver
VARIANT_METHODS = ("ros2",)
VARIANT_CONFIGS = ("direct_random", "direct_baseline_actions")


# ---------------------------------------------------------------------------
# 0. machine info






# ---------------------------------------------------------------------------
# episodes: seeds and pre-drawn actions


class Workload:
    """One configuration's episodes: the env, seeds and per-episode action arrays (fixed across repeats)."""

    def __init__(self, env_id: str, make_kwargs: dict, policy: str, episodes: int, seed: int, unwrapped=False):
        self.env_id = env_id
        self.env = gym.make(env_id, **make_kwargs)
        self.target = self.env.unwrapped if unwrapped else self.env
        self.seeds = [seed + k for k in range(episodes)]
        limit = self.env.spec.max_episode_steps or 1000
        shape = self.env.action_space.shape
        rng = np.random.default_rng(seed)
        if policy == "random":
            self.actions = [rng.uniform(-1, 1, (limit,) + shape).astype(np.float32) for _ in self.seeds]
        elif policy == "zero":
            self.actions = [np.zeros((limit,) + shape, np.float32) for _ in self.seeds]
        elif policy == "baseline":
            self.actions = [self._record_baseline(s, limit) for s in self.seeds]
        else:
            raise ValueError(policy)

    def _record_baseline(self, seed: int, limit: int) -> np.ndarray:
        env = self.env
        policy = BaselinePolicy.from_env(env)
        obs, _ = env.reset(seed=seed)
        state, start = None, np.array([True])
        out = np.zeros((limit,) + env.action_space.shape, np.float32)
        for k in range(limit):
            action, state = policy.predict(obs, state, start)
            start = np.array([False])
            out[k] = action
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        return out

    def run(self) -> dict:
        """Every episode once: step time (timed block per episode), reset time, steps, terminations."""
        env = self.target
        step_s = reset_s = 0.0
        steps = terminated_episodes = 0
        gc.collect()
        gc.disable()
        try:
            for seed, actions in zip(self.seeds, self.actions):
                t0 = time.perf_counter()
                env.reset(seed=seed)
                t1 = time.perf_counter()
                n = 0
                for a in actions:
                    n += 1
                    _, _, terminated, truncated, _ = env.step(a)
                    if terminated or truncated:
                        break
                t2 = time.perf_counter()
                reset_s += t1 - t0
                step_s += t2 - t1
                steps += n
                terminated_episodes += bool(terminated)
        finally:
            gc.enable()
        return {"step_s": step_s, "reset_s": reset_s, "steps": steps, "episodes": len(self.seeds),
                "terminated_episodes": terminated_episodes}

    def record(self) -> list[dict]:
        """Untimed pass: per episode, the task, the applied valve commands and the env's final state."""
        env = self.env
        episodes = []
        for seed, actions in zip(self.seeds, self.actions):
            _, info = env.reset(seed=seed)
            base = env.unwrapped
            # the episode's own plant and initial state (the version's preset and rise placement, as drawn)
            packed, y0 = base._p_plant.copy(), base._y.copy()
            commands = []
            for a in actions:
                _, _, terminated, truncated, step_info = env.step(a)
                assert step_info["control_steps"] == 1
                commands.append(step_info["valve_command_v"])
                if terminated or truncated:
                    break
            episodes.append({
                "task": task_from_info(info), "packed": packed, "y0": y0,
                "commands": np.ascontiguousarray(commands, dtype=np.float64),
                "final_state": env.unwrapped._y.copy(),
                "terminated": bool(terminated),
            })
        return episodes


def summarize(runs: list[dict]) -> dict:
    per_step = [r["step_s"] / r["steps"] * 1e6 for r in runs]
    per_reset = [r["reset_s"] / r["episodes"] * 1e6 for r in runs]
    return {
        "repeats": len(runs),
        "us_per_step_median": statistics.median(per_step),
        "us_per_step_min": min(per_step),
        "us_per_step_all": [round(v, 3) for v in per_step],
        "steps_per_s_median": 1e6 / statistics.median(per_step),
        "steps_per_repeat": runs[0]["steps"],
        "reset_us_median": statistics.median(per_reset),
        "terminated_episodes": runs[0]["terminated_episodes"],
    }


# ---------------------------------------------------------------------------
# 3. bare plant replay


def plant_replay(valve: str, episodes: list[dict], repeats: int, method: str = SolverParams.method) -> dict:
    """FastIntegrator.advance over the recorded commands from the episode's own plant and initial state (its env's)."""
    sp = SolverParams(method=method)
    prepared = [(ep["packed"], ep["y0"], ep["commands"], ep["final_state"]) for ep in episodes]

    def once():
        total = steps = substeps = 0
        worst_diff = 0.0
        gc.collect()
        gc.disable()
        try:
            for packed, y0, commands, final in prepared:
                integ = FastIntegrator(packed, sp.substeps, sp.tolerance, method=sp.method)
                y, quad = y0.copy(), np.zeros(L.N_QUAD)
                advance = integ.advance
                dt = sp.control_dt_s
                t0 = time.perf_counter()
                for u in commands:
                    if advance(y, quad, u, dt) != 0:
                        break
                total += time.perf_counter() - t0
                steps += commands.shape[0]
                substeps += integ.substeps_taken
                worst_diff = max(worst_diff, float(np.max(np.abs(y - final))))
        finally:
            gc.enable()
        return total, steps, substeps, worst_diff

    results = [once() for _ in range(repeats)]
    per_step = [r[0] / r[1] * 1e6 for r in results]
    return {
        "repeats": repeats,
        "us_per_step_median": statistics.median(per_step),
        "us_per_step_min": min(per_step),
        "steps_per_repeat": results[0][1],
        "mean_substeps_per_step": results[0][2] / results[0][1],
        "replay_max_abs_state_diff": results[0][3],
    }


# ---------------------------------------------------------------------------
# main


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer episodes and repeats")
    ap.add_argument("--episodes", type=int, default=None, help="episodes per configuration and repeat")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    episodes = args.episodes or (2 if args.quick else 4)
    repeats = args.repeats or (3 if args.quick else 7)
    started = time.perf_counter()

    machine = machine_info()
    warnings_out = []
    load = machine["load_average_start"]
    if load and machine["nproc"] and load[0] > 0.5 * machine["nproc"]:
        msg = f"load average {load} on {machine['nproc']} cores: timings are not trustworthy"
        warnings_out.append(msg)
        print("WARNING:", msg, file=sys.stderr)
    print(f"machine: {machine['cpu']} ({machine['nproc']} cores), load {load}")

    # -- workloads (seeded; fixed across repeats) --------------------------------
    workloads: dict[str, Workload] = {}
    workloads["pendulum"] = Workload(PENDULUM, {}, "random", episodes * 2, seed=100)  # 200-step episodes
    for valve, env_id in ENV_IDS.items():
        for name, (mode, policy) in CONFIGS.items():
            workloads[f"{valve}/{name}"] = Workload(env_id, {"action_mode": mode}, policy, episodes, seed=200)
        workloads[f"{valve}/direct_random_unwrapped"] = Workload(
            env_id, {"action_mode": "direct"}, "random", episodes, seed=200, unwrapped=True
        )
        for method in VARIANT_METHODS:
            for name in VARIANT_CONFIGS:
                mode, policy = CONFIGS[name]
                workloads[f"{valve}/{name}/{method}"] = Workload(
                    env_id, {"action_mode": mode, "solver_method": method}, policy, episodes, seed=200
                )

    # -- 1. warm-up ---------------------------------------------------------------
    t0 = time.perf_counter()
    for w in workloads.values():
        w.run()
    warmup_s = time.perf_counter() - t0

    # -- 2. interleaved repeats -------------------------------------------------------
    runs: dict[str, list[dict]] = {key: [] for key in workloads}
    for _ in range(repeats):
        for key, w in workloads.items():
            runs[key].append(w.run())
    env_results = {key: summarize(rs) for key, rs in runs.items()}
    pend = env_results["pendulum"]["us_per_step_median"]
    for res in env_results.values():
        res["ratio_to_pendulum"] = res["us_per_step_median"] / pend

    # -- 3. bare plant ------------------------------------------------------------------
    plant_results: dict[str, dict] = {}
    replays = [(f"{valve}/{name}", valve, SolverParams.method) for valve in ENV_IDS for name in CONFIGS]
    replays += [(f"{valve}/{name}/{method}", valve, method)
                for valve in ENV_IDS for method in VARIANT_METHODS for name in VARIANT_CONFIGS]
    for key, valve, method in replays:
        rec = workloads[key].record()
        plant = plant_replay(valve, rec, repeats, method)
        env_us = env_results[key]["us_per_step_median"]
        plant["env_us_per_step_median"] = env_us
        plant["env_over_plant"] = env_us / plant["us_per_step_median"]
        plant["env_minus_plant_us"] = env_us - plant["us_per_step_median"]
        plant_results[key] = plant

    # -- 4. verdicts ----------------------------------------------------------------------
    verdicts, target_met = [], {}
    for valve, env_id in ENV_IDS.items():
        checks = [(f"{valve}/direct_random", "direct mode, random actions"),
                  (f"{valve}/direct_baseline_actions", "direct mode, baseline actions (smooth)"),
                  (f"{valve}/residual_random", "residual mode, random actions"),
                  (f"{valve}/threshold_random", "threshold mode, random actions")]
        checks += [(f"{valve}/{name}/{method}", f"{label}, solver_method={method}")
                   for method in VARIANT_METHODS
                   for name, label in (("direct_random", "direct mode, random actions"),
                                       ("direct_baseline_actions", "direct mode, baseline actions (smooth)"))]
        for key, label in checks:
            res = env_results[key]
            TARGET_RATIO = TARGETS[key.split("/")[1]]
            met = res["ratio_to_pendulum"] <= TARGET_RATIO
            target_met[key] = met
            verdicts.append(
                f"{env_id} {label}: {'MET' if met else 'NOT MET'} "
                f"({res['us_per_step_median']:.1f} us/step = {res['ratio_to_pendulum']:.1f}x Pendulum-v1's "
                f"{pend:.1f} us/step; target <= {TARGET_RATIO:g}x = {TARGET_RATIO * pend:.1f} us)"
            )

    # -- report -------------------------------------------------------------------------------
    print(f"\nstep cost (median of {repeats} repeats, {episodes} episodes each; default wrappers unless noted)")
    print(f"{'configuration':42s} {'us/step':>9s} {'min':>8s} {'x Pend':>7s} {'steps/s':>9s} {'reset us':>9s} {'term':>5s}")
    for key, res in env_results.items():
        print(f"{key:42s} {res['us_per_step_median']:9.1f} {res['us_per_step_min']:8.1f} "
              f"{res['ratio_to_pendulum']:7.2f} {res['steps_per_s_median']:9.0f} {res['reset_us_median']:9.0f} "
              f"{res['terminated_episodes']:5d}")
    print("\nenv step vs bare plant (FastIntegrator.advance replay of the same commands)")
    print(f"{'configuration':32s} {'env us':>8s} {'plant us':>9s} {'env/plant':>9s} {'overhead us':>11s} "
          f"{'substeps':>8s} {'replay diff':>11s}")
    for key, res in plant_results.items():
        print(f"{key:32s} {res['env_us_per_step_median']:8.1f} {res['us_per_step_median']:9.1f} "
              f"{res['env_over_plant']:9.2f} {res['env_minus_plant_us']:11.1f} {res['mean_substeps_per_step']:8.2f} "
              f"{res['replay_max_abs_state_diff']:11.2e}")
        if res["replay_max_abs_state_diff"] > 1e-9:
            msg = f"{key}: the plant replay does not reproduce the env's final state (diff {res['replay_max_abs_state_diff']:.3g})"
            warnings_out.append(msg)
            print("WARNING:", msg, file=sys.stderr)
    print()
    for v in verdicts:
        print(v)

    load_end = load_average()
    if load_end and machine["nproc"] and load_end[0] > 0.5 * machine["nproc"]:
        msg = f"load average at the end {load_end}: timings may be disturbed"
        warnings_out.append(msg)
        print("WARNING:", msg, file=sys.stderr)
    out = {
        "settings": {"episodes": episodes, "repeats": repeats, "quick": bool(args.quick),
                     "target": {k: f"<= {v:g}x Pendulum-v1 step" for k, v in TARGETS.items()},
                     "timed": "env.step only (reset untimed), pre-drawn actions, GC disabled"},
        "warnings": warnings_out,
        "machine": machine,
        "warmup_s": warmup_s,
        "pendulum_us_per_step_median": pend,
        "env": env_results,
        "plant": plant_results,
        "verdicts": verdicts,
        "target_met": target_met,
        "load_average_end": load_end,
        "wall_s": time.perf_counter() - started,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=args.out.name + ".", suffix=".tmp", dir=args.out.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(out, fh, indent=2, allow_nan=False)
            fh.write("\n")
        os.replace(tmp, args.out)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
