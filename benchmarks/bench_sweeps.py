"""Sweeps with and without Ray: a 4-seed tiny training and a 24-trial k_th search (issue 13).

    python benchmarks/bench_sweeps.py                     # -> benchmarks/results/bench_sweeps.json
    python benchmarks/bench_sweeps.py --quick             # 2 seeds, 4 trials: checks the script

Each measurement runs in a fresh Python process (the same imports, the numba
cache warm: a warm-up process runs first), so the three modes start equal:

* ``sequential``: no Ray. Seeds: ``train.py --seeds 0-3 --backend local``
  (one after the other in one process). Search: the same k_th values the
  Ray run tried, each evaluated on the same validation conditions by the
  same code (:func:`orv_gym.sweeps.search.baseline_trial`'s roll-outs), in a
  plain loop.
The seeds are also measured with a 10 x larger budget (``seeds_medium``,
3000 steps per seed, still minutes), to show the scaling once the work per
task outweighs a worker's start-up (its imports: torch, SB3, numba's cache).

* ``ray, 1 worker`` and ``ray, 2 workers``: an embedded Ray instance with
  ``num_cpus`` = 1 or 2. Seeds: ``train.py --seeds 0-3 --backend ray``.
  Search: ``python -m orv_gym.sweeps.search`` with the FIFO scheduler (no
  early stopping, so every mode does the same work; ASHA is measured
  separately, as information).

Every measurement is repeated ``--repeats`` times (default 2, interleaved) and
the medians are reported. Recorded per run: the wall time of the workload (from just before the sweep
call to its return, Ray's start-up included) and Ray's start-up time alone.
Ray's overhead per trial (or per seed) = (wall with Ray on 1 worker - Ray
start-up - sequential wall) / trials: what Ray's task / Tune machinery adds
when it brings no parallelism. Speed-up 1 -> 2 workers is measured; more
workers are not (the machine has 2 cores): the README's numbers beyond are a
projection. The load average is stored with each number (the machine is
shared; a loaded box slows everything).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TINY = """
default:
  sac: {learning_starts: 50, buffer_size: 5000, batch_size: 32, policy_kwargs: {net_arch: [16, 16]},
        env_kwargs: {action_mode: residual, agent_dt: 0.005}}
"""
SETTINGS = {"full": {"seeds": 4, "timesteps": 300, "trials": 24, "medium_timesteps": 3000},
            "quick": {"seeds": 2, "timesteps": 200, "trials": 4, "medium_timesteps": 400}}


# ---------------------------------------------------------------------------
# one measurement (inside a child process)


def _child(kind: str, mode: str, workers: int, work: Path, settings: dict, kths: list[float] | None) -> dict:
    sys.path.insert(0, str(REPO))
    import train
    from orv_gym import evaluation as E  # noqa: F401
    from orv_gym.sweeps import backend, search

    out: dict = {"kind": kind, "mode": mode, "workers": workers, "load_before": os.getloadavg()}
    ray_init_s = 0.0
    started = time.perf_counter()
    if mode == "ray":
        t = time.perf_counter()
        backend.init(num_cpus=workers)
        ray_init_s = time.perf_counter() - t
    if kind in ("seeds", "seeds_medium"):
        import train

        if kind == "seeds_medium":
            settings = {**settings, "timesteps": settings["medium_timesteps"]}

        hp = work / "tiny.yml"
        hp.write_text(TINY)
        argv = ["--algo", "sac", "--timesteps", str(settings["timesteps"]), "--hyperparams", str(hp),
                "--eval-freq", str(settings["timesteps"]), "--save-freq", "100", "--no-progress",
                "--seeds", f"0-{settings['seeds'] - 1}", "--backend", mode if mode == "ray" else "local",
                "--out", str(work / f"seeds_{mode}_{workers}")]
        assert train.main(argv) == 0
        units = settings["seeds"]
        summary = json.loads((work / f"seeds_{mode}_{workers}" / "summary.json").read_text())
        # each seed's own training wall time: longer with 2 workers only if the 2 tasks share less than 2 cores
        out["per_seed_train_wall_s"] = [p["train_wall_s"] for p in summary["per_seed"]]
    elif kind in ("search", "search_asha"):
        if mode == "ray":
            name = f"{kind}_{workers}"
            argv = ["--target", "baseline", "--valve", "mvs", "--param", "kth=0.5:1.0",
                    "--trials", str(settings["trials"]), "--scheduler", "none" if kind == "search" else "asha",
                    "--out", str(work / "search"), "--name", name, "--no-progress", "--seed", "0"]
            assert search.main(argv) == 0
            trials = json.loads((work / "search" / name / "trials.json").read_text())["trials"]
            out["kths"] = [t["params"]["kth"] for t in trials]
            out["complete_trials"] = sum(t["complete"] for t in trials)
        else:
            setup = {"conditions": [list(c) for c in search.VALIDATION_CONDITIONS], "valve": "mvs",
                     "min_efficiency": None}
            for kth in kths:
                _sequential_trial(kth, setup)
        units = settings["trials"]
    else:
        raise ValueError(kind)
    wall = time.perf_counter() - started
    if mode == "ray":
        backend.shutdown()
    out.update({"wall_s": wall, "ray_init_s": ray_init_s, "units": units, "load_after": os.getloadavg()})
    return out


def _sequential_trial(kth: float, setup: dict) -> list[dict]:
    """baseline_trial's work without Tune: one roll-out per validation condition, the running report."""
    from orv_gym import evaluation as E
    from orv_gym.sweeps.search import _report

    spec = E.baseline_spec(kth)
    iaes, effs, reports = [], [], []
    for i, (rise, mass) in enumerate(setup["conditions"]):
        row = E.run_job(E.Job(spec, setup["valve"], (E.Condition(rise, mass),))).rows[0]
        iaes.append(float(row["iae"]))
        effs.append(row["efficiency"])
        reports.append(_report(iaes, effs, setup, i + 1))
    return reports


def _run_child(kind, mode, workers, work, settings, kths=None) -> dict:
    payload = json.dumps({"kind": kind, "mode": mode, "workers": workers, "work": str(work), "settings": settings,
                          "kths": kths})
    proc = subprocess.run([sys.executable, __file__, "--child", payload], check=False, cwd=REPO, capture_output=True, text=True,
                          timeout=3600)
    if proc.returncode != 0:
        raise RuntimeError(f"{kind}/{mode}/{workers} failed:\n{proc.stderr[-3000:]}")
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


# ---------------------------------------------------------------------------
# the benchmark


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--repeats", type=int, default=2, help="interleaved repeats; the medians are reported")
    p.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "bench_sweeps.json"))
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        c = json.loads(args.child)
        res = _child(c["kind"], c["mode"], c["workers"], Path(c["work"]), c["settings"], c["kths"])
        print("RESULT " + json.dumps(res))
        return 0
    settings = SETTINGS["quick" if args.quick else "full"]
    work = Path(tempfile.mkdtemp(prefix="bench_sweeps_"))
    runs = []
    try:
        # warm-up: numba cache, torch, Ray's first start (not timed)
        _run_child("search", "ray", 2, work / "warm", {**settings, "trials": 2})
        for repeat in range(args.repeats):
            for kind in ("seeds", "search", "seeds_medium"):
                ray_runs = {}
                for workers in (1, 2):
                    d = work / f"{kind}_{workers}_{repeat}"
                    d.mkdir(parents=True)
                    r = _run_child(kind, "ray", workers, d, settings)
                    r["repeat"] = repeat
                    ray_runs[workers] = r
                    runs.append(r)
                    print(f"{kind:12s} ray {workers} worker(s): {r['wall_s']:7.1f} s (Ray start {r['ray_init_s']:.1f} s)"
                          f"  load {r['load_before'][0]:.1f}", flush=True)
                d = work / f"{kind}_seq_{repeat}"
                d.mkdir(parents=True)
                r = _run_child(kind, "sequential", 1, d, settings, ray_runs[1].get("kths"))
                r["repeat"] = repeat
                runs.append(r)
                print(f"{kind:12s} sequential, no Ray: {r['wall_s']:7.1f} s  load {r['load_before'][0]:.1f}", flush=True)
        d = work / "asha"
        d.mkdir(parents=True)
        r = _run_child("search_asha", "ray", 2, d, settings)
        runs.append(r)
        print(f"search with ASHA, ray 2 workers: {r['wall_s']:.1f} s ({r['complete_trials']} trials to the end)")
    finally:
        shutil.rmtree(work, ignore_errors=True)

    def pick(kind, mode, workers):
        """The median over the repeats (wall and Ray start-up separately)."""
        sel = [r for r in runs if r["kind"] == kind and r["mode"] == mode and r["workers"] == workers]
        out = dict(sel[0])
        for key in ("wall_s", "ray_init_s"):
            out[key] = float(statistics.median(r[key] for r in sel))
        return out

    summary = {}
    for kind, unit in (("seeds", "seed"), ("search", "trial"), ("seeds_medium", "seed")):
        seq, r1, r2 = pick(kind, "sequential", 1), pick(kind, "ray", 1), pick(kind, "ray", 2)
        n = seq["units"]
        summary[kind] = {
            "units": n, "unit": unit,
            "sequential_s": seq["wall_s"], "ray_1_worker_s": r1["wall_s"], "ray_2_workers_s": r2["wall_s"],
            "ray_start_s": r2["ray_init_s"],
            "ray_overhead_per_unit_s": (r1["wall_s"] - r1["ray_init_s"] - seq["wall_s"]) / n,
            "speedup_ray_2_vs_sequential": seq["wall_s"] / r2["wall_s"],
            "speedup_ray_2_vs_ray_1": r1["wall_s"] / r2["wall_s"],
            "speedup_ray_2_vs_ray_1_without_start": (r1["wall_s"] - r1["ray_init_s"]) / (r2["wall_s"] - r2["ray_init_s"]),
            "sequential_per_unit_s": seq["wall_s"] / n,
        }
    asha = pick("search_asha", "ray", 2)
    summary["search_asha_2_workers"] = {"wall_s": asha["wall_s"], "complete_trials": asha["complete_trials"],
                                        "trials": asha["units"]}
    result = {
        "settings": settings, "quick": args.quick, "repeats": args.repeats,
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": sys.version.split()[0]},
        "versions": _versions(), "summary": summary, "runs": runs,
        "notes": "wall_s: the workload from just before the sweep call to its return, Ray's start-up included; "
                 "ray_overhead_per_unit_s = (ray 1 worker - its Ray start-up - sequential) / units. "
                 "The machine is shared: see load_before / load_after.",
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    with open(tmp, "w") as fh:
        fh.write(json.dumps(result, indent=2) + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, out)
    print(json.dumps(summary, indent=2))
    print(f"wrote {out}")
    return 0


def _versions() -> dict:
    import numpy
    import optuna
    import ray

    return {"ray": ray.__version__, "optuna": optuna.__version__, "numpy": numpy.__version__}


if __name__ == "__main__":
    raise SystemExit(main())
