"""The evidence behind the findings the default preset does not show (docs/model.md section 11).

    python benchmarks/findings_evidence.py      # -> benchmarks/results/findings_evidence.{json,md}

Four measurements, each a function below:

1. ``priming_at_rest``: the required pressure over the supply at t = 0 of the reference case, P_req(0) / P_s,
   for Table 1's muscle and shorter ones, each with x_b0 re-fitted so that recruitment comes at -13 deg. A
   priming threshold k_th below it primes from t = 0, so every such k_th gives the same run (findings 2 and 3
   ask the runs at 0.85 and 0.8 to differ).
2. ``capacity``: the grid conditions whose reference needs more force than two muscles at the supply pressure
   can give (peak P_req > 2 P_s), per rise placement and muscle length: their tracking error is saturation,
   not control.
3. ``efficiency_order``: per grid condition (default preset, k_th = 1), the ORV's and the MVS's efficiency and
   what sets their difference. The study's E_in is the supply pressure times the geometric volume the muscles
   sweep (tests/test_physics.py), so with both muscles taut at the end it depends on the final angle only;
   the efficiency then differs only through the final angle, the supply's sag, and a muscle 2 still filling
   at the end of the rise.
4. ``trial_calibration``: a calibration tried earlier (the bench muscle's 0.127 m length, x_b0 13.5 mm, a
   small pump, dp_N 35 MPa, a 1 % priming fill) that shows findings 3 and 8, with its count of unreachable
   grid conditions.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from _common import REPO, machine_info, source_fingerprint, write_json

from orv_gym.atomic_files import atomic_write_text
from orv_gym.controller import pack_controller, required_pressure
from orv_gym.evaluation.findings import recruitment_facts, simulate_study_rows, study_findings
from orv_gym.model import layout as L
from orv_gym.model.muscle import volume
from orv_gym.params import ControllerParams, ParameterError, preset
from orv_gym.simulation import simulate_arm
from orv_gym.tasks import PAPER_MASSES_KG, PAPER_RISES_DEG, REFERENCE_CASE, RISE_PLACEMENTS, placed_task

RESULTS = REPO / "benchmarks" / "results"
MUSCLE_LENGTHS_M = (0.127, 0.14, 0.15, 0.16, 0.1778)
TRIAL = {"muscle.rest_length_m": 0.127, "arm.bundle_offset_m": 0.0135,
         "power.pump_displacement_m3_per_rad": 5e-8, "valve.nominal_pressure_drop_pa": 35e6}
TRIAL_CONTROLLER = ControllerParams(priming_fill_fraction=0.01)


def _required_pressures(overrides: dict[str, Any], task) -> tuple[np.ndarray, np.ndarray, float]:
    params = task.apply(preset("default", **overrides))
    packed = L.pack_params(params)
    cp = pack_controller(params, ControllerParams(), 1e-3, task.initial_angle_rad, task.rise_rad, task.period_s)
    times = np.linspace(0.0, task.period_s, 1001)
    p_req = np.array([required_pressure(t, cp, packed)[0] for t in times])
    return times, p_req, params.power.precharge_pressure_pa


def recruitment_angle_deg(overrides: dict[str, Any]) -> float:
    """Reference angle where P_req first reaches the supply pressure (where the baseline recruits muscle 2)."""
    times, p_req, ps = _required_pressures(overrides, REFERENCE_CASE)
    i = int(np.argmax(p_req >= ps))
    ref = REFERENCE_CASE.reference(times[i])[0]
    return math.degrees(ref)


def fit_offset(length_m: float, target_deg: float = -13.0) -> float:
    lo, hi = 0.005, 0.030
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        try:
            angle = recruitment_angle_deg({"muscle.rest_length_m": length_m, "arm.bundle_offset_m": mid})
        except ParameterError:
            hi = mid
            continue
        # a larger offset contracts the muscles more: less area, recruitment lower in the rise
        lo, hi = (lo, mid) if angle < target_deg else (mid, hi)
    return 0.5 * (lo + hi)


def priming_at_rest() -> list[dict[str, Any]]:
    default = preset("default")
    _, p_req, ps = _required_pressures({}, REFERENCE_CASE)
    out = [{"rest_length_m": default.muscle.rest_length_m, "bundle_offset_m": default.arm.bundle_offset_m,
            "recruit_deg": recruitment_angle_deg({}), "p_req0_over_ps": float(p_req[0] / ps), "table_1": True,
            "default_preset": True}]
    for length in MUSCLE_LENGTHS_M:
        xb0 = fit_offset(length)
        ov = {"muscle.rest_length_m": length, "arm.bundle_offset_m": xb0}
        _, p_req, ps = _required_pressures(ov, REFERENCE_CASE)
        out.append({"rest_length_m": length, "bundle_offset_m": xb0, "recruit_deg": recruitment_angle_deg(ov),
                    "p_req0_over_ps": float(p_req[0] / ps), "table_1": length == 0.1778, "default_preset": False})
    return out


def capacity() -> list[dict[str, Any]]:
    out = []
    for length in (0.127, 0.1778):
        xb0 = fit_offset(length)
        for placement in RISE_PLACEMENTS:
            beyond, refused = [], []
            for rise in PAPER_RISES_DEG:
                for mass in PAPER_MASSES_KG:
                    task = placed_task(rise, mass, placement)
                    ov = {"muscle.rest_length_m": length, "arm.bundle_offset_m": xb0}
                    try:
                        _, p_req, ps = _required_pressures(ov, task)
                    except ParameterError:
                        refused.append([rise, mass])
                        continue
                    peak = float(p_req.max() / (2.0 * ps))
                    if peak > 1.0:
                        beyond.append([rise, mass, round(peak, 2)])
            out.append({"rest_length_m": length, "bundle_offset_m": xb0, "placement": placement,
                        "beyond_capacity": beyond, "outside_muscle_window": refused})
    return out


def _end_state(valve: str, task) -> dict[str, Any]:
    params = preset("default", valve_type=valve)
    result = simulate_arm(params, task)
    tr = result.trajectory
    plant = task.apply(params)
    mu, arm = plant.muscle, plant.arm
    sl = L.state_slices(plant.n_units, plant.n_spools)
    xb = arm.bundle_offset_m + arm.lever_m * tr.states[-1, 0]
    vb = volume(xb, mu.rest_length_m, mu.rest_radius_m, mu.a, mu.b)
    deficit = max(vb - tr.states[-1, sl["fluid_volume"]][1], 0.0)
    return {"efficiency": result.metrics["efficiency"], "final_angle_deg": math.degrees(tr.angle[-1]),
            "muscle2_unfilled_ml": deficit * 1e6, "supply_min_kpa": float(tr.supply_pressure.min() / 1e3),
            "recruited": bool(result.metrics["recruit_angles_deg"])}


def efficiency_order() -> dict[str, Any]:
    cells = []
    for rise in PAPER_RISES_DEG:
        for mass in PAPER_MASSES_KG:
            task = placed_task(rise, mass, "start_at_-20")
            o, m = _end_state("orv", task), _end_state("mvs", task)
            cells.append({"rise_deg": rise, "mass_kg": mass, "orv": o, "mvs": m,
                          "difference": o["efficiency"] - m["efficiency"]})
    big = [c for c in cells if abs(c["difference"]) > 0.01]
    explained = [c for c in big if abs(c["orv"]["final_angle_deg"] - c["mvs"]["final_angle_deg"]) > 0.5
                 or max(c["orv"]["muscle2_unfilled_ml"], c["mvs"]["muscle2_unfilled_ml"]) > 0.05]
    return {"cells": cells, "cells_differing_by_more_than_0.01": len(big),
            "of_them_with_a_different_end_state": len(explained),
            "mean_difference": float(np.mean([c["difference"] for c in cells]))}


def trial_calibration() -> dict[str, Any]:
    rows = simulate_study_rows(TRIAL, controller=TRIAL_CONTROLLER, placement="start_at_-20")
    return {"overrides": TRIAL, "controller": {"priming_fill_fraction": TRIAL_CONTROLLER.priming_fill_fraction},
            "findings": [f.as_dict() for f in study_findings(rows)], "facts": recruitment_facts(rows)}


def markdown(data: dict[str, Any]) -> str:
    lines = ["# The evidence behind the findings the default does not show", "",
             f"Generated by `python benchmarks/findings_evidence.py` ({data['meta']['wall_s']:.0f} s).", "",
             "## 1. P_req / P_s at rest (reference case), with x_b0 re-fitted to recruit at -13 deg", "",
             "| muscle rest length (m) | x_b0 (mm) | recruitment (deg) | P_req(0) / P_s |", "|---|---|---|---|"]
    for r in data["priming_at_rest"]:
        name = " (the default preset)" if r["default_preset"] else (" (Table 1, x_b0 re-fitted)" if r["table_1"] else "")
        lines.append(f"| {r['rest_length_m']:g}{name} | "
                     f"{r['bundle_offset_m'] * 1e3:.2f} | {r['recruit_deg']:.2f} | {r['p_req0_over_ps']:.3f} |")
    lines += ["", "A k_th at or below P_req(0) / P_s primes from t = 0: with Table 1's muscle, k_th = 0.85 and 0.8 "
              "give the same run.", "", "## 2. Grid conditions beyond two muscles' capacity (peak P_req > 2 P_s)", "",
              "| muscle rest length (m) | placement | beyond capacity (rise, mass, peak / capacity) | "
              "outside the muscle window |", "|---|---|---|---|"]
    for r in data["capacity"]:
        lines.append(f"| {r['rest_length_m']:g} | `{r['placement']}` | {len(r['beyond_capacity'])}: "
                     f"{r['beyond_capacity']} | {len(r['outside_muscle_window'])} |")
    e = data["efficiency_order"]
    lines += ["", "## 3. What sets the ORV - MVS efficiency difference (default, k_th = 1)", "",
              f"Mean difference {e['mean_difference']:+.4f}; {e['cells_differing_by_more_than_0.01']} of 24 "
              f"conditions differ by more than 0.01, {e['of_them_with_a_different_end_state']} of them with a "
              "different end state (final angles more than 0.5 deg apart, or muscle 2 still filling at the end).",
              "", "| rise | mass | ORV eff | MVS eff | ORV - MVS | final angle ORV / MVS (deg) | "
              "muscle 2 unfilled at T, ORV / MVS (ml) |", "|---|---|---|---|---|---|---|"]
    for c in e["cells"]:
        o, m = c["orv"], c["mvs"]
        lines.append(f"| {c['rise_deg']:g} | {c['mass_kg']:g} | {o['efficiency']:.4f} | {m['efficiency']:.4f} | "
                     f"{c['difference']:+.4f} | {o['final_angle_deg']:.2f} / {m['final_angle_deg']:.2f} | "
                     f"{o['muscle2_unfilled_ml']:.2f} / {m['muscle2_unfilled_ml']:.2f} |")
    t = data["trial_calibration"]
    held = [f["key"] for f in t["findings"] if f["holds"]]
    lines += ["", "## 4. The earlier trial calibration", "", f"Overrides {t['overrides']}, priming fill "
              f"{t['controller']['priming_fill_fraction']}: findings held {held}; reference-case recruitment "
              f"{t['facts']['orv']['recruit_angle_deg']:.2f} deg, ORV dip {t['facts']['orv']['dip_deg']:.2f} deg. "
              "Its grid's unreachable conditions are in section 2 (rest length 0.127 m).", ""]
    return "\n".join(lines)


def main() -> None:
    started = time.perf_counter()
    data: dict[str, Any] = {"priming_at_rest": priming_at_rest(), "capacity": capacity(),
                            "efficiency_order": efficiency_order(), "trial_calibration": trial_calibration()}
    data["meta"] = {**machine_info(source=source_fingerprint()), "wall_s": time.perf_counter() - started}
    write_json(RESULTS / "findings_evidence.json", data)
    text = markdown(data)
    atomic_write_text(RESULTS / "findings_evidence.md", text)
    print(text)


if __name__ == "__main__":
    main()
