"""Fast path against the reference path, and the fast path's own convergence.

    python benchmarks/agreement.py          # writes benchmarks/results/agreement.json

For the reference case and the 45 deg / 2.2 kg case, both valves: the largest
arm-angle difference over all control instants, the relative IAE difference,
and the fast path's substeps per control step; then the relative IAE change
when the largest substep is halved, the tolerance is halved, or the orifice
transition pressure is halved. tests/test_solvers.py asserts the limits; this
script records the measured values.
"""

from __future__ import annotations

import json
from pathlib import Path

import _common  # noqa: F401  (puts this checkout's orv_gym first on sys.path, as the other benchmarks do)
import numpy as np

from orv_gym import simulation
from orv_gym.atomic_files import atomic_write_text
from orv_gym.integrate.fast import FastIntegrator
from orv_gym.params import SolverParams, preset
from orv_gym.simulation import simulate_arm
from orv_gym.tasks import ArmTask

OUT = Path(__file__).parent / "results" / "agreement.json"


def substeps_per_step(params, task, solver_params=None):
    """Run the fast path once, counting substeps (through the integrator factory)."""
    solver_params = solver_params or SolverParams()
    made = {}
    original = simulation.make_integrator

    def counting(packed, solver, sp):
        made["integrator"] = FastIntegrator(packed, sp.substeps, sp.tolerance)
        return made["integrator"]

    simulation.make_integrator = counting
    try:
        result = simulate_arm(params, task, solver_params=solver_params)
    finally:
        simulation.make_integrator = original
    return result, made["integrator"].substeps_taken / (len(result.trajectory.time) - 1)


def main() -> None:
    rows = []
    for valve in ("orv", "mvs"):
        params = preset("default", valve_type=valve)
        for task in (ArmTask(rise_deg=20.0), ArmTask(rise_deg=45.0)):
            fast, substeps = substeps_per_step(params, task)
            ref = simulate_arm(params, task, solver="reference")
            diff = np.degrees(np.abs(fast.trajectory.angle - ref.trajectory.angle))
            rows.append({
                "valve": valve, "rise_deg": task.rise_deg, "tip_mass_kg": task.tip_mass_kg,
                "max_angle_diff_deg": float(diff.max()),
                "iae_fast": fast.metrics["iae"], "iae_reference": ref.metrics["iae"],
                "iae_rel_diff": fast.metrics["iae"] / ref.metrics["iae"] - 1.0,
                "same_recruitment_instants": bool(np.array_equal(fast.trajectory.recruitment, ref.trajectory.recruitment)),
                "fast_substeps_per_step": substeps,
                "reference_wall_s": ref.wall_time_s,
            })
            print(f"{valve} {task.rise_deg:.0f} deg: max angle diff {diff.max():.4f} deg, "
                  f"IAE rel diff {rows[-1]['iae_rel_diff']:+.2e}, {substeps:.1f} substeps/step")
    base = SolverParams()
    sensitivity = []
    for valve in ("orv", "mvs"):
        params = preset("default", valve_type=valve)
        iae = simulate_arm(params).metrics["iae"]
        half_h = simulate_arm(params, solver_params=SolverParams(substeps=2 * base.substeps)).metrics["iae"]
        half_tol = simulate_arm(params, solver_params=SolverParams(tolerance=base.tolerance / 2)).metrics["iae"]
        half_dp = simulate_arm(preset("default", valve_type=valve, **{
            "valve.transition_pressure_pa": params.valve.transition_pressure_pa / 2})).metrics["iae"]
        sensitivity.append({
            "valve": valve, "iae": iae,
            "halved_max_substep_rel": half_h / iae - 1.0,
            "halved_tolerance_rel": half_tol / iae - 1.0,
            "halved_transition_pressure_rel": half_dp / iae - 1.0,
        })
        print(f"{valve}: halving substep {sensitivity[-1]['halved_max_substep_rel']:+.2e}, "
              f"tolerance {sensitivity[-1]['halved_tolerance_rel']:+.2e}, "
              f"dp_tr {sensitivity[-1]['halved_transition_pressure_rel']:+.2e} (relative IAE change)")
    atomic_write_text(OUT, json.dumps({"solver_params": vars(base) if hasattr(base, "__dict__") else str(base),
                                       "agreement": rows, "sensitivity": sensitivity}, indent=2))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
