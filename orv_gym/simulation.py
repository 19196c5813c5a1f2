"""Closed-loop and bench simulations: parameters -> model -> integrator -> samples -> metrics.

:func:`simulate_arm` runs the baseline controller on the arm (spec sections
6 and 8); :func:`simulate_bench` runs the study's bench validation experiment
(prescribed spool, hanging load, regulated supply). Both use either solver
behind one switch, ``solver="fast"`` or ``"reference"``.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import metrics
from .controller import BaselineController
from .integrate.fast import FastIntegrator
from .integrate.reference import ReferenceIntegrator
from .model import layout as L
from .model.initial import initial_state
from .model.system import muscle_pressures
from .params import ControllerParams, ParameterError, SolverParams, SystemParams
from .tasks import (  # re-exported: the runner's callers name their tasks from here too
    KTH_SWEEP,
    PAPER_MASSES_KG,
    PAPER_RISES_DEG,
    QN_SWEEP_LPM,
    REFERENCE_CASE,
    ArmTask,
    condition_grid,
)

__all__ = [
    "SOLVERS", "ArmTask", "BenchTask", "RunResult", "Trajectory", "make_integrator", "simulate_arm", "simulate_bench",
    "KTH_SWEEP", "PAPER_MASSES_KG", "PAPER_RISES_DEG", "QN_SWEEP_LPM", "REFERENCE_CASE", "condition_grid",
]

SOLVERS = ("fast", "reference")


def make_integrator(packed: np.ndarray, solver: str, solver_params: SolverParams):
    if solver == "fast":
        return FastIntegrator(packed, solver_params.substeps, solver_params.tolerance, method=solver_params.method)
    if solver == "reference":
        return ReferenceIntegrator(packed)
    raise ParameterError(f"unknown solver {solver!r}; choose one of {SOLVERS}")


@dataclass
class Trajectory:
    """Control-instant samples of one run (SI units)."""

    time: np.ndarray
    angle: np.ndarray
    reference: np.ndarray
    supply_pressure: np.ndarray
    muscle_pressures: np.ndarray  # (T, n)
    spool: np.ndarray  # (T, n_spools)
    command: np.ndarray  # (T, n_spools), the input applied from this instant on
    recruitment: np.ndarray  # (T,) recruitment state k
    priming: np.ndarray  # (T,)
    quad: np.ndarray  # (T, N_QUAD) ledgers
    states: np.ndarray  # (T, N) full plant state


@dataclass
class RunResult:
    trajectory: Trajectory
    metrics: dict
    valve: str
    solver: str
    status: str
    wall_time_s: float
    sim_time_s: float
    info: dict = field(default_factory=dict)


def simulate_arm(
    params: SystemParams,
    task: ArmTask = REFERENCE_CASE,
    controller: ControllerParams | None = None,
    solver: str = "fast",
    solver_params: SolverParams | None = None,
    controller_model: SystemParams | None = None,
) -> RunResult:
    """Run the baseline controller on the arm for one task; returns samples and the study's metrics.

    ``controller_model`` is the plant model the controller assumes (default:
    the simulated plant itself, i.e. no model error).
    """
    controller = controller or ControllerParams()
    solver_params = solver_params or SolverParams()
    solver_params.validate()
    task.validate()
    plant = task.apply(params)
    model = task.apply(controller_model) if controller_model is not None else plant
    packed = L.pack_params(plant)
    integrator = make_integrator(packed, solver, solver_params)
    dt = solver_params.control_dt_s
    ctrl = BaselineController(model, controller, dt, task.initial_angle_rad, task.rise_rad, task.period_s)

    y, _ = initial_state(plant, task.initial_angle_rad)
    quad = np.zeros(L.N_QUAD)
    n, ns = plant.n_units, plant.n_spools
    steps = int(round(task.duration_s / dt))
    if steps < 2:
        raise ParameterError(
            f"ArmTask.period_s + hold_s = {task.duration_s!r} s is shorter than two control periods of {dt!r} s"
        )
    out, spool, pressures, u = _buffers(steps + 1, n, ns, y.shape[0])

    def sample(i: int, t: float) -> None:
        supply = muscle_pressures(y, packed, pressures)
        k, priming = ctrl.command(t, y[0], supply, pressures, u)
        _record(out, i, t, y, quad, supply, pressures, u, k, priming, task, spool)

    samples, status, wall = _run(steps, dt, integrator, y, quad, u, sample)
    traj = _trim(out, samples)
    t_end = min(task.period_s, traj.time[-1])
    i_end = int(np.searchsorted(traj.time, t_end + 1e-12) - 1)
    scores = metrics.tracking_metrics(
        traj.time, traj.reference, traj.angle, traj.recruitment,
        traj.quad[i_end, L.QD_WORK], traj.quad[i_end, L.QD_E_IN], t_end,
    )
    scores["energy_supply_j"] = float(traj.quad[i_end, L.QD_E_SUPPLY])
    scores.update(metrics.recruitment_metrics(
        traj.time, traj.reference, traj.angle, traj.recruitment, traj.muscle_pressures, t_end,
    ))
    return RunResult(
        trajectory=traj, metrics=scores, valve=plant.valve_type, solver=solver,
        status=L.STATUS_NAMES.get(status, str(status)), wall_time_s=wall, sim_time_s=float(traj.time[-1]),
    )


def _run(steps: int, dt: float, integrator, y: np.ndarray, quad: np.ndarray, u: np.ndarray,
         sample: Callable[[int, float], None]) -> tuple[int, int, float]:
    """The control loop: ``sample(i, t)`` at every control instant (it records and sets ``u``), then one
    control period of the plant; it stops after instant ``steps`` or the first failure.

    Returns (samples taken, status, wall time in s).
    """
    status = L.STATUS_OK
    taken = 0
    started = _time.perf_counter()
    for i in range(steps + 1):
        sample(i, i * dt)
        taken = i + 1
        if i == steps or status != L.STATUS_OK:
            break
        status = integrator.advance(y, quad, u, dt)
    return taken, status, _time.perf_counter() - started


def _buffers(T: int, n: int, ns: int, N: int) -> tuple[dict, slice, np.ndarray, np.ndarray]:
    """(the samples of ``T`` instants, the spools' slice of the state, muscle pressures, valve inputs)."""
    spool = L.state_slices(n, ns)["spool"]
    assert isinstance(spool, slice)
    return _allocate(T, n, ns, N), spool, np.zeros(n), np.zeros(ns)


def _allocate(T: int, n: int, ns: int, N: int) -> dict:
    return {
        "time": np.zeros(T), "angle": np.zeros(T), "reference": np.zeros(T), "supply_pressure": np.zeros(T),
        "muscle_pressures": np.zeros((T, n)), "spool": np.zeros((T, ns)), "command": np.zeros((T, ns)),
        "recruitment": np.zeros(T, dtype=np.int64), "priming": np.zeros(T, dtype=np.int64),
        "quad": np.zeros((T, L.N_QUAD)), "states": np.zeros((T, N)),
    }


def _record(out, i, t, y, quad, supply, pressures, u, k, priming, task, spool: slice) -> None:
    out["time"][i] = t
    out["angle"][i] = y[0]
    out["reference"][i] = task.reference(t)[0] if task is not None else 0.0
    out["supply_pressure"][i] = supply
    out["muscle_pressures"][i] = pressures
    out["spool"][i] = y[spool]
    out["command"][i] = u
    out["recruitment"][i] = k
    out["priming"][i] = priming
    out["quad"][i] = quad
    out["states"][i] = y


def _trim(out: dict, T: int) -> Trajectory:
    return Trajectory(**{key: value[:T].copy() for key, value in out.items()})


# --------------------------------------------------------------------------
# Bench validation experiment (spec section 8)

BENCH_SPOOL_SPEED_M_S = 9.25e-4


@dataclass(frozen=True)
class BenchTask:
    """Constant-speed spool from 'no port sees supply' to all ports fully open, then a hold."""

    spool_speed_m_s: float = BENCH_SPOOL_SPEED_M_S
    hold_s: float = 1.0

    def duration_s(self, params: SystemParams) -> float:
        w = params.valve.rated_stroke_m
        travel = (2 * params.n_units - 1) * w
        return travel / self.spool_speed_m_s + self.hold_s


def simulate_bench(
    params: SystemParams, task: BenchTask = BenchTask(), solver: str = "fast",
    solver_params: SolverParams | None = None,
) -> RunResult:
    """The bench: the ORV's spool driven at constant speed, a hanging load, a regulated supply."""
    solver_params = solver_params or SolverParams()
    solver_params.validate()
    if params.arm.plant != "hanging_load" or params.valve_type != "orv":
        raise ParameterError("the bench scenario needs the 'bench' preset (ORV, hanging load)")
    if not (math.isfinite(task.spool_speed_m_s) and task.spool_speed_m_s > 0):
        raise ParameterError(f"BenchTask.spool_speed_m_s must be > 0, got {task.spool_speed_m_s!r}")
    packed = L.pack_params(params, spool_mode=L.SPOOL_PRESCRIBED)
    integrator = make_integrator(packed, solver, solver_params)
    dt = solver_params.control_dt_s
    y, _ = initial_state(params, 0.0, prescribed_spool_velocity=task.spool_speed_m_s)
    quad = np.zeros(L.N_QUAD)
    n, ns = params.n_units, params.n_spools
    steps = int(round(task.duration_s(params) / dt))
    out, spool, pressures, u = _buffers(steps + 1, n, ns, y.shape[0])

    def sample(i: int, t: float) -> None:
        supply = muscle_pressures(y, packed, pressures)
        _record(out, i, t, y, quad, supply, pressures, u, 0, 0, None, spool)

    samples, status, wall = _run(steps, dt, integrator, y, quad, u, sample)
    traj = _trim(out, samples)
    p_m = traj.muscle_pressures
    scores = {
        "supply_min_kpa": float(traj.supply_pressure.min() / 1e3),
        "final_pressures_kpa": [float(v / 1e3) for v in p_m[-1]],
        "first_pressurized_s": [
            float(traj.time[np.argmax(p_m[:, i] > 0.5 * p_m[-1, i])]) if p_m[-1, i] > 0 else None
            for i in range(n)
        ],
    }
    return RunResult(
        trajectory=traj, metrics=scores, valve="orv", solver=solver,
        status=L.STATUS_NAMES.get(status, str(status)), wall_time_s=wall, sim_time_s=float(traj.time[-1]),
    )
