"""Multi-seed training: ``train.py ... --seeds 0-4 [--backend ray]``.

Layout of ``--out ROOT``::

    ROOT/seeds.json          the sweep's manifest (seeds, train.py arguments), written first
    ROOT/seed_<N>/           one run folder per seed, exactly what ``train.py --seed N --out ROOT/seed_<N>`` writes
    ROOT/summary.json        IQM + 95 % stratified bootstrap CI over the seeds (IAE, efficiency), per-seed numbers
    ROOT/summary.md          the same as tables

With ``--backend ray`` every seed is one Ray task (one CPU each). Ray retries
a task whose worker process dies (``max_retries``); the retried task finds
its run folder and resumes from the last atomic checkpoint (``train.py
--resume``), so a lost worker costs at most ``--save-freq`` steps. An
exception raised by the training itself (a bad setting) is not retried.
With ``--backend local`` the seeds run one after the other in this process.
``train.py --resume ROOT`` finishes an interrupted sweep: finished seeds are
kept, the others resume from their checkpoints.

After training, each seed's final model (``model.zip``) is rolled out by
:mod:`orv_gym.evaluation` on the run's evaluation conditions
(:func:`orv_gym.training.config.default_eval_conditions`); the summary aggregates
those (seeds x conditions) scores in rliable's convention (:mod:`.stats`).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from orv_gym import ENV_IDS
from orv_gym.atomic_files import atomic_write_text

from . import SweepError

MANIFEST = "seeds.json"
TASK_RETRIES = 3
MAX_SEEDS = 1000


# ---------------------------------------------------------------------------
# parsing


def parse_seeds(text: str) -> list[int]:
    """``"0-4"``, ``"0,3,7"``, ``"0-2,10"`` -> sorted unique non-negative ints; SweepError naming the value."""
    raw = str(text).strip()
    seeds: list[int] = []
    if not raw:
        raise SweepError(f"--seeds {text!r}: expected e.g. 0-4 or 0,1,5")
    for part in raw.split(","):
        part = part.strip()
        lo_s, dash, hi_s = part.partition("-")
        try:
            if dash:
                lo, hi = int(lo_s), int(hi_s)
            else:
                lo = hi = int(part)
        except ValueError:
            raise SweepError(f"--seeds {text!r}: {part!r} is not a seed or a range A-B of seeds") from None
        if lo < 0 or hi < lo:
            raise SweepError(f"--seeds {text!r}: {part!r} must be a non-negative seed or an increasing range A-B")
        if hi - lo + 1 + len(seeds) > MAX_SEEDS:
            raise SweepError(f"--seeds {text!r}: more than {MAX_SEEDS} seeds")
        seeds.extend(range(lo, hi + 1))
    return sorted(set(seeds))


def seed_folder(root: Path, seed: int) -> Path:
    return root / f"seed_{seed}"


# ---------------------------------------------------------------------------
# one seed (plain function; a Ray task with --backend ray)


def _train_args(args: dict[str, Any], seed: int, folder: Path, **extra: Any) -> argparse.Namespace:
    """train.py's whole namespace for one seed (every attribute train.py defines: train / resume may read any)."""
    return argparse.Namespace(**{**args, "seed": seed, "out": str(folder), "resume": None, "no_progress": True,
                                 "seeds": None, "backend": "local", "ray_address": None, **extra})


def _state(folder: Path) -> tuple[dict | None, dict | None]:
    config = json.loads((folder / "config.json").read_text()) if (folder / "config.json").is_file() else None
    latest_file = folder / "checkpoints" / "latest.json"
    latest = json.loads(latest_file.read_text()) if latest_file.is_file() else None
    return config, latest


def is_complete(folder: Path) -> bool:
    config, latest = _state(folder)
    return (config is not None and latest is not None and (folder / "model.zip").is_file()
            and int(latest["timesteps"]) >= int(config["timesteps"]))


def train_seed(args: dict[str, Any], seed: int, folder: str) -> dict[str, Any]:
    """Train (or finish) one seed's run folder, then evaluate its final model; return the numbers.

    A folder that already holds this seed's run is a previous attempt (a dead
    worker, an interrupted sweep): it is resumed from its last checkpoint, or
    kept as is when complete. A folder with a config but no checkpoint yet
    (the attempt died before its first checkpoint) is started again: its
    TensorBoard and evaluation logs are from the dead attempt and are removed
    so that the folder ends up exactly as a single run writes it.
    """
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one CPU per seed (Ray reserves one): no oversubscription
    try:
        return _train_seed(args, seed, folder)
    finally:
        torch.set_num_threads(threads)


def _train_seed(args: dict[str, Any], seed: int, folder: str) -> dict[str, Any]:
    from orv_gym import training

    path = Path(folder)
    config, latest = _state(path)
    if config is not None:
        _remove_orphan_temp_files(path)
    resumed_from = None
    started = time.perf_counter()
    if config is not None and latest is not None:
        if not is_complete(path):
            resumed_from = int(latest["timesteps"])
            training.resume(_train_args(args, seed, path, resume=str(path), timesteps=None))
    else:
        if config is not None:  # died before the first checkpoint: nothing to resume from
            for name in ("config.json",):
                (path / name).unlink()
            for name in ("tb", "eval", "checkpoints"):
                shutil.rmtree(path / name, ignore_errors=True)
        training.train(_train_args(args, seed, path))
    train_s = time.perf_counter() - started
    return {"seed": seed, "folder": str(path), "resumed_from_timesteps": resumed_from,
            "train_wall_s": train_s, "pid": os.getpid(), "evaluation": evaluate_seed(path)}


def _remove_orphan_temp_files(folder: Path) -> None:
    """A worker killed inside an atomic write leaves its temporary file (``.<name>.<random>...``, never the
    real name): remove those before the retry writes its own."""
    for sub in (folder, folder / "checkpoints"):
        if sub.is_dir():
            for p in sub.iterdir():
                if p.is_file() and p.name.startswith("."):
                    p.unlink()


def evaluate_seed(folder: Path) -> list[dict[str, Any]]:
    """The final model on the run's evaluation conditions: one row per condition (evaluation.run_job)."""
    from orv_gym import evaluation

    config = json.loads((folder / "config.json").read_text())
    spec = evaluation.parse_policy(str(folder / "model.zip"))
    valve = spec.valves(list(evaluation.VALVES))[0]
    conditions = tuple(evaluation.Condition(float(c["dtheta_deg"]), float(c["mass_kg"]))
                       for c in config["eval_conditions"])
    evaluation.policies.MODEL_CACHE.clear()
    result = evaluation.run_job(evaluation.Job(spec, valve, conditions))
    keep = ("dtheta_deg", "mass_kg", "iae", "efficiency", "status")
    return [{k: r[k] for k in keep} for r in result.rows]


# ---------------------------------------------------------------------------
# the sweep


def _check_config(args: dict[str, Any]) -> None:
    """The training configuration resolves (algorithm, hyperparameters, env kwargs) before anything runs."""
    import gymnasium as gym

    import orv_gym  # noqa: F401
    from orv_gym import training

    cls = training.algorithm(args["algo"])
    hp = training.load_hyperparams(args["hyperparams"], args["env"], args["algo"].lower())
    env_kwargs = {**hp.pop("env_kwargs", {}), **training.parse_env_kwargs(args["env_kwargs"])}
    for key in ("n_timesteps", "n_envs", "normalize", "policy"):
        hp.pop(key, None)
    training.config.vec_env_wrapper(hp.pop("vec_env_wrapper", None), str(args["hyperparams"]))
    training.config.check_algo_kwargs(cls, hp)
    if args["env"] not in gym.registry:
        raise training.TrainingError(f"unknown env id {args['env']!r}; orv_gym registers {list(ENV_IDS)}")
    try:
        gym.make(args["env"], **env_kwargs).close()
    except (TypeError, ValueError) as exc:
        raise training.TrainingError(f"cannot make {args['env']} with env kwargs {env_kwargs}: {exc}") from None


def _absolute(args: dict[str, Any]) -> dict[str, Any]:
    """Paths made absolute: the tasks may run in another working directory (or on another node)."""
    out = dict(args)
    if out.get("hyperparams"):
        out["hyperparams"] = str(Path(out["hyperparams"]).resolve())
    return out


def train_seeds(args: argparse.Namespace, seeds: list[int], backend: str = "local",
                address: str | None = None) -> int:
    """``train.py --seeds``: validate, (start Ray,) write the manifest, run every seed, write the summary."""
    from orv_gym import training

    root = Path(args.out or f"runs/{args.env.split('/')[-1]}_{args.algo.lower()}_seeds").resolve()
    base = {k: v for k, v in vars(args).items() if k not in ("seeds", "backend", "ray_address", "seed", "out",
                                                            "resume")}
    base = _absolute(base)
    _check_config(base)
    held = [seed_folder(root, s) for s in seeds if (seed_folder(root, s) / "config.json").exists()]
    if (root / MANIFEST).exists() or held:
        raise training.TrainingError(f"{root} already holds a run; use --resume {root} or another --out")
    if (root / "config.json").exists():
        raise training.TrainingError(f"{root} holds a single run; choose another --out for a multi-seed run")
    if backend == "ray":
        from . import backend as B

        B.init(address)
    manifest = {"seeds": seeds, "train_args": base, "root": str(root), "started": training.config.wall_clock()}
    atomic_write_text(root / MANIFEST, json.dumps(manifest, indent=2))
    return _run(root, manifest, backend, progress=not args.no_progress)


def resume_seeds(root: Path, backend: str = "local", address: str | None = None, progress: bool = True) -> int:
    from orv_gym import training

    root = Path(root).resolve()
    try:
        manifest = json.loads((root / MANIFEST).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise training.TrainingError(f"--resume {root}: cannot read {root / MANIFEST}: {exc}") from None
    if backend == "ray":
        from . import backend as B

        B.init(address)
    return _run(root, manifest, backend, progress=progress)


def _progress_bar(total: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, unit="step", desc="seeds", disable=not enabled, file=sys.stderr, dynamic_ncols=True,
                smoothing=0.1)


def _steps_done(root: Path, seeds: list[int]) -> int:
    done = 0
    for s in seeds:
        try:
            done += int(json.loads((seed_folder(root, s) / "checkpoints" / "latest.json").read_text())["timesteps"])
        except (OSError, ValueError, KeyError):
            pass
    return done


def _run(root: Path, manifest: dict[str, Any], backend: str, progress: bool) -> int:
    args, seeds = manifest["train_args"], [int(s) for s in manifest["seeds"]]
    timesteps = _timesteps(args)
    bar = _progress_bar(timesteps * len(seeds), progress)
    results: dict[int, dict[str, Any]] = {}
    failures: dict[int, str] = {}
    started = time.perf_counter()
    if backend == "ray":
        import ray

        task = ray.remote(num_cpus=1, max_retries=TASK_RETRIES, retry_exceptions=False)(train_seed)
        refs = {task.options(name=f"train_seed_{s}").remote(args, s, str(seed_folder(root, s))): s for s in seeds}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1, timeout=1.0)
            for ref in ready:
                s = refs[ref]
                try:
                    results[s] = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - a seed's failure is reported, the others go on
                    failures[s] = _one_line(exc)
            bar.n = min(bar.total, _steps_done(root, seeds))
            bar.set_postfix_str(f"done {len(results)}/{len(seeds)}, running {len(pending)}, failed {len(failures)}",
                                refresh=True)
    else:
        for s in seeds:
            bar.set_postfix_str(f"done {len(results)}/{len(seeds)}, running 1, failed {len(failures)}")
            try:
                results[s] = train_seed(args, s, str(seed_folder(root, s)))
            except Exception as exc:  # noqa: BLE001 - a seed's failure is reported, the others go on
                failures[s] = _one_line(exc)
            bar.n = min(bar.total, _steps_done(root, seeds))
            bar.refresh()
    bar.set_postfix_str(f"done {len(results)}/{len(seeds)}, failed {len(failures)}", refresh=True)
    bar.close()
    wall = time.perf_counter() - started
    write_summary(root, manifest, results, failures, wall, backend)
    for s, msg in sorted(failures.items()):
        print(f"train.py: seed {s} failed: {msg}", file=sys.stderr)
    print(f"{len(results)} of {len(seeds)} seed(s) trained in {wall:.1f} s -> {root / 'summary.md'}")
    return 0 if not failures else 1


def _timesteps(args: dict[str, Any]) -> int:
    if args.get("timesteps") is not None:
        return int(args["timesteps"])
    from orv_gym import training

    hp = training.load_hyperparams(args["hyperparams"], args["env"], args["algo"].lower())
    return int(hp.get("n_timesteps", 100000))


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:400]}"


# ---------------------------------------------------------------------------
# summary


def summary_data(manifest: dict[str, Any], results: dict[int, dict[str, Any]], failures: dict[int, str],
                 wall_s: float, backend: str) -> dict[str, Any]:
    from .stats import summarize

    seeds = sorted(results)
    conditions = [(r["dtheta_deg"], r["mass_kg"]) for r in results[seeds[0]]["evaluation"]] if seeds else []

    def matrix(key: str) -> np.ndarray:
        m = np.full((len(seeds), len(conditions)), np.nan)
        for i, s in enumerate(seeds):
            for j, r in enumerate(results[s]["evaluation"]):
                if r[key] is not None:
                    m[i, j] = float(r[key])
        return m

    iae, eff = matrix("iae"), matrix("efficiency")
    data: dict[str, Any] = {
        "root": manifest["root"], "env": manifest["train_args"]["env"], "algo": manifest["train_args"]["algo"],
        "seeds": seeds, "failed_seeds": {str(k): v for k, v in sorted(failures.items())},
        "backend": backend, "wall_s": wall_s,
        "conditions": [{"dtheta_deg": a, "mass_kg": b} for a, b in conditions],
        "model": "model.zip (final model of each seed)",
        "convention": "IQM over (seeds x conditions); 95% stratified bootstrap CI (seeds resampled within each "
                      "condition, 2000 replicates, percentile), as rliable",
    }
    if seeds:
        data["iae"] = summarize(iae)
        data["efficiency"] = summarize(eff)
    data["per_seed"] = [{
        "seed": s, "folder": results[s]["folder"], "mean_iae": float(np.nanmean(iae[i])),
        "mean_efficiency": float(np.nanmean(eff[i])) if np.isfinite(eff[i]).any() else None,
        "resumed_from_timesteps": results[s]["resumed_from_timesteps"], "train_wall_s": results[s]["train_wall_s"],
        "per_condition": results[s]["evaluation"],
    } for i, s in enumerate(seeds)]
    return data


def summary_markdown(data: dict[str, Any]) -> str:
    def f(v, spec=".5g"):
        return "n/a" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, spec)

    lines = [f"# Multi-seed summary: {data['algo']} on {data['env']}", "",
             (f"{len(data['seeds'])} seed(s) {data['seeds']}, {len(data['conditions'])} evaluation condition(s); "
              f"{data['model']}. {data['convention']}."), ""]
    if data["failed_seeds"]:
        lines += [f"Failed seeds: {', '.join(data['failed_seeds'])}", ""]
    if data["seeds"]:
        lines += ["| metric | IQM | 95 % CI | mean |", "|---|---|---|---|"]
        for key, name in (("iae", "IAE (rad s)"), ("efficiency", "efficiency")):
            m = data[key]
            lines.append(f"| {name} | {f(m['iqm'])} | [{f(m['ci95'][0])}, {f(m['ci95'][1])}] | {f(m['mean'])} |")
        lines += ["", "| seed | mean IAE (rad s) | mean efficiency | resumed from step | train wall (s) |",
                  "|---|---|---|---|---|"]
        for p in data["per_seed"]:
            lines.append(f"| {p['seed']} | {f(p['mean_iae'])} | {f(p['mean_efficiency'], '.4f')} | "
                         f"{p['resumed_from_timesteps'] if p['resumed_from_timesteps'] is not None else '-'} | "
                         f"{p['train_wall_s']:.1f} |")
    return "\n".join(lines) + "\n"


def write_summary(root: Path, manifest, results, failures, wall_s: float, backend: str) -> dict[str, Any]:

    data = summary_data(manifest, results, failures, wall_s, backend)
    atomic_write_text(root / "summary.json", json.dumps(data, indent=2))
    atomic_write_text(root / "summary.md", summary_markdown(data))
    return data
