"""Command line: run one arm or bench simulation and print its metrics.

    orv-simulate                       # the study's reference case, ORV
    orv-simulate --valve mvs --json    # one JSON object on stdout
    orv-simulate --dtheta 35 --mass 1.4 --kth 0.8 --plot run.png
    orv-simulate --scenario bench --json

Bad input (a non-finite or non-positive number, ``--kth`` outside (0, 1],
``--units`` outside 2..16, an unknown preset, an arm option given to the bench,
or a setting the model refuses with :class:`~orv_gym.params.ParameterError`)
is reported as a one-line ``error:`` message on stderr with exit code 2.
A simulation that runs but stops early (``status`` other than ``"ok"``) still
prints its results, exits 0 and warns on stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import VALVES
from ..metrics import DIP_WINDOW_S, TRACKING_FAILURE_LAG_FRACTION
from ..params import CONTROLLER_LAWS, LPM, PRESETS, ControllerParams, ParameterError, SolverParams, preset
from ..simulation import SOLVERS, RunResult, simulate_arm, simulate_bench
from ..tasks import DEFAULT_RISE_PLACEMENT, RISE_PLACEMENTS, placed_task
from ..text import fmt, one_line
from .arguments import integer

SCENARIOS = ("arm", "bench")
MAX_UNITS = 16
MAX_PERIOD_S = 600.0  # every control instant is stored: keep the arrays a sane size
MIN_CONTROL_STEPS = 10  # a shorter rise is not a trajectory on the control grid
MAX_SERIES_POINTS = 1000

DEFAULTS: dict[str, Any] = {
    "valve": "orv",
    "dtheta": 20.0,
    "mass": 2.2,
    "period": 0.5,
    "kth": 1.0,
    "units": 2,
    "controller": "corrected",
    "placement": DEFAULT_RISE_PLACEMENT,
}
# Options that only mean something for the arm scenario (default None = "not given").
ARM_ONLY = ("valve", "dtheta", "mass", "period", "kth", "qn", "units", "controller", "placement")


# ---------------------------------------------------------------------------
# argument types: each names the bad value in its message


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    value = _finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def _period(text: str) -> float:
    value = _positive_float(text)
    shortest = MIN_CONTROL_STEPS * SolverParams().control_dt_s
    if value < shortest:
        raise argparse.ArgumentTypeError(
            f"must be at least {shortest:g} s ({MIN_CONTROL_STEPS} control steps), got {text!r}"
        )
    if value > MAX_PERIOD_S:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_PERIOD_S:g} s, got {text!r}")
    return value


def _kth(text: str) -> float:
    value = _finite_float(text)
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1], got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="orv-simulate",
        description="Simulate the hydraulic artificial-muscle arm (or the bench experiment) and report the "
        "study's metrics.",
    )
    parser.add_argument("--scenario", choices=SCENARIOS, default="arm",
                        help="arm: closed-loop half-cosine rise (default); bench: the valve bench experiment")
    parser.add_argument("--valve", choices=VALVES, default=None, help="valve architecture (default orv)")
    parser.add_argument("--dtheta", type=_positive_float, default=None, metavar="DEG",
                        help="rise of the half-cosine (default 20), placed by --placement")
    parser.add_argument("--placement", choices=sorted(RISE_PLACEMENTS), default=None,
                        help="where the rise is placed: start_at_-20 (from the reference case's start, the "
                             "default) or end_at_0 (to its end, the -v0 envs'); the reference case is both")
    parser.add_argument("--mass", type=_positive_float, default=None, metavar="KG",
                        help="tip mass (default 2.2)")
    parser.add_argument("--period", type=_period, default=None, metavar="S", help="rise time T (default 0.5)")
    parser.add_argument("--kth", type=_kth, default=None, metavar="K",
                        help="priming threshold factor in (0, 1] (default 1)")
    parser.add_argument("--controller", choices=CONTROLLER_LAWS, default=None,
                        help="baseline law: corrected (default) or study (the study's printed law)")
    parser.add_argument("--qn", type=_positive_float, default=None, metavar="LPM",
                        help="valve nominal flow in l/min (default: the preset's)")
    parser.add_argument("--units", type=integer(2, MAX_UNITS), default=None, metavar="N",
                        help=f"number of muscle units, 2..{MAX_UNITS} (default 2)")
    parser.add_argument("--preset", choices=sorted(PRESETS), default=None, metavar="NAME",
                        help=f"parameter preset, one of {', '.join(sorted(PRESETS))} "
                        "(default: 'default' for the arm, 'bench' for the bench)")
    parser.add_argument("--solver", choices=SOLVERS, default="fast", help="integrator (default fast)")
    parser.add_argument("--plot", default=None, metavar="FILE.png", help="write a figure of the run")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    return parser


# ---------------------------------------------------------------------------
# helpers


def plain(value: Any) -> Any:
    """JSON-ready copy: numpy scalars/arrays to Python, NaN and infinities to None."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return [plain(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def sample_indices(count: int, max_points: int = MAX_SERIES_POINTS) -> np.ndarray:
    """Every k-th index of ``count`` samples (at most ~max_points), always keeping the last."""
    if count <= 0:
        return np.zeros(0, dtype=np.int64)
    step = max(1, math.ceil(count / max_points))
    idx = np.arange(0, count, step)
    if idx[-1] != count - 1:
        idx = np.append(idx, count - 1)
    return idx


def _check_plot_path(parser: argparse.ArgumentParser, text: str) -> Path:
    path = Path(text)
    if path.suffix.lower() != ".png":
        parser.error(f"--plot: the figure file must end in .png, got {text!r}")
    parent = path.parent
    if not parent.is_dir():
        parser.error(f"--plot: directory {str(parent)!r} of {text!r} does not exist")
    if path.is_dir():
        parser.error(f"--plot: {text!r} is a directory")
    if not os.access(parent, os.W_OK):
        parser.error(f"--plot: directory {str(parent)!r} of {text!r} is not writable")
    return path


def _given_settings(args: argparse.Namespace) -> str:
    """The arm options given on the command line, as typed (numbers in %g)."""
    parts = []
    for opt in ARM_ONLY:
        value = getattr(args, opt)
        if value is not None:
            parts.append(f"--{opt} {value:g}" if isinstance(value, float) else f"--{opt} {value}")
    return " ".join(parts)


# ---------------------------------------------------------------------------
# the two scenarios


def _run_arm(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[RunResult, dict, Any]:
    name = args.preset or "default"
    overrides: dict[str, Any] = {}
    if args.valve is not None:
        overrides["valve_type"] = args.valve
    if args.units is not None:
        overrides["n_units"] = args.units
    if args.qn is not None:
        overrides["valve.nominal_flow_m3_s"] = args.qn * LPM
    dtheta = DEFAULTS["dtheta"] if args.dtheta is None else args.dtheta
    mass = DEFAULTS["mass"] if args.mass is None else args.mass
    period = DEFAULTS["period"] if args.period is None else args.period
    kth = DEFAULTS["kth"] if args.kth is None else args.kth
    law = DEFAULTS["controller"] if args.controller is None else args.controller
    try:
        params = preset(name, **overrides)
        if params.arm.plant == "hanging_load":
            parser.error(f"--preset {name!r} is a bench preset (hanging load); use it with --scenario bench")
        placement = DEFAULTS["placement"] if args.placement is None else args.placement
        task = placed_task(dtheta, mass, placement, period)
        controller = ControllerParams(kth=kth, law=law)
        result = simulate_arm(params, task, controller, solver=args.solver)
    except ParameterError as exc:
        settings = _given_settings(args) or "defaults"
        parser.error(f"the model refused these settings ({settings}, --preset {name}): {one_line(exc)}")
    m = result.metrics
    summary = {
        "scenario": "arm",
        "valve": result.valve,
        "preset": name,
        "solver": result.solver,
        "status": result.status,
        "units": params.n_units,
        "dtheta_deg": dtheta,
        "placement": placement,
        "initial_angle_deg": math.degrees(task.initial_angle_rad),
        "mass_kg": mass,
        "period_s": period,
        "kth": kth,
        "controller": law,
        "qn_lpm": args.qn if args.qn is not None else round(params.valve.nominal_flow_m3_s / LPM, 9),
        "iae": m["iae"],
        "efficiency": m["efficiency"],
        "recruit_angles_deg": list(m["recruit_angles_deg"]),
        "dip_deg": m["dip_deg"],
        "late_error_deg": m["late_error_deg"],
        "reslack_count": m["reslack_count"],
        "dwell_s": m["dwell_s"],
        "max_abs_error_deg": m["max_abs_error_deg"],
        "max_lag_deg": m["max_lag_deg"],
        "tracking_failed": m["tracking_failed"],
        "final_error_deg": m["final_error_deg"],
        "work_j": m.get("work_j"),
        "energy_in_j": m.get("energy_in_j"),
        "energy_supply_j": m.get("energy_supply_j"),
        "sim_time_s": result.sim_time_s,
        "wall_time_s": result.wall_time_s,
    }
    return result, summary, params


def _run_bench(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[RunResult, dict, Any]:
    given = [f"--{opt}" for opt in ARM_ONLY if getattr(args, opt) is not None]
    if given:
        parser.error(f"{', '.join(given)} only appl{'ies' if len(given) == 1 else 'y'} to --scenario arm, "
                     "not to --scenario bench")
    name = args.preset or "bench"
    try:
        params = preset(name)
        result = simulate_bench(params, solver=args.solver)
    except ParameterError as exc:
        parser.error(f"the model refused these settings (--preset {name!r} with --scenario bench): "
                     f"{one_line(exc)}")
    tr = result.trajectory
    idx = sample_indices(len(tr.time))
    summary = {
        "scenario": "bench",
        "valve": result.valve,
        "preset": name,
        "solver": result.solver,
        "status": result.status,
        "units": params.n_units,
        "sim_time_s": result.sim_time_s,
        "wall_time_s": result.wall_time_s,
        **result.metrics,
        "samples_total": int(len(tr.time)),
        "time_s": tr.time[idx],
        "supply_pressure_pa": tr.supply_pressure[idx],
        "muscle_pressures_pa": [tr.muscle_pressures[idx, i] for i in range(tr.muscle_pressures.shape[1])],
        "spool_m": tr.spool[idx, 0],
        "load_lift_m": tr.angle[idx],
    }
    return result, summary, params


def _human(summary: dict) -> str:
    s = summary
    lines = []
    if s["scenario"] == "arm":
        lines.append(
            f"scenario     arm: {s['dtheta_deg']:g} deg rise to 0 deg in {s['period_s']:g} s, tip mass "
            f"{s['mass_kg']:g} kg, kth {s['kth']:g} ({s['controller']} law), Q_N {s['qn_lpm']:g} l/min, "
            f"{s['units']} units"
        )
    else:
        lines.append(f"scenario     bench: constant-speed ORV spool, hanging load, {s['units']} muscles")
    lines += [
        f"valve        {s['valve']}",
        f"preset       {s['preset']}",
        f"solver       {s['solver']}",
    ]
    if s["scenario"] == "arm":
        angles = ", ".join(f"{a:.2f}" for a in s["recruit_angles_deg"])
        lines += [
            f"IAE          {fmt(s['iae'], '.5g', 'rad s')}",
            f"efficiency   {fmt(s['efficiency'], '.3f')}",
            f"recruitment  {angles + ' deg' if angles else 'none'}",
            f"dip          {fmt(s['dip_deg'], '.3f', 'deg')}",
            f"dwell        {fmt(s['dwell_s'], '.3f', 's')}",
            f"late error   {fmt(s['late_error_deg'], '.3f', 'deg')} (from {DIP_WINDOW_S:g} s after recruitment)",
            f"re-slacks    {s['reslack_count'] if s['reslack_count'] is not None else 'n/a'}",
            f"max |error|  {fmt(s['max_abs_error_deg'], '.3f', 'deg')}",
            f"max lag      {fmt(s['max_lag_deg'], '.3f', 'deg')}"
            + (f"  tracking failed (lag > {TRACKING_FAILURE_LAG_FRACTION:g} x the rise)" if s["tracking_failed"]
               else ""),
            f"final error  {fmt(s['final_error_deg'], '.3f', 'deg')}",
        ]
    else:
        first = s.get("first_pressurized_s") or []
        final = s.get("final_pressures_kpa") or []
        lines.append(f"source min   {fmt(s.get('supply_min_kpa'), '.1f', 'kPa')}")
        for i, t in enumerate(first):
            when = fmt(t, ".3f", "s") if t is not None else "never"
            end = fmt(final[i] if i < len(final) else None, ".1f", "kPa")
            lines.append(f"muscle {i + 1}     pressurized at {when}, final {end}")
    lines += [
        f"status       {s['status']}",
        f"simulated    {s['sim_time_s']:.3f} s",
        f"wall         {s['wall_time_s']:.2f} s",
    ]
    if s.get("plot"):
        lines.append(f"figure       {s['plot']}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    plot_path = _check_plot_path(parser, args.plot) if args.plot is not None else None
    started = time.perf_counter()
    # In --json mode stdout carries the JSON object only: anything printed while simulating goes to stderr.
    guard = contextlib.redirect_stdout(sys.stderr) if args.json else contextlib.nullcontext()
    with guard:
        if args.scenario == "bench":
            result, summary, params = _run_bench(parser, args)
        else:
            result, summary, params = _run_arm(parser, args)
        if plot_path is not None:
            from ..plotting import plot_arm, plot_bench  # matplotlib only when asked for

            try:
                if args.scenario == "bench":
                    plot_bench(result, plot_path)
                else:
                    plot_arm(result, plot_path, rated_stroke_m=params.valve.rated_stroke_m)
            except OSError as exc:
                parser.error(f"--plot: cannot write {str(plot_path)!r}: {one_line(exc)}")
            summary["plot"] = str(plot_path)
    summary["total_wall_time_s"] = time.perf_counter() - started
    if summary["status"] != "ok":
        print(f"warning: the simulation stopped early at t = {summary['sim_time_s']:.3f} s "
              f"with status {summary['status']!r}", file=sys.stderr)
    text = json.dumps(plain(summary), allow_nan=False) if args.json else _human(summary)
    try:
        print(text)
        sys.stdout.flush()
    except BrokenPipeError:  # e.g. piped into `head`
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
