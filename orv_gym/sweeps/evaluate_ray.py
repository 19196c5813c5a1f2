"""``evaluate.py --backend ray``: the evaluation jobs as Ray tasks.

The jobs are exactly the ones the local path builds (:func:`orv_gym.evaluation.make_jobs`)
and each runs the same :func:`orv_gym.evaluation.run_job` (same roll-out, same seeds,
same metric code) in a Ray worker with torch on one thread, as the local
process pool does; results come back in job order, so ``results.csv`` and
``summary.md`` are byte for byte the ones the local path writes (the
backend flags are left out of the command line recorded in ``summary.md``:
they do not change a number). Ray must be initialised first
(:func:`orv_gym.sweeps.backend.init`).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import Any

BACKEND_FLAGS = ("--backend", "--ray-address")


def without_backend_flags(argv: Sequence[str]) -> list[str]:
    """argv without ``--backend X`` / ``--ray-address X`` (and their ``--flag=X`` forms)."""
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
            continue
        if a in BACKEND_FLAGS:
            skip = True
            continue
        if any(a.startswith(f + "=") for f in BACKEND_FLAGS):
            continue
        out.append(a)
    return out


def _run_job(job):
    from orv_gym import evaluation

    if "torch" in __import__("sys").modules:
        __import__("torch").set_num_threads(1)
    return evaluation.run_job(job)


def _call(f: Callable, args: tuple) -> Any:
    return f(*args)


def run_jobs(jobs: Sequence[Any], workers: int | None = None, progress: bool = True,
             extra: Sequence[tuple[Callable, tuple]] = ()) -> tuple[list[Any], list[Any]]:
    """Same contract as :func:`orv_gym.evaluation.run_jobs`, on the Ray cluster (one CPU per task)."""
    import ray
    from tqdm import tqdm

    total = sum(len(j.conditions) * j.episodes for j in jobs)
    bar = tqdm(total=total, desc="evaluate (ray)", unit="episode", file=sys.stderr,
               disable=not progress or total == 0, mininterval=0.5)
    job_task = ray.remote(num_cpus=1, max_retries=2)(_run_job)
    call_task = ray.remote(num_cpus=1, max_retries=2)(_call)
    refs = [job_task.remote(j) for j in jobs]
    extra_refs = [call_task.remote(f, tuple(a)) for f, a in extra]
    index = {ref: i for i, ref in enumerate(refs)}
    pending = list(refs)
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                ray.get(ref)  # raises the task's exception here, as the local pool does
                j = jobs[index[ref]]
                bar.update(len(j.conditions) * j.episodes)
        return ray.get(refs), ray.get(extra_refs)
    except BaseException:
        for ref in pending + extra_refs:
            ray.cancel(ref)
        raise
    finally:
        bar.close()
