"""docs/performance.md's measured figures, written from the result files in benchmarks/results/.

    python benchmarks/performance_doc.py           # rewrite the page's generated blocks
    python benchmarks/performance_doc.py --check   # write nothing; exit 1 if a block is stale

Every table and every measured number of the page sits in a block between
``<!-- generated:NAME (python benchmarks/performance_doc.py) -->`` and
``<!-- generated:NAME:end -->``; the text around the blocks is written by hand
and holds no measured number. Rerun a benchmark (``python benchmarks/bench_env.py``,
``agreement.py``, ...), then this script; ``tests/test_performance_doc.py``
fails while the page and the files disagree. A block and the file it is made
from (``BLOCKS``):

* ``step-cost``: ``bench_env.json``; ``accuracy-random``, ``accuracy-smooth``:
  ``agreement.json``; ``cold-start``: ``bench_coldstart.json``;
  ``reproducibility``: ``reproducibility.json``; ``one-simulation``:
  ``bench_sim.json``; ``python-side``: ``bench_overhead.json``; ``batched``:
  ``bench_vector.json``.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"
PAGE = REPO / "docs" / "performance.md"
COMMAND = "python benchmarks/performance_doc.py"
VALVES = ("orv", "mvs")

# the targets the figures are judged against (issues 12 and 28; the files record the ones they were measured for)
ANGLE_TARGET_DEG = 0.01  # smooth commands: largest arm-angle difference at every control instant
IAE_TARGET_REL = 1e-3  # smooth commands: IAE within 0.1 %
# random actions: an episode's largest angle error, its median and max over the episodes (issue 28's; issue 12's
# were 0.3 and 1 deg)
RANDOM_MEDIAN_TARGET_DEG, RANDOM_MAX_TARGET_DEG = 0.1, 0.3
RANDOM_EPISODES_TARGET = 32  # unseen random-action episodes per valve
# cold start (issue 28): a new worker on a filled cache, the first process from an empty one, the compile step
COLD_WORKER_TARGET_S, COLD_FIRST_TARGET_S, COLD_COMPILE_TARGET_S = 2.0, 10.0, 30.0

Data = dict[str, Any]


def _load(name: str) -> Data:
    return json.loads((RESULTS / name).read_text())


def _load_avg(values: Sequence[float] | None) -> str:
    return f"{values[0]:.1f}" if values else "n/a"


def _met(flag: bool) -> str:
    return "**met**" if flag else "**not met**"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + ["| " + " | ".join(r) + " |" for r in rows]


def _span(values: Sequence[float], spec: str) -> str:
    """``a`` or ``a-b`` (the smallest and the largest), each formatted with ``spec``."""
    lo, hi = format(min(values), spec), format(max(values), spec)
    return lo if lo == hi else f"{lo}-{hi}"


# --------------------------------------------------------------------------- step cost (bench_env.json)

# bench_env.py's configurations, in the page's order: key -> what the env is given
STEP_CONFIGS = {
    "direct_random": "direct, uniform random actions",
    "direct_baseline_actions": "direct, the baseline's (smooth) commands",
    "residual_zero_baseline": "residual, zero action (the baseline runs inside)",
    "residual_random": "residual, uniform random actions",
    "threshold_random": "threshold, uniform random actions",
}


def _step_keys(env: Data) -> list[tuple[str, str]]:
    """(configuration, solver variant or '') of every env measurement, the page's order first."""
    found = []
    for key in env:
        valve, _, rest = key.partition("/")
        if valve != "orv" or rest.endswith("_unwrapped"):
            continue
        config, _, variant = rest.partition("/")
        found.append((config, variant))
    order = list(STEP_CONFIGS)
    return sorted(found, key=lambda cv: (order.index(cv[0]) if cv[0] in order else len(order), cv[0], cv[1] != "",
                                         cv[1]))


def step_cost(data: Data) -> str:
    from orv_gym.versions import LATEST_VERSION, VERSIONS

    version = VERSIONS[LATEST_VERSION]
    settings, env, plant = data["settings"], data["env"], data["plant"]
    pendulum = data["pendulum_us_per_step_median"]
    quick = " --quick" if settings.get("quick") else ""
    lines = [
        f"`python benchmarks/bench_env.py{quick}` → `benchmarks/results/bench_env.json` (`gym.make` with its "
        f"default wrappers, 1 ms per step, `Pendulum-v1` measured in the same process; {settings['episodes']} "
        f"episodes x {settings['repeats']} repeats; load average {_load_avg(data['machine']['load_average_start'])} "
        f"at the start, {_load_avg(data.get('load_average_end'))} at the end; Pendulum-v1 {pendulum:.1f} us/step):",
        "",
    ]
    rows = []
    for config, variant in _step_keys(env):
        key = f"{config}/{variant}" if variant else config
        solver = (f"`{variant}` (at {version.solver_substeps} substeps)" if variant else
                  f"`{version.solver_method}` ({LATEST_VERSION} default, {version.solver_substeps} substeps)")
        cells = []
        for valve in VALVES:
            e = env[f"{valve}/{key}"]
            times = "x Pendulum" if valve == "orv" else "x"
            cells.append(f"{e['us_per_step_median']:.1f} us ({e['ratio_to_pendulum']:.1f} {times})")
        substeps = " / ".join(f"{plant[f'{v}/{key}']['mean_substeps_per_step']:.1f}" if f"{v}/{key}" in plant
                              else "n/a" for v in VALVES)
        rows.append([STEP_CONFIGS.get(config, config), solver, *cells, substeps])
    lines += _table(["action mode and actions", "solver", "ORV", "MVS", "substeps / step (plant replay) ORV / MVS"],
                    rows)
    verdicts = []
    for config, target in settings["target"].items():
        met = {v: data["target_met"][f"{v}/{config}"] for v in VALVES}
        ratios = ", ".join(f"{v.upper()} {env[f'{v}/{config}']['ratio_to_pendulum']:.1f} x" for v in VALVES)
        if len(set(met.values())) == 1:
            verdict = f"{_met(met['orv'])} ({ratios})"
        else:
            verdict = ", ".join(f"{v.upper()} {env[f'{v}/{config}']['ratio_to_pendulum']:.1f} x "
                                f"({'met' if met[v] else 'not met'})" for v in VALVES)
        verdicts.append(f"{STEP_CONFIGS.get(config, config)} {target.replace('x', ' x', 1)} — {verdict}")
    lines += ["", "Targets: " + "; ".join(verdicts) + "."]
    scatter = "; ".join(
        f"{v.upper()} " + ", ".join(f"{t:.0f}" for t in env[f"{v}/direct_random"]["us_per_step_all"]) + " us"
        for v in VALVES)
    lines += ["", f"The repeats of random direct actions, one by one: {scatter}."]
    variants = sorted({variant for _, variant in _step_keys(env) if variant})
    for variant in variants:
        key = f"direct_random/{variant}"
        if all(f"{v}/{key}" in env for v in VALVES):
            speedup = [env[f"{v}/{key}"]["us_per_step_median"] / env[f"{v}/direct_random"]["us_per_step_median"]
                       for v in VALVES]
            own = [plant[f"{v}/direct_random"]["mean_substeps_per_step"] for v in VALVES]
            theirs = [plant[f"{v}/{key}"]["mean_substeps_per_step"] for v in VALVES]
            lines.append(f"Under random actions the `{version.solver_method}` loop costs {_span(speedup, '.1f')} x "
                         f"less than `{variant}` and takes {_span(own, '.0f')} substeps per step against "
                         f"{_span(theirs, '.0f')}.")
    return "\n".join(lines)


# --------------------------------------------------------------------------- accuracy (agreement.json)


def _histogram(hist: Data) -> str:
    edges, counts = hist["edges"], hist["counts"]
    parts = []
    for i, count in enumerate(counts):
        if count:
            upper = edges[i + 1]
            parts.append(f">={edges[i]:g}: {count}" if upper == "inf" else f"<{upper:g}: {count}")
    return ", ".join(parts) or "none"


def _method_label(method: str, default: str) -> str:
    return f"`{method}` (default)" if method == default else f"`{method}`"


def accuracy_random(data: Data) -> str:
    section, default = data["random_actions"], data["default_method"]
    rows = []
    for method in data["methods"]:
        for set_name in ("tune", "eval"):
            for valve in VALVES:
                m = section["methods"].get(f"{method}/{set_name}/{valve}")
                if m is None:
                    continue
                d = m["max_angle_err_deg"]
                rows.append([f"{_method_label(method, default)}, {set_name}", valve.upper(), str(d["n"]),
                             f"{d['median']:.3f}", f"{d['percentiles']['p75']:.3f}", f"{d['percentiles']['p90']:.3f}",
                             f"{d['max']:.3f}", _histogram(d["histogram"]), f"{m['substeps_per_step_mean']:.1f}",
                             f"{m['pressure_err_kpa_p99']['median']:.1f} kPa"])
    lines = _table(["loop, seed set", "valve", "episodes", "median", "p75", "p90", "max", "histogram (deg: count)",
                    "substeps / step", "pressure error p99, median episode"], rows)
    counts = section["episodes_per_valve"]
    left_out = section.get("left_out_without_reference", {})
    per_set = "; ".join(f"{s}: " + ", ".join(f"{v.upper()} {counts[s][v]}" for v in VALVES) for s in counts)
    missing = sum(len(v) for v in left_out.values())
    enough = all(counts["eval"][v] >= RANDOM_EPISODES_TARGET for v in VALVES)
    wall = section.get("reference_wall_s")
    wall_text = (f" A reference episode took {wall['min'] / 60:.1f}-{wall['max'] / 60:.1f} min of one core "
                 f"(median {wall['median'] / 60:.1f} min)." if wall else "")
    defaults = {v: section["methods"][f"{default}/eval/{v}"]["max_angle_err_deg"] for v in VALVES}
    within = all(d["median"] <= RANDOM_MEDIAN_TARGET_DEG and d["max"] <= RANDOM_MAX_TARGET_DEG
                 for d in defaults.values())
    lines += [
        "",
        f"Episodes with a Radau reference, per seed set and valve: {per_set} ({missing} episodes of the seed sets "
        f"left out for want of a reference; `episodes_per_valve` and `left_out_without_reference` in the file). "
        f"The target's terms (>= {RANDOM_EPISODES_TARGET} unseen episodes per valve): {_met(enough)}.{wall_text} "
        f"On the evaluation episodes the default's largest episode error is "
        + " and ".join(f"{defaults[v]['max']:.3f} deg ({v.upper()})" for v in VALVES)
        + f"; against the targets (median <= {RANDOM_MEDIAN_TARGET_DEG:g} deg, max <= {RANDOM_MAX_TARGET_DEG:g} deg) "
        f"on those episodes: {_met(within)}.",
    ]
    return "\n".join(lines)


def accuracy_smooth(data: Data) -> str:
    from orv_gym.versions import VERSIONS

    version = VERSIONS[data["env_version"]]
    smooth, default = data["smooth"], data["default_method"]
    rows = []
    for method, cases in smooth.items():
        for r in cases:
            rows.append([f"`{method}`", f"{r['valve'].upper()} {r['rise_deg']:.0f} deg / {r['tip_mass_kg']:g} kg",
                         f"{r['max_angle_diff_deg']:.4f} deg", f"{r['iae_rel_diff'] * 100:+.3f} %",
                         "yes" if r["same_recruitment_instants"] else "no", f"{r['fast_substeps_per_step']:.1f}"])
    lines = _table(["loop", "case", "max angle difference", "IAE difference", "same recruitment instants",
                    "substeps / step"], rows)
    variants = [f"`{m}`: `solver_substeps={m.split('@')[1]}`" for m in smooth if "@" in m]
    variants += [f"`{m}`: `solver_tolerance={m.split('~')[1]}`" for m in smooth if "~" in m]
    others = [f"`{m}` at the same {version.solver_substeps} substeps" for m in smooth
              if "@" not in m and "~" not in m and m != default]
    lines += ["", f"(`{default}` is the `{data['env_version']}` default at its {version.solver_substeps} substeps per "
              f"1 ms; " + "; ".join(others + variants) + f". Load average "
              f"{_load_avg(data['machine']['load_average_start'])} at the start, "
              f"{_load_avg(data.get('load_average_end'))} at the end.)"]
    worst_angle = max(r["max_angle_diff_deg"] for r in smooth[default])
    worst_iae = max(abs(r["iae_rel_diff"]) for r in smooth[default])
    met = worst_angle <= ANGLE_TARGET_DEG and worst_iae <= IAE_TARGET_REL
    valves = list(dict.fromkeys(r["valve"].upper() for r in smooth[default]))
    lines.append(f"Against the targets (angle <= {ANGLE_TARGET_DEG:g} deg at every instant, IAE within "
                 f"{IAE_TARGET_REL * 100:g} %): the default reaches {worst_angle:.4f} deg and {worst_iae * 100:.3f} % "
                 f"at worst — {_met(met)} ({', '.join(valves)}).")
    return "\n".join(lines)


# --------------------------------------------------------------------------- cold start (bench_coldstart.json)


def cold_start(data: Data) -> str:
    cold, warm, after = data["cold"], data["warm"], data["after_precompile"]
    lines = [f"`python benchmarks/bench_coldstart.py` → `benchmarks/results/bench_coldstart.json` (empty numba "
             f"caches, `{data['env_id']}`; load average {_load_avg(data['machine']['load_average_start'])} at the "
             f"start, {_load_avg(data.get('load_average_end'))} at the end):", ""]
    rows = [
        ["first process, no compile step (numba compiles): import / make / reset / first step",
         f"{cold['import_s']:.1f} / {cold['make_s']:.1f} / {cold['reset_s']:.1f} / {cold['first_step_s']:.1f} s, "
         f"total {cold['total_s']:.1f} s"],
        ["second process on that cache (a new worker)", f"{warm['total_s']:.1f} s"],
        ["the install's compile step, `python -m orv_gym.precompile` on an empty cache",
         f"{data['precompile']['wall_s']:.1f} s"],
        ["first process after it", f"{after['total_s']:.1f} s"],
    ]
    rows += [[f"`{name}`", f"{pool['total_s']:.1f} s"] for name, pool in data.get("subproc_pools", {}).items()]
    lines += _table(["what", "wall time"], rows)
    top = [c for c in cold.get("top_level_compiles", []) if c.get("depth", 0) == 0 and c["s"] >= 1.0]
    if top:
        lines += ["", "Where the first process's time goes (top-level compilations of at least 1 s, nested ones "
                  "inside): " + ", ".join(f"{c['function'].rsplit('.', 1)[-1]} {c['s']:.0f} s" for c in top) + "."]
    lines.append(f"Functions compiled: {cold['n_compiled_functions']} in the first process, "
                 f"{warm['n_compiled_functions']} in the second, {after['n_compiled_functions']} after the compile "
                 f"step.")
    before = data.get("before")
    if before and "cold" in before and "precompile" in before:
        lines.append(f"CPU seconds, this code against the `--before` tree (`{before.get('root', '?')}`) in the same "
                     f"run: the first process {cold['process_cpu_s']:.1f} s against "
                     f"{before['cold']['process_cpu_s']:.1f} s, the compile step {data['precompile']['cpu_s']:.1f} s "
                     f"against {before['precompile']['cpu_s']:.1f} s.")
    checks = [("a new worker on a filled cache", warm["process_wall_s"], COLD_WORKER_TARGET_S),
              ("the first process from an empty cache, in CPU time", cold["process_cpu_s"], COLD_FIRST_TARGET_S),
              ("the install's compile step, in CPU time", data["precompile"]["cpu_s"], COLD_COMPILE_TARGET_S)]
    lines.append("Against the targets for an idle 2-core machine: " + "; ".join(
        f"{what} within {target:g} s — {_met(value <= target)} ({value:.1f} s)" for what, value, target in checks)
        + ".")
    return "\n".join(lines)


def nrt(data: Data) -> str:
    """profile_step.json's nrt_comparison: the loop with and without numba's reference counting."""
    c = data["nrt_comparison"]
    rows = [[v.upper(), f"{c[v]['us_per_control_step_with_nrt']:.1f} us", f"{c[v]['us_per_control_step_without_nrt']:.1f} us",
             f"{100 * c[v]['time_saved_fraction']:.0f} %", "yes" if c[v]["same_final_state"] else "**no**"]
            for v in VALVES]
    lines = ["`python benchmarks/profile_step.py --nrt` → `benchmarks/results/profile_step.json` (`nrt_comparison`: "
             "the compiled loop of section 1, timed in fresh processes on their own numba caches, with the counts "
             "once and without them twice, the faster kept; load average "
             f"{_load_avg(data.get('load_average_start'))} at the start):", ""]
    lines += _table(["valve", "control step with the counts", "without", "time saved", "same final state"], rows)
    cg = data.get("callgrind", {})
    if all(v in cg for v in VALVES):
        lines += ["", "Instructions per try of a substep now (callgrind): " + ", ".join(
            f"{v.upper()} {cg[v]['instructions_per_try']:,}" for v in VALVES) + "."]
    return "\n".join(lines)


# --------------------------------------------------------------------------- reproducibility (reproducibility.json)

REPRO_GROUPS = (("baseline", "baseline"), ("learned_threshold", "learned, threshold"),
                ("learned_residual", "learned, residual"), ("learned_direct", "learned, direct"))


def reproducibility(data: Data) -> str:
    policies = {row.split("|")[0] for row in data["runs"]["native"]["iae_by_row"]}
    seeds = sorted(p for p in policies if not p.startswith("baseline"))
    spec = data["spec"]
    lines = [f"The run covered {len(seeds)} trained seeds of {len(spec['models'])} model groups and the baseline of "
             f"the env versions {', '.join(spec['baseline_versions'])}, on rises "
             f"{' and '.join(f'{r:g}' for r in spec['rises'])} deg x tip masses "
             f"{' and '.join(f'{m:g}' for m in spec['masses'])} kg. Largest relative IAE difference to the native run "
             f"(rows bit-identical to it):", ""]
    rows = []
    for emulation, variables in data["emulations"].items():
        if emulation == "native":
            continue
        diffs = data["differences"][emulation]
        cells = [f"{diffs[g]['max_rel_iae_diff']:.1e} ({diffs[g]['bit_identical_rows']}/{diffs[g]['rows']} bit-equal)"
                 if g in diffs else "n/a" for g, _ in REPRO_GROUPS]
        rows.append([emulation, ", ".join(f"`{k}={v}`" for k, v in variables.items()) or "none", *cells])
    lines += _table(["emulation", "variables", *(label for _, label in REPRO_GROUPS)], rows)
    largest = max(data["max_rel_iae_diff"].values())
    observed = []
    for o in data.get("external_observations", []):
        observed.append(f"{abs(o['iae'] - o['recorded_iae']) / o['recorded_iae']:.1e} ({o['row']})")
    machines = sorted({o["machine"] for o in data.get("external_observations", [])})
    lines += ["", f"The largest difference under emulation: {largest * 100:.0f} % of the IAE."]
    if observed:
        lines.append(f"On a real other machine ({', '.join(machines)}) the rows moved by {', '.join(observed)} "
                     f"(`EXTERNAL_OBSERVATIONS` in the script).")
    bounds = ", ".join(f"{g} {b['rel_iae']:.0e}" for g, b in data["bounds"].items())
    lines.append(f"The stated bounds ({data['bound_rule']}): {bounds}.")
    return "\n".join(lines)


# --------------------------------------------------------------------------- one simulation (bench_sim.json)


def one_simulation(data: Data) -> str:
    ref, grid, first = data["reference_case"], data["grid"], data["first_call"]
    solver = data["settings"]["solver_params"]
    lines = [f"Measured by `python benchmarks/bench_sim.py` (numbers in `benchmarks/results/bench_sim.json`; "
             f"{solver['substeps']} substeps per {solver['control_dt_s'] * 1e3:g} ms control step):", ""]

    def per_valve(get: Callable[[Data], str]) -> list[str]:
        return [get(ref[v]) for v in VALVES]

    warm = statistics.median(r["first_call_s"] for r in first["default_cache"])
    cold = max(r["first_call_s"] for r in first["empty_private_cache"])
    rows = [
        ["plant step, fast path (`FastIntegrator.advance`)",
         *per_valve(lambda r: f"{r['plant_step']['us_per_step_median']:.1f} us")],
        ["closed loop with the baseline controller (`simulate_arm`)",
         *per_valve(lambda r: f"{r['closed_loop']['us_per_step_median']:.1f} us")],
        ["substeps per control step (mean)", *per_valve(lambda r: f"{r['plant_step']['mean_substeps_per_step']:.1f}")],
        ["reference path (scipy Radau, rtol 1e-9)",
         *per_valve(lambda r: f"{r['reference_path']['us_per_step'] / 1e3:.1f} ms")],
        [f"whole condition grid, {grid['tasks_per_valve']} tasks x {len(VALVES)} valves",
         f"{grid['wall_s_median']:.2f} s ({grid['us_per_step_median']:.1f} us/step, "
         f"{grid['sim_s_per_wall_s_median']:.0f} simulated s per wall s)", ""],
        ["first call in a new process (numba cache warm / cold)", f"{warm:.1f} s / {cold:.1f} s", ""],
    ]
    lines += _table(["what (reference case, 500 steps of 1 ms)", "ORV", "MVS"], rows)
    target = data["settings"]["target_us_per_step"]
    met = all(data["target_met"][f"{v}_plant_step"] for v in VALVES)
    worst = max(ref[v]["plant_step"]["us_per_step_median"] for v in VALVES)
    load = ref["orv"].get("load_average_before") or data["machine"]["load_average_start"]
    lines += ["", f"Target: one plant control step in at most {target:g} us — {_met(met)} (at worst {worst:.1f} us; "
              f"load average {_load_avg(load)} during the run, recorded in the JSON). The file's verdicts: "
              + "; ".join(data.get("verdicts", [])) + "."]
    return "\n".join(lines)


# --------------------------------------------------------------------------- the Python side (bench_overhead.json)

OVERHEAD_ROWS = (
    ("call_unboxing_us", "unboxing the compiled step's arguments", "us"),
    ("empty_call_us", "a step call that runs no physics", "us"),
    ("info_us", "the info dict", "us"),
    ("python_us", "the rest of the Python side (validation, bookkeeping, reward, info)", "us"),
    ("kernel_us", "the compiled step", "us"),
    ("wrapped_over_pendulum", "the wrapped step, over Pendulum-v1's", "x"),
)


def python_side(data: Data) -> str:
    before, after = data["before"], data["after"]
    lines = [f"`python benchmarks/bench_overhead.py --before <old checkout>` → `benchmarks/results/bench_overhead.json` "
             f"(the old code and the new measured alternately in one run, ORV direct mode, medians of "
             f"{data['rounds']} rounds of {data['steps']} steps, load average "
             f"{_load_avg(data.get('load_average_start'))} at the start, {_load_avg(data.get('load_average_end'))} "
             f"at the end; the new code at `{data['git_head'][:7]}`):", ""]
    rows = []
    for key, label, unit in OVERHEAD_ROWS:
        spec = ".2f"
        rows.append([label, f"{before[key]:{spec}} {unit}", f"{after[key]:{spec}} {unit}"])
    lines += _table(["per step", "before", "after"], rows)
    return "\n".join(lines)


# --------------------------------------------------------------------------- batched envs (bench_vector.json)


def batched(data: Data) -> str:
    target = data["settings"]["target"]
    lines = [f"`python benchmarks/bench_vector.py` → `benchmarks/results/bench_vector.json`, at N = "
             f"{target['num_envs']} (load average {_load_avg(data.get('env_load_average_before'))} before the "
             f"section):", ""]
    lines += [f"* {v}" for v in data.get("verdicts", [])]
    if data.get("verdict_notes"):
        lines += [""] + [f"* {v}" for v in data["verdict_notes"]]
    rows = [r for r in data.get("threshold", {}).get("rows", []) if r["num_envs"] == target["num_envs"]]
    if rows:
        lines += ["", "The `threshold` section at N = {}: ".format(target["num_envs"]) + "; ".join(
            f"{r['case']}: the parallel kernel {r['parallel_over_serial']:.2f}x the serial one "
            f"({r['parallel_env_steps_per_s']:,.0f} env-steps/s)" for r in rows) + "."]
    return "\n".join(lines)


# --------------------------------------------------------------------------- the page

#: block name -> (renderer, the result file it reads)
BLOCKS: dict[str, tuple[Callable[[Data], str], str]] = {
    "step-cost": (step_cost, "bench_env.json"),
    "accuracy-random": (accuracy_random, "agreement.json"),
    "accuracy-smooth": (accuracy_smooth, "agreement.json"),
    "cold-start": (cold_start, "bench_coldstart.json"),
    "reproducibility": (reproducibility, "reproducibility.json"),
    "one-simulation": (one_simulation, "bench_sim.json"),
    "python-side": (python_side, "bench_overhead.json"),
    "batched": (batched, "bench_vector.json"),
    "nrt": (nrt, "profile_step.json"),
}


class PageError(ValueError):
    """The page lacks a block's markers, or has them twice or out of order."""


def start_marker(name: str) -> str:
    return f"<!-- generated:{name} ({COMMAND}) -->"


def end_marker(name: str) -> str:
    return f"<!-- generated:{name}:end -->"


def render(name: str, results: Path = RESULTS) -> str:
    """Block ``name``'s Markdown from its result file in ``results``."""
    function, file = BLOCKS[name]
    return function(json.loads((results / file).read_text()))


def regenerate(page: str, results: Path = RESULTS) -> str:
    """``page`` with every block rewritten from the result files."""
    for name in BLOCKS:
        start, end = start_marker(name), end_marker(name)
        if page.count(start) != 1 or page.count(end) != 1 or page.index(start) > page.index(end):
            raise PageError(f"the page needs one '{start}' followed by one '{end}'")
        head, rest = page.split(start, 1)
        _, tail = rest.split(end, 1)
        page = f"{head}{start}\n{render(name, results)}\n{end}{tail}"
    stray = set(re.findall(r"<!-- generated:([\w-]+)", page)) - set(BLOCKS)
    if stray:
        raise PageError(f"the page has blocks no renderer writes: {sorted(stray)}")
    return page


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--page", type=Path, default=PAGE, help="the page to rewrite (default: %(default)s)")
    parser.add_argument("--results", type=Path, default=RESULTS, help="the result files' folder")
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if the page is stale")
    args = parser.parse_args(argv)
    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))  # orv_gym.versions, for the solver names of the tables
    old = args.page.read_text()
    try:
        new = regenerate(old, args.results)
    except (PageError, FileNotFoundError, KeyError) as exc:
        print(f"performance_doc: error: {exc!r}", file=sys.stderr)
        return 2
    if args.check:
        if new != old:
            print(f"{args.page} is stale: run `{COMMAND}`", file=sys.stderr)
            return 1
        print(f"{args.page} is current")
        return 0
    if new != old:
        from orv_gym.atomic_files import atomic_write_text

        atomic_write_text(args.page, new)
        print(f"wrote {args.page}")
    else:
        print(f"{args.page} is current")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
