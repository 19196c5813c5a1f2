"""How far results move between CPUs: the shipped models and the baseline under emulated other CPUs.

    python benchmarks/reproducibility.py                      # -> benchmarks/results/reproducibility.json
    python benchmarks/reproducibility.py --models 'agents/models/*' --grid test

Every policy (each seed of each multi-seed root matched by ``--models``, and
the baseline of each env version) is evaluated on ``--grid`` in a fresh child
process per *emulation*: a set of environment variables that changes which
machine code the arithmetic runs on, without another machine:

* ``ATEN_CPU_CAPABILITY=default`` / ``avx2``: torch's kernels for a CPU
  without AVX-512 (or without AVX2); the policy network's matrix products and
  activations take other code paths (other summation orders, FMA or not);
* ``NUMBA_CPU_NAME=generic`` (features then empty): the compiled simulation
  built for a baseline x86-64 CPU, in a cache directory of its own (numba keys
  its cache entries by CPU name and features, so an entry built for one is
  never loaded for the other; the separate directory also keeps the shared
  cache untouched);
* ``MKL_ENABLE_INSTRUCTIONS=SSE4_2`` and ``MKL_CBWR=COMPATIBLE``: MKL's code
  path, should torch call it; ``OMP_NUM_THREADS`` / ``MKL_NUM_THREADS``: the
  threads a reduction may be split over (the evaluation runs torch on one
  thread; the emulation "threads_2" checks that the setting holds);
* ``all_generic``: every one of the above at once (the CI's second pass).

Per emulation and row (policy, valve, condition): the IAE and the mean
efficiency, compared with the native run (no variable set): the relative
differences, their largest value per policy kind, and whether the rows are
bit-identical. The stated bound is the largest relative IAE difference seen
(emulated, or measured on a real other machine: ``EXTERNAL_OBSERVATIONS``),
times ``SAFETY`` and rounded up to one significant digit, per policy kind
(``bounds``); tests that compare a run with a recorded one take
their tolerances from it (``tests/helpers.py: cross_machine_rel_tolerance``). The models are rerun as
they are: the script works on any set of models (``--models``).
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import REPO, load_average, machine_info, source_fingerprint, write_json

OUT = REPO / "benchmarks" / "results" / "reproducibility.json"
SAFETY = 3.0  # the stated bound is this many times the largest difference measured, rounded up

# Differences seen on real other machines (not emulated), with where they were measured: the bound covers them too.
# A fresh clone on a 2-core AMD EPYC (AVX2, no AVX-512; torch's CPU capability AVX2), the shipped direct-mode
# median seeds on the two held-out conditions of tests/test_shipped_models.py, against the IAE recorded in
# docs/results/learned/results.csv on the machine that trained them (reported with the issue that asked for this
# measurement). Emulating AVX2 here (ATEN_CPU_CAPABILITY=avx2) does not reproduce them: the difference comes from
# code paths that cpuid picks and no variable here switches.
# The same report: the residual and threshold policies and the baseline passed there at a relative
# tolerance of 1e-6; the floor of a group that no emulation moved.
UNMOVED_FLOOR = 1e-6
EXTERNAL_OBSERVATIONS = [
    {"group": "learned_direct", "row": "orv_direct/seed_0 (22 deg / 1.5 kg or 38 deg / 2.1 kg)",
     "iae": 0.0014409800, "recorded_iae": 0.0014412240, "machine": "AMD EPYC, AVX2, 2 cores"},
    {"group": "learned_direct", "row": "mvs_direct/seed_0 (22 deg / 1.5 kg or 38 deg / 2.1 kg)",
     "iae": 0.0019450664, "recorded_iae": 0.0019402898, "machine": "AMD EPYC, AVX2, 2 cores"},
]

GENERIC_NUMBA = {"NUMBA_CPU_NAME": "generic"}
EMULATIONS: dict[str, dict[str, str]] = {
    "native": {},
    "torch_avx2": {"ATEN_CPU_CAPABILITY": "avx2"},
    "torch_default": {"ATEN_CPU_CAPABILITY": "default"},
    "numba_generic": GENERIC_NUMBA,
    "mkl_sse42": {"MKL_ENABLE_INSTRUCTIONS": "SSE4_2", "MKL_CBWR": "COMPATIBLE"},
    "threads_2": {"OMP_NUM_THREADS": "2", "MKL_NUM_THREADS": "2"},
    "all_generic": {"ATEN_CPU_CAPABILITY": "default", **GENERIC_NUMBA, "MKL_ENABLE_INSTRUCTIONS": "SSE4_2",
                    "MKL_CBWR": "COMPATIBLE"},
}

CHILD = r"""
import json, sys, time
spec = json.loads(sys.argv[1])
import torch
from orv_gym import evaluation
from orv_gym.evaluation.conditions import make_grid
conditions = tuple(make_grid(spec["grid"], spec["rises"], spec["masses"]))
policies = [p for root in spec["models"] for p in evaluation.parse_policies(root)]
policies += [evaluation.baseline_spec(version=v) for v in spec["baseline_versions"]]
rows = []
t0 = time.perf_counter()
for policy in policies:
    for valve in policy.valves(["orv", "mvs"]):
        for row in evaluation.run_job(evaluation.Job(policy, valve, conditions)).rows:
            rows.append({"policy": row["policy"], "kind": policy.kind, "version": policy.version,
                         "action_mode": row["action_mode"],
                         "valve": valve, "dtheta_deg": row["dtheta_deg"], "mass_kg": row["mass_kg"],
                         "iae": row["iae"], "efficiency": row.get("efficiency")})
print(json.dumps({"rows": rows, "wall_s": time.perf_counter() - t0,
                  "torch_cpu_capability": torch.backends.cpu.get_cpu_capability()}))
"""


def run_emulation(name: str, variables: dict[str, str], spec: dict) -> dict:
    """One child process under ``variables``; numba in a cache directory of its own when its CPU name is set."""
    with tempfile.TemporaryDirectory(prefix=f"repro-{name}-") as cache:
        env = {k: v for k, v in os.environ.items() if k not in {k for e in EMULATIONS.values() for k in e}}
        env.update(variables)
        env["PYTHONPATH"] = str(REPO)
        if "NUMBA_CPU_NAME" in variables:
            env["NUMBA_CACHE_DIR"] = cache
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-c", CHILD, json.dumps(spec)], cwd=REPO, env=env,
                              capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"emulation {name} failed:\n{proc.stderr[-3000:]}")
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["process_wall_s"] = round(time.perf_counter() - t0, 1)
    return out


def row_key(row: dict) -> str:
    """One row's identity: the baselines of two env versions share a label, so the version is part of it."""
    return f"{row['policy']}|{row['version']}|{row['valve']}|{row['dtheta_deg']}|{row['mass_kg']}"


def compare(native: list[dict], other: list[dict]) -> dict:
    """Relative IAE / efficiency differences of ``other`` against ``native``, by policy kind and action mode."""
    base = {row_key(r): r for r in native}
    assert len(base) == len(native), "two rows of the native run share a key"
    groups: dict[str, dict] = {}
    for r in other:
        b = base[row_key(r)]
        group = "baseline" if r["kind"] == "baseline" else f"learned_{r['action_mode']}"
        g = groups.setdefault(group, {"rows": 0, "bit_identical_rows": 0, "max_rel_iae_diff": 0.0,
                                      "max_rel_efficiency_diff": 0.0, "worst": None})
        g["rows"] += 1
        d_iae = abs(r["iae"] / b["iae"] - 1.0)
        d_eff = (abs(r["efficiency"] / b["efficiency"] - 1.0)
                 if r["efficiency"] and b["efficiency"] else 0.0)
        g["bit_identical_rows"] += int(r["iae"] == b["iae"] and r["efficiency"] == b["efficiency"])
        if d_iae > g["max_rel_iae_diff"]:
            g["max_rel_iae_diff"] = d_iae
            g["worst"] = {"row": row_key(r), "iae": r["iae"], "native_iae": b["iae"]}
        g["max_rel_efficiency_diff"] = max(g["max_rel_efficiency_diff"], d_eff)
    return groups


def round_up_1sig(x: float) -> float:
    """x rounded up to one significant digit (0 stays 0)."""
    if x <= 0:
        return 0.0
    e = math.floor(math.log10(x))
    return float(f"{math.ceil(x / 10 ** e) * 10 ** e:.1g}")


def stated_bounds(emulated_worst: dict[str, float]) -> dict:
    """The stated bounds, per policy kind and overall, from the emulated and the real other-machine differences.

    SAFETY x the largest relative IAE difference of the group, rounded up to one significant digit; a
    group whose rows never moved (bit-identical under every emulation) gets ``UNMOVED_FLOOR``.
    """
    worst = dict(emulated_worst)
    for o in EXTERNAL_OBSERVATIONS:
        worst[o["group"]] = max(worst.get(o["group"], 0.0), abs(o["iae"] / o["recorded_iae"] - 1.0))
    measured = max(worst.values(), default=0.0)
    overall = round_up_1sig(SAFETY * measured)
    bounds = {g: {"rel_iae": round_up_1sig(SAFETY * w) or UNMOVED_FLOOR, "measured_max_rel_iae_diff": w}
              for g, w in worst.items()}
    bounds["all"] = {"rel_iae": overall, "measured_max_rel_iae_diff": measured}
    rule = (f"{SAFETY:g} x the largest relative IAE difference of the group, over every emulation and row and "
            f"the real other-machine observations, rounded up to one significant digit (a group that never "
            f"moved: {UNMOVED_FLOOR:g}, the tolerance those rows were seen to hold on the AVX2 machine)")
    return {"bounds": bounds, "bound_rule": rule}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--models", default="agents/models/*", help="glob of multi-seed model roots (seeds.json)")
    ap.add_argument("--grid", default="test", help="named grid of orv_gym.tasks.GRIDS")
    ap.add_argument("--rises", default="", help="comma list of rises (deg) replacing the grid's")
    ap.add_argument("--masses", default="", help="comma list of tip masses (kg) replacing the grid's")
    ap.add_argument("--baseline-versions", default="v0,v1", help="env versions whose baseline is run")
    ap.add_argument("--emulations", default=",".join(EMULATIONS), help=f"subset of {list(EMULATIONS)}")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--rebound", action="store_true",
                    help="only recompute the stated bounds of an existing --out (after a change of the rule)")
    args = ap.parse_args(argv)
    if args.rebound:
        out = json.loads(args.out.read_text())
        out["external_observations"] = EXTERNAL_OBSERVATIONS
        out.update(stated_bounds(out["max_rel_iae_diff"]))
        write_json(args.out, out)
        print(json.dumps(out["bounds"], indent=1))
        return
    roots = sorted(p for p in glob.glob(str(REPO / args.models) if not os.path.isabs(args.models) else args.models)
                   if (Path(p) / "seeds.json").is_file())
    spec = {"models": roots, "grid": args.grid,
            "rises": [float(v) for v in args.rises.split(",") if v], "masses": [float(v) for v in args.masses.split(",") if v],
            "baseline_versions": [v for v in args.baseline_versions.split(",") if v]}
    names = [n for n in args.emulations.split(",") if n]
    if names[0] != "native":
        names = ["native", *[n for n in names if n != "native"]]
    started = time.perf_counter()
    out: dict = {"machine": machine_info(source=source_fingerprint()), "spec": {**spec, "models": [
        str(Path(r).relative_to(REPO)) if Path(r).is_relative_to(REPO) else r for r in roots]},
        "emulations": {n: EMULATIONS[n] for n in names}, "runs": {}, "differences": {}}
    runs = {}
    for name in names:
        print(f"{name}: {EMULATIONS[name]}", flush=True)
        runs[name] = run_emulation(name, EMULATIONS[name], spec)
        out["runs"][name] = {"wall_s": round(runs[name]["wall_s"], 1), "process_wall_s": runs[name]["process_wall_s"],
                             "torch_cpu_capability": runs[name]["torch_cpu_capability"],
                             "rows": len(runs[name]["rows"]), "load_average": load_average(),
                             "iae_by_row": {row_key(r): r["iae"] for r in runs[name]["rows"]}}
        if name != "native":
            out["differences"][name] = compare(runs["native"]["rows"], runs[name]["rows"])
            for group, g in out["differences"][name].items():
                print(f"  {group:22s} {g['bit_identical_rows']}/{g['rows']} bit-identical, max rel IAE diff "
                      f"{g['max_rel_iae_diff']:.2e}, efficiency {g['max_rel_efficiency_diff']:.2e}", flush=True)
    groups = sorted({g for d in out["differences"].values() for g in d})
    worst = {g: max(d[g]["max_rel_iae_diff"] for d in out["differences"].values() if g in d) for g in groups}
    out["max_rel_iae_diff"] = worst
    out["max_rel_efficiency_diff"] = {g: max(d[g]["max_rel_efficiency_diff"] for d in out["differences"].values()
                                             if g in d) for g in groups}
    out["external_observations"] = EXTERNAL_OBSERVATIONS
    out.update(stated_bounds(worst))
    out["load_average_end"] = load_average()
    out["wall_s"] = round(time.perf_counter() - started, 1)
    write_json(args.out, out)
    for g, b in out["bounds"].items():
        print(f"bound {g:22s} rel IAE {b['rel_iae']:.0e} (measured max {b['measured_max_rel_iae_diff']:.2e})")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
