"""Command line ``orv-evaluate`` / ``python evaluate.py``: the baseline and trained policies over the condition grid.

    orv-evaluate                                    # baselines ORV + MVS (k_th = 1), paper grid
    orv-evaluate --policies baseline,runs/orv_sac_s0 --plots
    orv-evaluate --grid reference --kth 1,0.9,0.8 --valves mvs
    orv-evaluate --dtheta 20 30 --mass 2.2 --out /tmp/eval
    orv-evaluate --study paper                      # the study's parametric studies -> results/reproduction.md
    orv-evaluate --study paper --update-docs        # ... -> docs/reproduction.md and docs/figures/ (tracked)
    orv-evaluate --grid fine --backend ray          # the episodes as Ray tasks (same results; orv_gym.sweeps)
    orv-evaluate --policies runs/mvs_seeds --grid test --frontier   # against the baseline's whole k_th frontier
    orv-evaluate --units 3 --mass 2.5 3.5 4.5 --frontier-kth 0.4:1:0.05   # a bundle of three, a coarser sweep

Every policy goes through the same environment roll-out and the same metric
code (orv_gym.evaluation). Outputs in --out: results.csv (one row per
policy x valve x condition), summary.md, over_seeds.json (multi-seed roots),
with --frontier frontier.json and one frontier_<valve>.png per valve, and
with --plots further PNG figures.
Every policy and path is checked (models loaded) before anything is written;
a bad one is a one-line `error:` on stderr with exit code 2.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from .. import evaluation
from ..atomic_files import atomic_write_text
from ..envs.base import ROBUST_OBS_NOISE, ROBUST_RANDOMIZE
from ..envs.faults import NAMED_SCENARIOS
from ..evaluation.frontier import FRONTIER_EXPERIMENT, FRONTIER_KTH_SWEEP, parse_kth_sweep, valve_frontiers
from ..params import CONTROLLER_LAWS, LPM
from ..plotting import plot_frontier, plot_learning_curves, write_plots
from ..sweeps import SweepError, backend, evaluate_ray
from ..sweeps.evaluate_ray import without_backend_flags  # imports no Ray (only its run_jobs does)
from ..tasks import KTH_SWEEP, QN_SWEEP_LPM
from ..yardsticks.normalized import bound_returns, group_yardstick_scores, normalized_section
from .arguments import integer


def _number_list(text: str) -> list[float]:
    values = []
    for part in text.replace(",", " ").split():
        try:
            v = float(part)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected numbers, got {part!r}") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"must be finite and > 0, got {part!r}")
        values.append(v)
    return values


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policies", default="baseline",
                   help="comma list: baseline, baseline:kth=K, baseline:controller=study[,kth=K] (the study's "
                        "printed law; default the corrected law), run folders or model .zip files (default "
                        "baseline); the corrected k_th = 1 baseline is always added as the reference of the ratios")
    p.add_argument("--valves", default="orv,mvs", help="comma list of orv, mvs (default both)")
    p.add_argument("--grid", choices=sorted(evaluation.GRIDS), default="paper",
                   help="reference: 20 deg / 2.2 kg; paper: the study's 6 rises x 4 masses (default); benchmark: "
                        "6 rises x 1.4..2.2 kg, the envs' default task distribution; fine: 11 x 7; test: the held-out "
                        "5 rises x 4 masses of the learned-control results; benchmark_units3, test_units3: the same "
                        "for bundles of three (--units 3; orv_gym.tasks)")
    p.add_argument("--dtheta", type=_number_list, nargs="+", metavar="DEG", help="rises (replace the grid's)")
    p.add_argument("--mass", type=_number_list, nargs="+", metavar="KG", help="tip masses (replace the grid's)")
    p.add_argument("--conditions", type=Path, metavar="JSON",
                   help="a file of (rise, mass) pairs, [[deg, kg], ...] or {\"conditions\": [...]}, evaluated "
                        "instead of a grid (e.g. the generalization draw, "
                        "docs/results/yardsticks/conditions_generalization_n2.json)")
    p.add_argument("--kth", type=_number_list, nargs="+", metavar="K",
                   help="k_th values for the baseline (each in (0, 1]); with --study paper default: the study's sweep")
    p.add_argument("--reference-kth", nargs="+", metavar="VALVE=K", default=None,
                   help="the reference of the IAE ratios per valve: the corrected baseline with this k_th, e.g. "
                        "orv=1.0 mvs=0.5 (the best fixed k_th of a search; default k_th = 1 for both); it is "
                        "evaluated too")
    p.add_argument("--env-version", default=None, metavar="vN",
                   help="env dynamics version of the baselines (orv_gym.versions; default: the trained policies' "
                        "version, else the latest)")
    p.add_argument("--units", type=integer(2, evaluation.MAX_UNITS), default=None, metavar="N",
                   help="muscles in the bundle for the baselines (default: the trained policies' units env kwarg, "
                        "else 2; every policy must have the same)")
    p.add_argument("--frontier", action="store_true",
                   help="also run the corrected baseline over a k_th sweep on the same conditions and judge every "
                        "learned policy against its (mean IAE, mean efficiency) frontier: IAE at matched efficiency, "
                        "efficiency at matched IAE, dominance (docs/model.md section 13); writes frontier.json and "
                        f"frontier_<valve>.png. Default sweep: {len(FRONTIER_KTH_SWEEP)} k_th values, 0.4..1 in "
                        "steps of 0.01 with 0.995, 0.999, 0.3 and 0.2; on the 20-condition test grid 2600 more "
                        "episodes, 6-7 minutes of one core on the shared 2-core machine "
                        "(benchmarks/results/frontier_interpolation.json)")
    p.add_argument("--frontier-kth", default=None, metavar="SWEEP",
                   help="the frontier's k_th sweep (implies --frontier): START:STOP:STEP ranges and/or values, e.g. "
                        "0.4:1:0.05,0.99")
    p.add_argument("--bound", type=Path, default=None, metavar="BOUND_JSON",
                   help="the per-task bound (benchmarks/bound.py's bound_<part>.json): adds to over_seeds.json and "
                        "summary.md each seed group's normalized scores, the share of the gap from the best global "
                        "k_th and from the per-task table (a baseline:kth=table policy) to the bound that it closes "
                        "(needs --frontier for the global k_th; orv_gym.yardsticks.normalized)")
    p.add_argument("--episodes", type=integer(1), default=1, help="episodes per condition, averaged (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode's reset (default 0)")
    p.add_argument("--workers", type=integer(1), default=os.cpu_count() or 1,
                   help=f"processes (default: every core, {os.cpu_count()})")
    p.add_argument("--out", default="results", help="output folder (default results/)")
    p.add_argument("--plots", action="store_true", help="also write PNG figures into --out")
    p.add_argument("--keep-randomization", action="store_true",
                   help="keep a run's obs_noise / randomize env kwargs (default: removed, nominal plant for all)")
    p.add_argument("--faults", default=None,
                   help="comma list of fault scenarios (orv_gym.envs.faults.NAMED_SCENARIOS, e.g. "
                        "burst_unit1,burst_unit1_noskip) to run every policy on as well; 'skip' variants let the "
                        "MVS baseline take the failed unit out of its order, the ORV cannot")
    p.add_argument("--randomized-plants", type=integer(0), default=0, metavar="N",
                   help="also run every policy on N randomized plants per condition (episodes with seeds --seed..: "
                        "orv_gym.envs.base.ROBUST_RANDOMIZE and ROBUST_OBS_NOISE, what robust policies train with)")
    p.add_argument("--study", choices=["paper"],
                   help="paper: the study's parametric studies with the baseline, both controller laws")
    p.add_argument("--docs", default=None,
                   help="with --study: folder for reproduction.md and figures/ (default: --out)")
    p.add_argument("--update-docs", action="store_true",
                   help="with --study: write reproduction.md and figures/ into docs/ (the tracked files)")
    p.add_argument("--no-progress", action="store_true", help="no progress counter on stderr")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local: process pool on this machine (default); ray: the jobs as Ray tasks (same results)")
    p.add_argument("--ray-address", default=None,
                   help="with --backend ray: cluster to join (default: RAY_ADDRESS, else an embedded local Ray)")
    return p


def _flat(lists):
    return [v for part in (lists or []) for v in part] or None


def _check_out(parser: argparse.ArgumentParser, out: Path, what: str = "--out") -> None:
    if out.exists() and not out.is_dir():
        parser.error(f"{what} {str(out)!r} exists and is not a directory")
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not os.access(probe, os.W_OK):
        parser.error(f"{what} {str(out)!r}: {str(probe)!r} is not writable")


def resolve_policies(parser, args, conditions, valves, study: bool):
    """Parse and check every policy (models loaded once) before anything runs or is written."""
    try:
        specs = evaluation.parse_policies(args.policies)
    except evaluation.EvaluationError as exc:
        parser.error(str(exc))
    kths = _flat(args.kth)
    if study and kths is None:
        kths = list(KTH_SWEEP)
    notes = []
    if study and any(s.kind != "baseline" for s in specs):
        parser.error("--study paper runs the baseline controller only; give no trained models with it")
    baselines = [s for s in specs if s.kind == "baseline"]
    learned = [s for s in specs if s.kind == "learned"]
    tables = [s for s in specs if s.kind == "table"]
    # (controller law, k_th) of every baseline; --study paper runs both laws
    pairs: set[tuple[str, float]] = set()
    laws = CONTROLLER_LAWS if study else None
    for s in baselines:
        for law in laws or (s.controller,):
            if s.kth == 1.0 and kths:
                pairs.update((law, k) for k in kths)  # plain `baseline` expands to every --kth value
            else:
                pairs.add((law, s.kth))
    references = reference_kths(parser, args.reference_kth, valves)
    try:
        version = evaluation.env_version_of(learned, args.env_version)
        units = evaluation.units_of(learned, args.units)
    except evaluation.EvaluationError as exc:
        parser.error(str(exc))
    if ("corrected", 1.0) not in pairs:
        notes.append("added the k_th = 1 baseline (corrected law): the default reference of the IAE ratios")
    pairs.add(("corrected", 1.0))
    pairs.update(("corrected", k) for k in references.values())
    try:
        baselines = [evaluation.baseline_spec(k, law, version, units) for law, k in
                     sorted(pairs, key=lambda p: (CONTROLLER_LAWS.index(p[0]), -p[1]))]
    except evaluation.EvaluationError as exc:
        parser.error(f"--kth: {exc}")
    # a k_th table runs on the table's env version and bundle size (its file is checked against them)
    tables = [replace(s, version=version, units=units) for s in tables]
    specs = evaluation.unique_labels(baselines + tables + learned)
    checked = []
    for s in specs:
        try:
            use = evaluation.check_policy(s, valves, conditions, args.keep_randomization)
        except evaluation.EvaluationError as exc:
            parser.error(str(exc))
        skipped = [v for v in valves if v not in use]
        if skipped:
            group = evaluation.group_of(s.label)
            name = f"{group[0]} (every seed)" if group else s.label
            note = (f"{name} ({s.env_id}) evaluated on {', '.join(use) or 'no requested valve'} only; "
                    f"skipped {', '.join(v.upper() for v in skipped)}")
            if note not in notes:  # one note for all the seeds of a multi-seed root
                notes.append(note)
        if use:
            checked.append((s, use))
    return checked, notes, {v: evaluation.baseline_spec(k, version=version).label for v, k in references.items()}, \
        version


def frontier_specs(parser, args, checked, conditions, valves):
    """The sweep's baseline specs (same env version and bundle as the table's), minus the k_th already evaluated."""
    try:
        sweep = parse_kth_sweep(args.frontier_kth) if args.frontier_kth else list(FRONTIER_KTH_SWEEP)
    except ValueError as exc:
        parser.error(f"--frontier-kth: {exc}")
    base = next(s for s, _ in checked if s.kind == "baseline")  # the k_th = 1 reference is always there
    have = {s.kth for s, _ in checked if s.kind == "baseline" and s.controller == "corrected"}
    specs = [evaluation.baseline_spec(k, version=base.version, units=base.units) for k in sweep if k not in have]
    if specs:  # builds the envs once (a bad plant setting fails here, before anything is written)
        try:
            evaluation.check_policy(specs[0], valves, conditions)
        except evaluation.EvaluationError as exc:
            parser.error(str(exc))
    return sweep, [(s, valves) for s in specs]


RANDOMIZED = "randomized"  # the experiment name of --randomized-plants rows


def learning_curves(specs) -> dict[str, list]:
    """Per multi-seed group (and per single run): the seeds' validation-IAE curves from their run folders."""
    from ..training import read_tracking  # imports torch and SB3 (2 s): only with --plots and a learned policy

    curves: dict[str, list] = {}
    for spec, _valves in specs:
        if spec.kind != "learned" or spec.model_path is None:
            continue
        curve = read_tracking(Path(spec.model_path).parent)
        if curve is not None:
            group = evaluation.group_of(spec.label)
            curves.setdefault(group[0] if group else spec.label, []).append(curve)
    return curves


def reference_kths(parser, items: Sequence[str] | None, valves: Sequence[str]) -> dict[str, float]:
    """``--reference-kth orv=1.0 mvs=0.5`` -> {valve: k_th}; a one-line error naming a bad item."""
    out: dict[str, float] = {}
    for item in items or []:
        valve, sep, value = item.partition("=")
        valve = valve.strip().lower()
        if not sep or valve not in evaluation.VALVES:
            parser.error(f"--reference-kth {item!r}: expected VALVE=K with VALVE one of {', '.join(evaluation.VALVES)}")
        try:
            kth = float(value)
            evaluation.baseline_spec(kth)
        except (ValueError, evaluation.EvaluationError):
            parser.error(f"--reference-kth {item!r}: k_th must be a number in (0, 1]")
        out[valve] = kth
    return {v: k for v, k in out.items() if v in valves}


@dataclass
class Request:
    """Step 1a: what the command line asks for, checked (a bad value has already exited 2)."""

    args: argparse.Namespace
    command: str  # the command as summary.md and the JSON files record it (no backend flags)
    valves: list[str]
    conditions: list[evaluation.Condition]
    out: Path
    study: bool  # --study paper
    docs: Path  # where --study writes reproduction.md and figures/
    fault_names: list[str]
    frontier: bool
    bound_records: list[dict[str, Any]] | None = None  # --bound's records (orv_gym.yardsticks.bound)


@dataclass
class Plan:
    """Step 1b: the checked policies (models loaded once) and the frontier's sweep."""

    specs: list[tuple[evaluation.PolicySpec, list[str]]]  # (policy, the valves it runs on)
    notes: list[str]
    references: dict[str, str]  # valve -> the label of the reference policy of the ratios
    version: str  # the env version the baselines run on
    sweep: list[float] = field(default_factory=list)  # the frontier's k_th values (empty without --frontier)
    sweep_specs: list[tuple[evaluation.PolicySpec, list[str]]] = field(default_factory=list)


@dataclass
class Outcome:
    """Step 3: the rows and trajectories of every job, and the statistics made of them."""

    rows: list[dict[str, Any]]
    trajectories: list[dict[str, Any]]
    grid_rows: list[dict[str, Any]]
    grid_traj: list[dict[str, Any]]
    frontier_source: list[dict[str, Any]] | None  # the corrected baselines the frontiers are built from
    frontiers: dict[str, evaluation.Frontier] | None
    groups: list[dict[str, Any]]  # the over-seeds statistics (orv_gym.evaluation.over_seeds)
    run_s: float  # wall time up to the end of the roll-outs
    yardsticks: dict[str, Any] | None = None  # with --bound: per valve, the groups' normalized scores


def read_request(parser: argparse.ArgumentParser, args: argparse.Namespace,
                 argv: Sequence[str] | None) -> Request:
    """1a. The valves, conditions and output folders; any error exits 2 before anything is written."""
    command = "python evaluate.py " + " ".join(
        shlex.quote(a) for a in without_backend_flags(argv if argv is not None else sys.argv[1:]))
    valves = [v.strip().lower() for v in args.valves.split(",") if v.strip()]
    bad = [v for v in valves if v not in evaluation.VALVES]
    if bad or not valves:
        parser.error(f"--valves: expected a comma list of {', '.join(evaluation.VALVES)}, got {args.valves!r}")
    valves = list(dict.fromkeys(valves))
    if args.conditions is not None and (args.dtheta or args.mass):
        parser.error("--conditions replaces the grid: give it without --dtheta / --mass")
    try:
        conditions = (evaluation.read_conditions_file(args.conditions) if args.conditions is not None
                      else evaluation.make_grid(args.grid, _flat(args.dtheta), _flat(args.mass)))
    except evaluation.EvaluationError as exc:
        parser.error(str(exc))
    out = Path(args.out)
    _check_out(parser, out)
    study = args.study == "paper"
    if (args.docs or args.update_docs) and not study:
        parser.error("--docs and --update-docs go with --study paper")
    if args.docs and args.update_docs and Path(args.docs) != Path("docs"):
        parser.error(f"--update-docs writes docs/; --docs {args.docs!r} names another folder: give one of them")
    docs = Path(args.docs) if args.docs else (Path("docs") if args.update_docs else out)
    if study:
        _check_out(parser, docs, "--docs")
    fault_names = [f.strip() for f in (args.faults or "").split(",") if f.strip()]
    unknown = [f for f in fault_names if f not in NAMED_SCENARIOS]
    if unknown:
        parser.error(f"--faults: unknown scenario(s) {unknown}; known: {sorted(NAMED_SCENARIOS)}")
    if study and args.units not in (None, 2):
        parser.error("--study paper reproduces the study's bundle of two muscles: give no --units")
    frontier = args.frontier or args.frontier_kth is not None
    bound_records = None
    if args.bound is not None:
        if study or not frontier:
            parser.error("--bound scores the seed groups against the best global k_th: it goes with --frontier")
        bound_records = read_bound_records(parser, args.bound)
    return Request(args, command, valves, conditions, out, study, docs, fault_names, frontier=frontier,
                   bound_records=bound_records)


def read_bound_records(parser: argparse.ArgumentParser, path: Path) -> list[dict[str, Any]]:
    """The records of a bound file (benchmarks/bound.py); a one-line error for a missing or malformed one."""
    try:
        data = json.loads(Path(path).read_text())
        records = data["records"]
        for r in records:
            for key in ("valve", "units", "class", "reward_energy", "dtheta_deg", "mass_kg", "return"):
                if key not in r:
                    raise KeyError(key)
            if not math.isfinite(float(r["return"])):
                raise ValueError(f"a non-finite return at {r['valve']} {r['dtheta_deg']}/{r['mass_kg']}")
    except FileNotFoundError:
        parser.error(f"--bound: no file {str(path)!r}")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        parser.error(f"--bound {str(path)!r} is not a bound file (benchmarks/bound.py): {type(exc).__name__}: {exc}")
    return list(records)


def yardstick_scores(request: Request, rows: Sequence[dict[str, Any]], grid_rows: Sequence[dict[str, Any]],
                     groups: Sequence[dict[str, Any]], units: int) -> dict[str, Any]:
    """3b. With --bound: per valve, every seed group's normalized scores (orv_gym.yardsticks.normalized)."""
    records = request.bound_records or []
    grid = set(evaluation.row_conditions_float(grid_rows))
    out: dict[str, Any] = {}
    for valve in request.valves:
        seeds = {Path(g["group"]).name: {s["seed"]: s["policy"] for s in g["per_seed"]}
                 for g in groups if g["valve"] == valve}
        if not seeds:
            continue
        bound = {k: {c: v for c, v in bound_returns(records, valve, units, k).items() if c in grid}
                 for k in ("valve", "kth")}
        missing = sorted(grid - set(bound["valve"]))
        if missing:
            out[valve] = {"error": f"the bound file has no valve-command bound for {len(missing)} of the grid's "
                                   f"conditions ({', '.join(f'{a:g}/{b:g}' for a, b in missing[:4])} ...)"}
            continue
        out[valve] = group_yardstick_scores(rows, seeds, valve, bound)
    return out


def plan_policies(parser: argparse.ArgumentParser, request: Request) -> Plan:
    """1b. Every policy parsed and checked (models loaded once), and the frontier's sweep; errors exit 2."""
    specs, notes, references, version = resolve_policies(parser, request.args, request.conditions, request.valves,
                                                         request.study)
    if not specs:
        parser.error("no policy to evaluate on the requested valves")
    plan = Plan(specs, notes, references, version)
    if request.frontier:
        plan.sweep, plan.sweep_specs = frontier_specs(parser, request.args, specs, request.conditions,
                                                      request.valves)
    return plan


def job_runner(parser: argparse.ArgumentParser, args: argparse.Namespace) -> Callable[..., Any]:
    """1c. The backend's ``run_jobs``: this machine's process pool, or Ray (joined or started here)."""
    if args.backend != "ray":
        return evaluation.run_jobs
    try:
        backend.init(args.ray_address)
    except SweepError as exc:
        parser.error(str(exc))
    return evaluate_ray.run_jobs


def make_all_jobs(request: Request, plan: Plan) -> tuple[list[evaluation.Job], list[tuple[Callable, tuple]]]:
    """2. The jobs of every experiment (grid, frontier sweep, faults, randomized plants, the study's Q_N sweep),
    and the further calls to run on the same pool (the study's bench)."""
    args, conditions, specs = request.args, request.conditions, plan.specs
    common = {"episodes": args.episodes, "seed": args.seed, "workers": args.workers}
    traj_for = [evaluation.trajectory_condition(conditions)]
    jobs = evaluation.make_jobs(specs, conditions, **common, keep_randomization=args.keep_randomization,
                                trajectories_for=traj_for)
    if request.frontier:
        jobs += evaluation.make_jobs(plan.sweep_specs, conditions, **common, experiment=FRONTIER_EXPERIMENT)
    for name in request.fault_names:
        jobs += evaluation.make_jobs(specs, conditions, **common, keep_randomization=args.keep_randomization,
                                     experiment=f"faults:{name}", env_extra={"faults": name})
    if args.randomized_plants:
        jobs += evaluation.make_jobs(specs, conditions, episodes=args.randomized_plants, seed=args.seed,
                                     workers=args.workers, experiment=RANDOMIZED,
                                     env_extra={"randomize": ROBUST_RANDOMIZE, "obs_noise": ROBUST_OBS_NOISE})
    extra: list[tuple[Callable, tuple]] = []
    if request.study:
        ref = evaluation.Condition(*evaluation.REFERENCE_CONDITION)
        for base in (evaluation.baseline_spec(1.0, law, plan.version) for law in CONTROLLER_LAWS):
            for q in QN_SWEEP_LPM:
                jobs += evaluation.make_jobs(
                    [(base, request.valves)], [ref], episodes=args.episodes, seed=args.seed, workers=1,
                    experiment="qn_sweep", env_extra={"overrides": {"valve.nominal_flow_m3_s": q * LPM}},
                    trajectories_for=[ref] if base.controller == "corrected" else [],
                )
        if "orv" in request.valves:
            extra.append((evaluation.run_bench, ()))
    return jobs, extra


def collect(results: Sequence[evaluation.JobResult], request: Request, plan: Plan, started: float) -> Outcome:
    """3. The rows of every job, the valves' frontiers (with --frontier) and the over-seeds statistics."""
    rows = [r for res in results for r in res.rows]
    trajectories = [t for res in results for t in res.trajectories]
    grid_rows = [r for r in rows if r["experiment"] == "grid"]
    grid_traj = [t for t in trajectories if t["experiment"] == "grid"]
    run_s = time.perf_counter() - started
    frontier_source = frontiers = None
    if request.frontier:
        sweep_rows = [r for r in rows if r["experiment"] == FRONTIER_EXPERIMENT]
        frontier_source = evaluation.frontier_rows(grid_rows, sweep_rows)
        try:
            frontiers = valve_frontiers(frontier_source, evaluation.row_conditions_float(grid_rows))
        except evaluation.FrontierError as exc:
            plan.notes.append(f"no baseline frontier: {exc}")
    groups = evaluation.seed_groups(grid_rows, {v: evaluation.reference_of(plan.references, v)
                                                for v in request.valves}, frontier_source)
    yardsticks = None
    if request.bound_records is not None and groups:
        yardsticks = yardstick_scores(request, rows, grid_rows, groups, plan.specs[0][0].n_units)
    return Outcome(rows, trajectories, grid_rows, grid_traj, frontier_source, frontiers, groups, run_s, yardsticks)


def write_figures(request: Request, plan: Plan, outcome: Outcome) -> list[Path]:
    """4a. The figures: --plots's, one frontier per valve, the learning curves (atomic writes)."""
    out, frontiers = request.out, outcome.frontiers
    figures = write_plots(outcome.grid_rows, outcome.grid_traj, out) if request.args.plots else []
    if frontiers:
        for valve, f in frontiers.items():
            path = out / f"frontier_{valve}.png"
            plot_frontier(f.to_json(), [g for g in outcome.groups if g["valve"] == valve], path,
                          f"{valve.upper()}: the baseline's k_th frontier on {len(request.conditions)} conditions")
            figures.append(path)
    if request.args.plots and (curves := learning_curves(plan.specs)):
        if plot_learning_curves(curves, out / "learning_curves.png"):
            figures.append(out / "learning_curves.png")
    return figures


def summary_text(request: Request, plan: Plan, outcome: Outcome, figures: Sequence[Path]) -> str:
    """4b. summary.md: the grid's tables, then the fault scenarios' and the randomized plants'."""
    args, rows, references = request.args, outcome.rows, plan.references
    summary = evaluation.summary_markdown(
        outcome.grid_rows, plan.notes, command=request.command, figures=figures, references=references,
        frontier_rows=outcome.frontier_source if outcome.frontiers else None, frontier_sweep=plan.sweep)
    if outcome.yardsticks:
        summary += normalized_section(outcome.yardsticks)
    if request.fault_names:
        summary += evaluation.faults_section(rows, request.fault_names, references)
    if args.randomized_plants:
        summary += evaluation.experiment_section(
            [r for r in rows if r["experiment"] == RANDOMIZED], f"Randomized plants ({args.randomized_plants} "
            "per condition)", "Every policy on the same plants: per episode the factors of "
            "`orv_gym.envs.base.ROBUST_RANDOMIZE` drawn from the episode's seed, with the sensor noise of "
            "`ROBUST_OBS_NOISE` (the baseline reads the noisy sensors too and keeps the nominal model); per "
            "condition the metrics are averaged over the episodes.", references)
    return summary


def write_files(request: Request, plan: Plan, outcome: Outcome, jobs: Sequence[evaluation.Job],
                results: Sequence[evaluation.JobResult], extra_results: Sequence[Any], started: float) -> list[Path]:
    """4. Every output file (atomic, each complete or absent); returns their paths in the order printed."""
    out, command, frontiers, groups = request.out, request.command, outcome.frontiers, outcome.groups
    figures = write_figures(request, plan, outcome)
    atomic_write_text(out / "results.csv", evaluation.csv_text(outcome.rows))
    atomic_write_text(out / "summary.md", summary_text(request, plan, outcome, figures))
    written = [out / "results.csv", out / "summary.md", *figures]
    if frontiers:
        frontier_s = sum(res.wall_s for job, res in zip(jobs, results) if job.experiment == FRONTIER_EXPERIMENT)
        first = plan.specs[0][0]
        atomic_write_text(out / "frontier.json", json.dumps({
            "command": command, "sweep_kth": plan.sweep, "env_version": first.version, "units": first.units,
            "conditions": [list(c) for c in evaluation.row_conditions_float(outcome.grid_rows)],
            "sweep_episodes_wall_s": frontier_s, "valves": {v: f.to_json() for v, f in frontiers.items()},
        }, indent=1))
        written.append(out / "frontier.json")
    if groups:
        data: dict[str, Any] = {"command": command, "groups": groups}
        if frontiers:
            data["frontiers"] = {v: f.to_json() for v, f in frontiers.items()}
        if outcome.yardsticks:
            data["yardsticks"] = outcome.yardsticks
        atomic_write_text(out / "over_seeds.json", json.dumps(data, indent=1))
        written.append(out / "over_seeds.json")
    if request.study:
        bench = extra_results[0] if extra_results else None
        written += evaluation.write_study(outcome.rows, outcome.trajectories, bench, request.docs,
                                          request.conditions, request.valves, command,
                                          wall_s=time.perf_counter() - started, version=plan.version)
    return written


def print_summary(request: Request, plan: Plan, outcome: Outcome, jobs: Sequence[evaluation.Job],
                  written: Sequence[Path], total_s: float) -> None:
    """5. The tables on stdout, the notes, the counts and times, the files written."""
    args, rows, references, groups = request.args, outcome.rows, plan.references, outcome.groups
    print(evaluation.averaged_table(outcome.grid_rows, references))
    if groups:
        print("\nlearned policies over seeds\n" + evaluation.seed_table(groups))
    if outcome.frontiers:
        for valve, f in outcome.frontiers.items():
            lo, hi = f.efficiency_range
            print(f"\n{valve.upper()} frontier: {len(f.pareto)} of {len(f.points)} k_th points Pareto-efficient, "
                  f"efficiency {lo:.4f}..{hi:.4f}")
        if any("frontier" in g for g in groups):
            print("\nlearned policies over seeds against the frontier\n" + evaluation.frontier_seed_table(groups))
    if args.randomized_plants:
        print("\nrandomized plants")
        print(evaluation.averaged_table([r for r in rows if r["experiment"] == RANDOMIZED], references))
    for name in request.fault_names:
        print(f"\nfaults: {name}")
        print(evaluation.averaged_table([r for r in rows if r["experiment"] == f"faults:{name}"], references))
    for n in plan.notes:
        print(f"note: {n}")
    print(f"\n{len(rows)} rows from {sum(j.episodes * len(j.conditions) for j in jobs)} episodes "
          f"on {args.workers} worker(s): simulated in {outcome.run_s:.1f} s, {total_s:.1f} s in all")
    for w in written:
        print(f"wrote {w}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    started = time.perf_counter()
    # 1. resolve everything: any error here exits 2 and nothing has been written
    request = read_request(parser, args, argv)
    plan = plan_policies(parser, request)
    run_jobs = job_runner(parser, args)
    # 2. run
    jobs, extra = make_all_jobs(request, plan)
    results, extra_results = run_jobs(jobs, workers=args.workers, progress=not args.no_progress, extra=extra)
    # 3. the rows and their statistics
    outcome = collect(results, request, plan, started)
    # 4. write (atomic, each file complete or absent)
    written = write_files(request, plan, outcome, jobs, results, extra_results, started)
    # 5. report
    print_summary(request, plan, outcome, jobs, written, time.perf_counter() - started)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
