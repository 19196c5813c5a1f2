"""Evaluation jobs and their parallel run: one job is a (policy, valve, chunk of conditions).

Models are loaded inside the worker processes (:func:`run_job`); nothing is written here.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

from tqdm import tqdm

from ..params import LPM
from .actors import TableActor, make_actor, make_env
from .conditions import Condition
from .model_loading import MODEL_CACHE
from .policy_spec import PolicySpec, evaluation_env_kwargs
from .rollout import average_metrics, episode_metrics, rollout


@dataclass(frozen=True)
class Job:
    spec: PolicySpec
    valve: str
    conditions: tuple[Condition, ...]
    episodes: int = 1
    seed: int = 0
    experiment: str = "grid"
    env_extra: dict[str, Any] = field(default_factory=dict)
    keep_randomization: bool = False
    trajectories_for: tuple[Condition, ...] = ()


@dataclass
class JobResult:
    rows: list[dict[str, Any]]
    trajectories: list[dict[str, Any]]
    wall_s: float


def _row_kth(spec: PolicySpec, act: Any, base: Any, condition: Condition) -> float:
    """The row's k_th: the table's pick for the condition where k_th is chosen per task, else the spec's."""
    if isinstance(act, TableActor):
        return act.kth_for(condition)
    if spec.kth_per_task:
        return base.episode_kth  # the last roll-out was on this condition
    return spec.row_kth


def run_job(job: Job) -> JobResult:
    """Evaluate one (policy, valve, conditions) job; runs inside a worker process."""
    started = time.perf_counter()
    env_id, kwargs = evaluation_env_kwargs(job.spec, job.valve, job.keep_randomization, job.env_extra)
    env = make_env(env_id, kwargs, job.conditions)
    act = make_actor(job.spec, env)
    base = env.unwrapped
    qn = base.nominal.valve.nominal_flow_m3_s / LPM
    rows, trajectories = [], []
    for c in job.conditions:
        episodes = [rollout(env, act, c, job.seed + e) for e in range(job.episodes)]
        metrics = average_metrics([episode_metrics(ep) for ep in episodes])
        rows.append({
            "policy": job.spec.label, "kind": job.spec.kind, "valve": job.valve, "units": base.n_units,
            "kth": _row_kth(job.spec, act, base, c),
            "controller": job.spec.row_controller, "action_mode": job.spec.action_mode,
            "experiment": job.experiment, "qn_lpm": round(qn, 9),
            "dtheta_deg": c.dtheta_deg, "mass_kg": c.mass_kg, "period_s": c.period_s,
            **metrics, "source": job.spec.source,
        })
        if c in job.trajectories_for:
            ep = episodes[0]
            trajectories.append({
                "policy": job.spec.label, "valve": job.valve, "kth": _row_kth(job.spec, act, base, c),
                "controller": job.spec.row_controller, "experiment": job.experiment,
                "qn_lpm": round(qn, 9), "condition": c, "time": ep.time, "reference": ep.reference,
                "angle": ep.angle, "recruitment": ep.recruitment, "muscle_pressures": ep.muscle_pressures,
                "valve_command": ep.valve_command,
            })
    env.close()
    return JobResult(rows, trajectories, time.perf_counter() - started)


def make_jobs(specs: Sequence[tuple[PolicySpec, Sequence[str]]], conditions: Sequence[Condition], *,
              episodes: int = 1, seed: int = 0, workers: int = 1, experiment: str = "grid",
              env_extra: dict[str, Any] | None = None, keep_randomization: bool = False,
              trajectories_for: Sequence[Condition] = ()) -> list[Job]:
    """One job per (policy, valve, chunk of conditions), about four jobs per worker in all."""
    pairs = [(s, v) for s, valves in specs for v in valves]
    if not pairs:
        return []
    per_pair = max(1, math.ceil(4 * workers / len(pairs)))
    size = max(1, math.ceil(len(conditions) / per_pair))
    jobs = []
    for spec, valve in pairs:
        for i in range(0, len(conditions), size):
            chunk = tuple(conditions[i:i + size])
            jobs.append(Job(spec, valve, chunk, episodes, seed, experiment, dict(env_extra or {}),
                            keep_randomization, tuple(c for c in chunk if c in trajectories_for)))
    return jobs


def _worker_init() -> None:
    """Each worker loads its own models (from the specs) and runs torch on one thread."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")
    MODEL_CACHE.clear()
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def run_jobs(jobs: Sequence[Job], workers: int | None = None, progress: bool = True,
             extra: Sequence[tuple[Callable, tuple]] = ()) -> tuple[list[JobResult], list[Any]]:
    """Run the jobs on a process pool (every core by default); results in job order.

    ``extra``: further (function, args) calls to run on the same pool (e.g. the bench).
    Workers are forked where the platform can (they start at once with the
    compiled model and the imports of this process; each still loads its own
    models from the specs, torch limited to one thread, so no OpenMP state of
    this process is used in them), spawned elsewhere.
    """
    workers = workers or os.cpu_count() or 1
    total = sum(len(j.conditions) * j.episodes for j in jobs)
    with tqdm(total=total, desc="evaluate", unit="episode", file=sys.stderr, disable=not progress or total == 0,
              mininterval=0.5) as bar:
        if workers <= 1 or len(jobs) + len(extra) <= 1:
            results = []
            for j in jobs:
                results.append(run_job(j))
                bar.update(len(j.conditions) * j.episodes)
            return results, [f(*a) for f, a in extra]
        return _run_on_pool(jobs, workers, extra, bar)


def _run_on_pool(jobs: Sequence[Job], workers: int, extra: Sequence[tuple[Callable, tuple]],
                 bar: tqdm) -> tuple[list[JobResult], list[Any]]:
    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    ctx = mp.get_context(method)
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs) + len(extra)), mp_context=ctx,
                             initializer=_worker_init) as pool:
        futures = {pool.submit(run_job, j): i for i, j in enumerate(jobs)}
        extra_futures = [pool.submit(f, *a) for f, a in extra]
        results: list[JobResult | None] = [None] * len(jobs)
        pending = set(futures) | set(extra_futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                exc = fut.exception()
                if exc is not None:
                    for other in pending:
                        other.cancel()
                    raise exc
                if fut in futures:
                    i = futures[fut]
                    results[i] = fut.result()
                    bar.update(len(jobs[i].conditions) * jobs[i].episodes)
        return [r for r in results if r is not None], [f.result() for f in extra_futures]
