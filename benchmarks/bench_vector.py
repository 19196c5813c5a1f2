"""Throughput of the batched vector env (env-steps/s) and of SB3 training on it.

(Over 600 lines on purpose: one script, read top to bottom, so that every
number of bench_vector.json comes from one run of one file.)

Read top to bottom; every number in the output JSON is produced by one of the
numbered sections below.

    python benchmarks/bench_vector.py            # full settings (roughly 10-15 minutes)
    python benchmarks/bench_vector.py --quick    # small n, to check the script
    python benchmarks/bench_vector.py --out benchmarks/results/bench_vector.json
    python benchmarks/bench_vector.py --sections env   # rerun one section, keep the others from the file

Sections

0. machine info and load average (timings on a loaded 2-core box mean little;
   the load is stored with the numbers, before every section, and a warning
   is printed if it is high);
T. parallel threshold: the batched env with the serial kernel
   (``parallel=False``) and with the parallel one (``parallel=True``), same
   seeds and actions, for N in ``THRESHOLD_NS``, both cases below,
   interleaved repeats; the smallest N from which the parallel kernel wins
   at every larger measured N is recorded (``crossover``) next to the
   ``PARALLEL_MIN_ENVS`` in the code, and both kernels must end on the same
   observations;
1. warm-up: every workload of section 2 runs ``warmup_vector_steps`` steps
   untimed (numba compile or cache load, the env checker's first call, ...);
2. env-steps per second, N = ``NS`` sub-envs, for
     - ``gym.make_vec("orv_gym/ORVArm-v1", num_envs=N)``: the batched env
       (default ``parallel=None``: serial below ``PARALLEL_MIN_ENVS``, else
       the kernel it measures faster),
     - ``gym.make_vec(..., vectorization_mode="sync")``: gymnasium's
       SyncVectorEnv over N single envs (each with the default wrappers
       TimeLimit, OrderEnforcing, PassiveEnvChecker),
     - ``gym.make_vec("Pendulum-v1", num_envs=N, vectorization_mode="sync")``,
   our envs in two cases (``CASES``):
     a. ``action_mode="residual"`` with zero actions: the baseline controller
        runs inside the env and the plant moves smoothly; what residual RL
        training sees;
     b. ``action_mode="direct"`` with uniform random actions: the valves bang
        every 1 ms control step, the hardest case for the stiff solver;
   Pendulum-v1 always with uniform random actions. Actions are pre-drawn.
   Each measurement: ``reset(seed)`` (untimed), then ``T_N`` vector steps in
   one timed block with the garbage collector disabled; T_N is at least
   ``min_vector_steps`` and at least ``env_steps / N`` (both per case, see
   ``SETTINGS``). env-steps = N x vector steps (Gymnasium's NEXT_STEP
   autoreset: the step after an episode's end is a reset step, for all three
   kinds alike). The workloads are measured ``repeats`` times, interleaved;
   the median is used. The batched env and SyncVectorEnv over the single env
   are driven with the same seeds and the same actions, so they must end on
   the same observations: checked after the repeats;
   then one extra, separate pass of the batched env with the serial compiled
   kernel wrapped in a timer: the compiled work per env-step (action
   scaling, baseline controller, plant integration, observation) and the
   Python side; from them two ceilings against SyncVectorEnv over our env:
   zero Python overhead with the compiled work spread over all cores, and
   free physics in both (Python sides only);
3. SB3 training throughput (timesteps/s of ``model.learn`` only; env and
   model construction excluded) for SAC and PPO on our env with
   ``VecMonitor(BatchedVecEnv(...))`` and with ``DummyVecEnv`` (SB3's
   ``make_vec_env``, each env in a Monitor), env kwargs ``SB3_ENV_KWARGS``
   (the shipped training defaults: residual mode, 5 ms agent period), and
   the same algorithms on Pendulum-v1 in ``DummyVecEnv``; net_arch
   ``NET_ARCH``, ``torch.set_num_threads(1)``; n_envs 2 for both algorithms
   and 8 for PPO. Before ``learn`` every vec env does one untimed reset and
   step and is re-seeded. A callback records the time spent collecting
   rollouts apart from the rest (gradient updates). Repeated
   ``sb3_repeats`` times, interleaved; the median is used;
4. verdicts against issue 28's targets at N = 64 (``TARGETS``): residual
   mode with zero action >= 1.5x SyncVectorEnv over Pendulum-v1, random
   direct actions >= 4x SyncVectorEnv over our env (stated for an idle
   2-core machine; the load is recorded; issue 12's were 1.2x and 2.5x).
"""

from __future__ import annotations

import argparse
import gc
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import _common as common  # noqa: E402
import gymnasium as gym  # noqa: E402
import numba  # noqa: E402
from _common import load_average, source_fingerprint, write_json  # noqa: E402

import orv_gym  # noqa: E402,F401  (registers the ids)
import orv_gym.envs.kernel as K  # noqa: E402
import orv_gym.envs.vector as V  # noqa: E402

ENV_ID = orv_gym.ENV_IDS["orv"]
PENDULUM = "Pendulum-v1"
NS = (1, 16, 64, 256)
# case -> (action_mode, actions)
CASES = {
    "residual_zero": ("residual", "zero"),
    "direct_random": ("direct", "random"),
}
TARGET_N = 64
# issue 28: (case, what the batched env is compared with) -> the least ratio (issue 12's: 1.2 and 2.5)
TARGETS = {("residual_zero", "sync_pendulum"): 1.5, ("direct_random", "sync_ours"): 4.0}
THRESHOLD_NS = (1, 2, 4, 8, 16, 32, 64)  # parallel-threshold section: serial vs parallel kernel
SEED = 0

SB3_ENV_KWARGS = {"action_mode": "residual", "agent_dt": 0.005}
NET_ARCH = [64, 64]
SB3_CONFIGS = (  # (algorithm, n_envs)
    ("SAC", 2),
    ("PPO", 2),
    ("PPO", 8),
)
SB3_VEC = ("batched", "dummy", "pendulum")  # ours batched, ours in DummyVecEnv, Pendulum-v1 in DummyVecEnv

# per measurement: T_N = max(min_vector_steps, env_steps / N) vector steps, per case (Pendulum-v1 as
# residual_zero). direct_random costs ~10x more per step (the physics dominates, resets do not matter),
# so it gets a quarter of the budget and no autoreset inside the block at large N.
SETTINGS = {
    "full": {"env_steps": {"residual_zero": 64_000, "direct_random": 16_000},
             "min_vector_steps": {"residual_zero": 1000, "direct_random": 250},
             "warmup_vector_steps": 20, "repeats": 3, "threshold_vector_steps": 200,
             "sac_timesteps": 3000, "ppo_timesteps": 4096, "sb3_repeats": 3},
    "quick": {"env_steps": {"residual_zero": 2000, "direct_random": 500},
              "min_vector_steps": {"residual_zero": 50, "direct_random": 20},
              "warmup_vector_steps": 5, "repeats": 2, "threshold_vector_steps": 20,
              "sac_timesteps": 800, "ppo_timesteps": 1024, "sb3_repeats": 1},
}
SAC_LEARNING_STARTS = 500
SAC_BUFFER_SIZE = 100_000
PPO_N_STEPS = 256
DEFAULT_OUT = REPO / "benchmarks" / "results" / "bench_vector.json"


# ---------------------------------------------------------------------------
# 0. machine info


def machine_info() -> dict:
    import stable_baselines3
    import torch

    return common.machine_info(numpy=np.__version__, numba=numba.__version__, gymnasium=gym.__version__,
                               stable_baselines3=stable_baselines3.__version__, torch=torch.__version__,
                               source=source_fingerprint())


# ---------------------------------------------------------------------------
# 2. env-steps per second: the workloads


def vector_steps_for(n: int, case: str, settings: dict) -> int:
    case = case or "residual_zero"  # Pendulum-v1
    return max(settings["min_vector_steps"][case], math.ceil(settings["env_steps"][case] / n))


class Workload:
    """One vector env, its seed and its pre-drawn actions (fixed across repeats, so every repeat does the same work)."""

    def __init__(self, kind: str, case: str, n: int, steps: int, parallel: bool | None = None) -> None:
        self.kind, self.case, self.n, self.steps = kind, case, n, steps
        self.key = f"{case}/{kind}/N={n}" if kind != "pendulum" else f"pendulum/N={n}"
        if kind == "pendulum":
            self.env = gym.make_vec(PENDULUM, num_envs=n, vectorization_mode="sync")
            policy = "random"
        else:
            mode, policy = CASES[case]
            if kind == "batched":
                self.env = gym.make_vec(ENV_ID, num_envs=n, action_mode=mode, parallel=parallel)
                if not isinstance(self.env, V.MuscleArmVectorEnv):
                    raise RuntimeError(f"{ENV_ID} did not give the batched env (got {type(self.env).__name__})")
            elif kind == "sync":
                self.env = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="sync", action_mode=mode)
            else:
                raise ValueError(kind)
        self.env_class = type(self.env).__name__
        self.seed = SEED
        space = self.env.single_action_space
        shape = (steps, n) + space.shape
        # the same actions for the batched and the Sync env of one (case, N): same seed, same draw
        rng = np.random.default_rng([SEED, n, 0 if policy == "zero" else 1])
        if policy == "zero":
            self.actions = np.zeros(shape, dtype=space.dtype)
        else:
            self.actions = rng.uniform(space.low, space.high, shape).astype(space.dtype)
        self.last_obs: np.ndarray | None = None

    def run(self, steps: int | None = None) -> dict:
        """reset(seed) untimed, then the vector steps (all, or the first ``steps``) in one timed block (GC off)."""
        env = self.env
        actions = self.actions if steps is None else self.actions[:steps]
        env.reset(seed=self.seed)
        ends = []
        record = ends.append
        gc.collect()
        gc.disable()
        try:
            t0 = time.perf_counter()
            for a in actions:
                obs, _, terminated, truncated, _ = env.step(a)
                record((terminated, truncated))
            wall = time.perf_counter() - t0
        finally:
            gc.enable()
        self.last_obs = obs
        term = sum(int(np.count_nonzero(t)) for t, _ in ends)
        trunc = sum(int(np.count_nonzero(tr & ~t)) for t, tr in ends)
        env_steps = len(actions) * self.n
        return {"wall_s": wall, "vector_steps": len(actions), "env_steps": env_steps,
                "env_steps_per_s": env_steps / wall, "us_per_env_step": wall / env_steps * 1e6,
                "episodes_terminated": term, "episodes_truncated": trunc}


def summarize(runs: list[dict]) -> dict:
    rates = [r["env_steps_per_s"] for r in runs]
    med = statistics.median(rates)
    return {
        "repeats": len(runs),
        "env_steps_per_s_median": med,
        "env_steps_per_s_max": max(rates),
        "env_steps_per_s_min": min(rates),
        "env_steps_per_s_all": [round(v, 1) for v in rates],
        "us_per_env_step_median": 1e6 / med,
        "vector_steps": runs[0]["vector_steps"],
        "env_steps": runs[0]["env_steps"],
        "episodes_terminated": runs[0]["episodes_terminated"],
        "episodes_truncated": runs[0]["episodes_truncated"],
        # NEXT_STEP autoreset: one reset step per ended episode (those inside the block)
        "reset_steps_approx": runs[0]["episodes_terminated"] + runs[0]["episodes_truncated"],
    }


def kernel_share(w: Workload) -> dict:
    """Separate pass of a batched workload with step_batch wrapped in a timer (not used for the rates).

    The pass uses the serial kernel, so that ``kernel_us_per_env_step`` is the compiled work per env-step
    (one core), whichever kernel the env would choose.
    """
    original = V.step_batch
    requested = w.env.parallel
    w.env.parallel = False
    spent = [0.0, 0]

    def timed_step_batch(*args, **kwargs):
        t0 = time.perf_counter()
        original(*args, **kwargs)  # the serial kernel: the env's parallel is False in this pass
        spent[0] += time.perf_counter() - t0
        spent[1] += 1

    V.step_batch = timed_step_batch  # MuscleArmVectorEnv.step looks the name up at call time
    try:
        r = w.run()
    finally:
        V.step_batch = original
        w.env.parallel = requested
    if spent[1] != w.steps:
        raise RuntimeError(f"{w.key}: timer saw {spent[1]} step_batch calls for {w.steps} steps")
    return {
        "wall_s": r["wall_s"],
        "kernel_s": spent[0],
        "kernel_fraction": spent[0] / r["wall_s"],
        "kernel_us_per_env_step": spent[0] / r["env_steps"] * 1e6,
        "other_us_per_env_step": (r["wall_s"] - spent[0]) / r["env_steps"] * 1e6,
        # with zero Python overhead the batched env could not beat this
        "kernel_only_env_steps_per_s": r["env_steps"] / spent[0],
    }


def env_section(settings: dict) -> dict:
    workloads: list[Workload] = []
    print("   building the vector envs ...", flush=True)
    t0 = time.perf_counter()
    for n in NS:
        for case in CASES:
            steps = vector_steps_for(n, case, settings)
            workloads.append(Workload("batched", case, n, steps))
            workloads.append(Workload("sync", case, n, steps))
        workloads.append(Workload("pendulum", "", n, vector_steps_for(n, "", settings)))
    build_s = time.perf_counter() - t0
    by_key = {w.key: w for w in workloads}

    # -- 1. warm-up ------------------------------------------------------------------------
    print(f"1. warm-up (every workload, {settings['warmup_vector_steps']} vector steps, untimed) ...", flush=True)
    t0 = time.perf_counter()
    for w in workloads:
        w.run(settings["warmup_vector_steps"])
    warmup_s = time.perf_counter() - t0

    # -- 2. interleaved repeats ---------------------------------------------------------
    runs: dict[str, list[dict]] = {w.key: [] for w in workloads}
    for rep in range(settings["repeats"]):
        print(f"2. env-steps/s, repeat {rep + 1}/{settings['repeats']} (load {load_average()}) ...", flush=True)
        for w in workloads:
            runs[w.key].append(w.run())
    # the batched env must reproduce SyncVectorEnv (same seeds, same actions, autoresets included)
    same = {}
    for n in NS:
        for case in CASES:
            b, s = by_key[f"{case}/batched/N={n}"], by_key[f"{case}/sync/N={n}"]
            same[f"{case}/N={n}"] = bool(np.array_equal(b.last_obs, s.last_obs))
    results = {}
    for w in workloads:
        results[w.key] = {"kind": w.kind, "case": w.case or None, "num_envs": w.n, "env_class": w.env_class,
                          **summarize(runs[w.key])}
    print("2. compiled-kernel share of the batched env (separate pass) ...", flush=True)
    for w in workloads:
        if w.kind == "batched":
            results[w.key]["uses_parallel_after_repeats"] = bool(w.env.uses_parallel)
            results[w.key]["kernel"] = kernel_share(w)

    table = []
    for case in CASES:
        for n in NS:
            b = results[f"{case}/batched/N={n}"]
            s = results[f"{case}/sync/N={n}"]
            p = results[f"pendulum/N={n}"]
            table.append({
                "case": case, "num_envs": n,
                "batched_env_steps_per_s": b["env_steps_per_s_median"],
                "sync_ours_env_steps_per_s": s["env_steps_per_s_median"],
                "sync_pendulum_env_steps_per_s": p["env_steps_per_s_median"],
                "batched_over_sync_ours": b["env_steps_per_s_median"] / s["env_steps_per_s_median"],
                "batched_over_sync_pendulum": b["env_steps_per_s_median"] / p["env_steps_per_s_median"],
                "batched_kernel_us_per_env_step": b["kernel"]["kernel_us_per_env_step"],
                "batched_other_us_per_env_step": b["kernel"]["other_us_per_env_step"],
                "batched_kernel_fraction": b["kernel"]["kernel_fraction"],
                "kernel_only_over_sync_pendulum":
                    b["kernel"]["kernel_only_env_steps_per_s"] / p["env_steps_per_s_median"],
                "batched_parallel_kernel": b["uses_parallel_after_repeats"],
                # ceilings vs SyncVectorEnv over our env: the batched env with zero Python overhead and the
                # serial kernel's work spread perfectly over the cores; and with free physics in both
                # (SyncVectorEnv's step minus the same compiled work, over the batched env's Python side)
                "ceiling_vs_sync_ours_free_python": (1e6 / s["env_steps_per_s_median"])
                    / (b["kernel"]["kernel_us_per_env_step"] / max(1, K.THREADS)),
                "ceiling_vs_sync_ours_free_physics": max(
                    1e6 / s["env_steps_per_s_median"] - b["kernel"]["kernel_us_per_env_step"], 0.0)
                    / b["kernel"]["other_us_per_env_step"],
            })
    return {"build_s": build_s, "warmup_s": warmup_s, "batched_equals_sync_final_obs": same, "workloads": results, "table": table}


def threshold_section(settings: dict) -> dict:
    """Serial vs parallel kernel (the same batched env otherwise), per N and case: where parallel pays."""
    rows = []
    steps = settings["threshold_vector_steps"]
    for case in CASES:
        for n in THRESHOLD_NS:
            ws = {par: Workload("batched", case, n, steps, parallel=par) for par in (False, True)}
            for w in ws.values():
                w.run(settings["warmup_vector_steps"])
            rates = {False: [], True: []}
            for _ in range(settings["repeats"]):
                for par, w in ws.items():
                    rates[par].append(w.run()["env_steps_per_s"])
            same = bool(np.array_equal(ws[False].last_obs, ws[True].last_obs))
            serial, parallel = statistics.median(rates[False]), statistics.median(rates[True])
            rows.append({"case": case, "num_envs": n, "serial_env_steps_per_s": serial,
                         "parallel_env_steps_per_s": parallel, "parallel_over_serial": parallel / serial,
                         "same_final_obs": same})
            print(f"   threshold {case} N={n}: serial {serial:,.0f}, parallel {parallel:,.0f} env-steps/s "
                  f"({parallel / serial:.2f}x), same obs {same} (load {load_average()})", flush=True)
    crossover = {}
    for case in CASES:
        wins = [r["num_envs"] for r in rows if r["case"] == case and r["parallel_over_serial"] > 1.0]
        # the smallest N from which parallel wins at every measured larger N
        ns = [r["num_envs"] for r in rows if r["case"] == case]
        first = next((n for n in ns if all(m in wins for m in ns if m >= n)), None)
        crossover[case] = first
    return {"rows": rows, "crossover": crossover, "parallel_min_envs_in_code": V.PARALLEL_MIN_ENVS,
            # the parallel kernel: the serial one on a block of rows per thread (envs/kernel.py THREADS)
            "batch_threads": K.THREADS}


# ---------------------------------------------------------------------------
# 3. SB3 training throughput


def make_sb3_env(vec: str, n_envs: int):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecMonitor

    from orv_gym.envs.sb3 import BatchedVecEnv

    if vec == "batched":
        env = VecMonitor(BatchedVecEnv(ENV_ID, n_envs, dict(SB3_ENV_KWARGS)))
        env.seed(SEED)
        return env
    if vec == "subproc":
        return make_vec_env(ENV_ID, n_envs=n_envs, seed=SEED, vec_env_cls=SubprocVecEnv,
                            env_kwargs=dict(SB3_ENV_KWARGS))
    if vec == "dummy":
        return make_vec_env(ENV_ID, n_envs=n_envs, seed=SEED, env_kwargs=dict(SB3_ENV_KWARGS))
    if vec == "pendulum":
        return make_vec_env(PENDULUM, n_envs=n_envs, seed=SEED)
    raise ValueError(vec)


def make_sb3_model(algo: str, env):
    from stable_baselines3 import PPO, SAC

    common = {"policy_kwargs": {"net_arch": list(NET_ARCH)}, "seed": SEED, "device": "cpu", "verbose": 0}
    if algo == "SAC":
        return SAC("MlpPolicy", env, learning_starts=SAC_LEARNING_STARTS, buffer_size=SAC_BUFFER_SIZE, **common)
    if algo == "PPO":
        return PPO("MlpPolicy", env, n_steps=PPO_N_STEPS, **common)
    raise ValueError(algo)


def rollout_timer():
    from stable_baselines3.common.callbacks import BaseCallback

    class RolloutTimer(BaseCallback):
        """Wall time inside collect_rollouts (from on_rollout_start to on_rollout_end)."""

        def __init__(self) -> None:
            super().__init__()
            self.rollout_s = 0.0
            self.rollouts = 0
            self._t0 = 0.0

        def _on_rollout_start(self) -> None:
            self._t0 = time.perf_counter()

        def _on_rollout_end(self) -> None:
            self.rollout_s += time.perf_counter() - self._t0
            self.rollouts += 1

        def _on_step(self) -> bool:
            return True

    return RolloutTimer()


def sb3_run(algo: str, vec: str, n_envs: int, timesteps: int) -> dict:
    t0 = time.perf_counter()
    env = make_sb3_env(vec, n_envs)
    # untimed warm-up: one reset and one step, so every SubprocVecEnv worker has loaded numba's cache
    # (~0.2-0.3 s per fresh process) before learn(); then re-seed so learn()'s reset uses the seeds
    env.reset()
    env.step(np.zeros((n_envs,) + env.action_space.shape, dtype=env.action_space.dtype))
    env.seed(SEED)
    model = make_sb3_model(algo, env)
    build_s = time.perf_counter() - t0
    timer = rollout_timer()
    try:
        t0 = time.perf_counter()
        model.learn(total_timesteps=timesteps, callback=timer, progress_bar=False)
        wall = time.perf_counter() - t0
    finally:
        env.close()
    done = int(model.num_timesteps)  # PPO finishes its last rollout: may exceed `timesteps`
    return {"build_s": build_s, "learn_wall_s": wall, "timesteps": done,
            "timesteps_per_s": done / wall, "rollout_s": timer.rollout_s, "rollouts": timer.rollouts,
            "rest_s": wall - timer.rollout_s, "rollout_fraction": timer.rollout_s / wall}


def sb3_section(settings: dict) -> dict:
    import stable_baselines3
    import torch

    torch.set_num_threads(1)
    timesteps = {"SAC": settings["sac_timesteps"], "PPO": settings["ppo_timesteps"]}
    keys = [(algo, vec, n) for algo, n in SB3_CONFIGS for vec in SB3_VEC]
    runs: dict[str, list[dict]] = {f"{a}/{v}/n_envs={n}": [] for a, v, n in keys}
    for rep in range(settings["sb3_repeats"]):
        for algo, vec, n in keys:
            key = f"{algo}/{vec}/n_envs={n}"
            print(f"3. SB3 {key}, {timesteps[algo]} timesteps, repeat {rep + 1}/{settings['sb3_repeats']} "
                  f"(load {load_average()}) ...", flush=True)
            runs[key].append(sb3_run(algo, vec, n, timesteps[algo]))
    results = {}
    for (algo, vec, n), (key, rs) in zip(keys, runs.items()):
        rates = [r["timesteps_per_s"] for r in rs]
        mid = sorted(rs, key=lambda r: r["timesteps_per_s"])[len(rs) // 2]  # the median run (odd repeats)
        results[key] = {"algo": algo, "vec_env": vec, "n_envs": n, "repeats": len(rs),
                        "timesteps_per_s_median": statistics.median(rates),
                        "timesteps_per_s_all": [round(v, 1) for v in rates],
                        "median_run": mid, "runs": rs}
    comparison = []
    for algo, n in SB3_CONFIGS:
        b = results[f"{algo}/batched/n_envs={n}"]
        d = results[f"{algo}/dummy/n_envs={n}"]
        p = results[f"{algo}/pendulum/n_envs={n}"]
        comparison.append({"algo": algo, "n_envs": n,
                           "batched_timesteps_per_s": b["timesteps_per_s_median"],
                           "dummy_timesteps_per_s": d["timesteps_per_s_median"],
                           "pendulum_dummy_timesteps_per_s": p["timesteps_per_s_median"],
                           "batched_over_dummy": b["timesteps_per_s_median"] / d["timesteps_per_s_median"],
                           "batched_over_pendulum": b["timesteps_per_s_median"] / p["timesteps_per_s_median"],
                           "dummy_over_pendulum": d["timesteps_per_s_median"] / p["timesteps_per_s_median"]})
    hyper = {
        "env_kwargs": SB3_ENV_KWARGS, "net_arch": NET_ARCH, "seed": SEED, "torch_num_threads": torch.get_num_threads(),
        "SAC": {"timesteps": timesteps["SAC"], "learning_starts": SAC_LEARNING_STARTS,
                "buffer_size": SAC_BUFFER_SIZE, "other": "SB3 defaults (batch_size 256, train_freq 1, "
                "gradient_steps 1 per vector step)"},
        "PPO": {"timesteps": timesteps["PPO"], "n_steps": PPO_N_STEPS,
                "other": "SB3 defaults (batch_size 64, n_epochs 10)"},
        "vec_envs": "batched: VecMonitor(BatchedVecEnv); dummy: make_vec_env (DummyVecEnv of Monitor(gym.make)); "
                    "pendulum: make_vec_env('Pendulum-v1'), same algorithm settings",
        "stable_baselines3": stable_baselines3.__version__,
    }
    return {"settings": hyper, "results": results, "comparison": comparison}


# ---------------------------------------------------------------------------
# 4. verdicts and output


def verdicts(env: dict) -> tuple[list[str], dict, list[str]]:
    lines, met, notes = [], {}, []
    names = {"sync_ours": f"SyncVectorEnv over {ENV_ID}", "sync_pendulum": f"SyncVectorEnv over {PENDULUM}"}
    for row in env["table"]:
        if row["num_envs"] != TARGET_N:
            continue
        case = row["case"]
        for (tcase, other), target in TARGETS.items():
            if tcase != case:
                continue
            ratio = row[f"batched_over_{other}"]
            ok = ratio >= target
            met[f"{case}/vs_{other}"] = ok
            lines.append(
                f"{case}, N={TARGET_N}: batched {row['batched_env_steps_per_s']:,.0f} env-steps/s vs {names[other]} "
                f"{row[f'{other}_env_steps_per_s']:,.0f}: {ratio:.2f}x (target >= {target:g}x) {'MET' if ok else 'NOT MET'}"
            )
        notes.append(
            f"{case}, N={TARGET_N}: the batched env spends {row['batched_kernel_us_per_env_step']:.1f} us per env-step "
            f"of compiled work (serial kernel; the env chose the {'parallel' if row['batched_parallel_kernel'] else 'serial'} one) and "
            f"{row['batched_other_us_per_env_step']:.1f} us in Python; SyncVectorEnv over our env "
            f"{1e6 / row['sync_ours_env_steps_per_s']:.1f} us. Ceilings vs SyncVectorEnv over our env: "
            f"{row['ceiling_vs_sync_ours_free_python']:.1f}x with zero Python overhead in the batched env and the work on all cores, "
            f"{row['ceiling_vs_sync_ours_free_physics']:.1f}x with free physics in both (Python sides only)."
        )
    return lines, met, notes


def print_report(res: dict) -> None:
    m = res["machine"]
    print(f"\nmachine: {m['cpu']}, {m['nproc']} cpus, {m['platform']}")
    print(f"python {m['python']}, numpy {m['numpy']}, numba {m['numba']}, gymnasium {m['gymnasium']}, "
          f"SB3 {m['stable_baselines3']}, torch {m['torch']}")
    print(f"load average at start {m['load_average_start']}, at end {res['load_average_end']}")
    src = m["source"]
    print(f"code: HEAD {str(src.get('git_head'))[:10]}, dirty {src.get('dirty_files')}, "
          f"orv_gym sha256 {src['orv_gym_sha256'][:12]}")

    if "env" in res:
        env = res["env"]
        st = res["settings"]
        print(f"\n2. env-steps/s (median of {st['repeats']} repeats; vector steps per measurement: "
              + "; ".join(f"{case} " + ", ".join(f"N={n}: {vector_steps_for(n, case, st)}" for n in NS)
                          for case in CASES) + "; Pendulum-v1 as residual_zero)")
        hdr = (f"   {'case':<15}{'N':>5}{'batched':>12}{'Sync ours':>12}{'Sync Pend':>12}"
               f"{'b/Sync ours':>13}{'b/Sync Pend':>13}{'kernel us':>11}{'other us':>10}")
        print(hdr)
        for row in env["table"]:
            print(f"   {row['case']:<15}{row['num_envs']:>5}{row['batched_env_steps_per_s']:>12,.0f}"
                  f"{row['sync_ours_env_steps_per_s']:>12,.0f}{row['sync_pendulum_env_steps_per_s']:>12,.0f}"
                  f"{row['batched_over_sync_ours']:>12.2f}x{row['batched_over_sync_pendulum']:>12.2f}x"
                  f"{row['batched_kernel_us_per_env_step']:>11.1f}{row['batched_other_us_per_env_step']:>10.1f}")
        print("   kernel us / other us: per env-step of the batched env, inside the compiled step_batch / "
              "the rest of step() (separate timed pass)")
        bad = [k for k, v in env["batched_equals_sync_final_obs"].items() if not v]
        print("   batched env ends on the same observations as SyncVectorEnv (same seeds, same actions): "
              + ("yes, all" if not bad else f"NO for {bad}"))

    if "sb3" in res:
        sb = res["sb3"]
        s = sb["settings"]
        print(f"\n3. SB3 training throughput (timesteps/s of model.learn; SAC {s['SAC']['timesteps']} timesteps, "
              f"learning_starts {s['SAC']['learning_starts']}; PPO {s['PPO']['timesteps']} timesteps, n_steps "
              f"{s['PPO']['n_steps']}; env kwargs {s['env_kwargs']}; net_arch {s['net_arch']}; torch threads "
              f"{s['torch_num_threads']})")
        print(f"   {'run':<28}{'timesteps/s':>12}{'all repeats':>26}{'learn s':>9}{'rollout':>9}")
        for key, r in sb["results"].items():
            mid = r["median_run"]
            print(f"   {key:<28}{r['timesteps_per_s_median']:>12,.0f}{str(r['timesteps_per_s_all']):>26}"
                  f"{mid['learn_wall_s']:>9.2f}{mid['rollout_fraction']:>9.0%}")
        print("   rollout: share of learn() spent collecting rollouts (env steps + policy inference), median run")
        for c in sb["comparison"]:
            print(f"   {c['algo']} n_envs={c['n_envs']}: batched / DummyVecEnv = {c['batched_over_dummy']:.2f}x, "
                  f"batched / Pendulum-v1 = {c['batched_over_pendulum']:.2f}x, DummyVecEnv / Pendulum-v1 = "
                  f"{c['dummy_over_pendulum']:.2f}x")

    if "verdicts" in res:
        print(f"\n4. targets at N = {TARGET_N}: " + ", ".join(f"{c} >= {t:g}x {o}" for (c, o), t in TARGETS.items()))
        for line in res["verdicts"]:
            print(f"   {line}")
        for note in res["verdict_notes"]:
            print(f"   note: {note}")
    for w in res["warnings"]:
        print(f"WARNING: {w}")


# the JSON keys each section writes
SECTION_KEYS = {"threshold": ("threshold_load_average_before", "threshold"),
                "env": ("env_load_average_before", "env", "verdicts", "target_met", "verdict_notes"),
                "sb3": ("sb3_load_average_before", "sb3")}


def merge_previous(res: dict, out: Path, sections) -> list[str]:
    """Copy the sections not run now from the previous result file (if any) into ``res``; the ones copied."""
    if not out.exists():
        return []
    import json

    old = json.loads(out.read_text())
    kept = []
    for name, keys in SECTION_KEYS.items():
        if name not in sections and name in old:
            res.update({k: old[k] for k in keys if k in old})
            kept.append(name)
    if kept:
        res["kept_sections_machine"] = old.get("machine")
    return kept


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small n, to check the script")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON output (default %(default)s)")
    ap.add_argument("--sections", nargs="+", choices=("threshold", "env", "sb3"), default=["threshold", "env", "sb3"])
    ap.add_argument("--repeats", type=int, default=None,
                    help="interleaved repeats of the env section's workloads (default: the settings'; more: less "
                         "noise from a shared machine)")
    args = ap.parse_args(argv)
    settings = dict(SETTINGS["quick" if args.quick else "full"])
    if args.repeats is not None:
        settings["repeats"] = args.repeats
    started = time.perf_counter()

    res: dict = {"settings": {"quick": args.quick, **settings, "ns": list(NS), "cases": CASES,
                              "target": {"num_envs": TARGET_N,
                                         **{f"{c}/vs_{o}": t for (c, o), t in TARGETS.items()}},
                              "timed": "env: step() only, reset(seed) untimed, pre-drawn actions, GC off; "
                                       "SB3: model.learn only"},
                 "warnings": []}
    res["machine"] = machine_info()
    load = res["machine"]["load_average_start"]
    if load and load[0] > 0.5:
        res["warnings"].append(f"load average {load} at start: other jobs may distort the timings")
        print(f"WARNING: load average {load} at start", file=sys.stderr)

    if "threshold" in args.sections:
        res["threshold_load_average_before"] = load_average()
        print("parallel threshold: serial vs parallel kernel ...", flush=True)
        res["threshold"] = threshold_section(settings)
    if "env" in args.sections:
        res["env_load_average_before"] = load_average()
        res["env"] = env_section(settings)
        lines, met, notes = verdicts(res["env"])
        res["verdicts"], res["target_met"], res["verdict_notes"] = lines, met, notes
        bad = [k for k, v in res["env"]["batched_equals_sync_final_obs"].items() if not v]
        if bad:
            res["warnings"].append(f"batched and SyncVectorEnv final observations differ for {bad}")
    if "sb3" in args.sections:
        res["sb3_load_average_before"] = load_average()
        res["sb3"] = sb3_section(settings)
    res["load_average_end"] = load_average()
    res["wall_s"] = time.perf_counter() - started
    # others may edit orv_gym while this runs: SubprocVecEnv workers import the code afresh
    res["source_end"] = source_fingerprint()
    if res["source_end"]["orv_gym_sha256"] != res["machine"]["source"]["orv_gym_sha256"]:
        res["warnings"].append("orv_gym changed during the run (sha256 of orv_gym/*.py at start != at end): "
                               "later sections, and the SubprocVecEnv workers, may have run other code")
    end = res["load_average_end"]
    if end and end[0] > 1.5:
        res["warnings"].append(f"load average {end} at end: other jobs (or the SubprocVecEnv workers of "
                               "section 3) loaded the machine")

    kept = merge_previous(res, args.out, args.sections)
    if kept:
        res["warnings"].append(f"sections {kept} not rerun: kept from the previous {args.out.name} "
                               "(their machine info and load averages are that run's)")
    print_report(res)
    write_json(args.out, res, allow_nan=False)
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
