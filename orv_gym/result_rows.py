"""Evaluation result rows (one dict per policy x valve x condition): the CSV's columns and helpers over rows.

Below both the evaluation (:mod:`orv_gym.evaluation`, which makes the rows)
and the figures (:mod:`orv_gym.plotting`, which draws them).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from .tasks import is_reference_condition

CSV_COLUMNS = (
    "policy", "kind", "valve", "units", "kth", "controller", "action_mode", "experiment", "qn_lpm",
    "dtheta_deg", "mass_kg", "period_s", "episodes",
    "iae", "iae_std", "efficiency", "dip_deg", "recruit_angle_deg", "recruit_angles_deg",
    "max_abs_error_deg", "max_lag_deg", "tracking_failed", "final_error_deg", "dwell_s", "reslack_count",
    "late_error_deg", "work_j", "energy_in_j", "energy_supply_j", "episode_return",
    "status", "source",
)


def mean_of(values: Iterable[Any]) -> float | None:
    """The mean of the finite values (None entries left out); None if there are none."""
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return float(np.mean(vals)) if vals else None


def policy_valve_pairs(rows: Sequence[dict]) -> list[tuple[str, str]]:
    """(policy, valve) pairs in the order they first appear."""
    out: dict[tuple[str, str], None] = {}
    for r in rows:
        out.setdefault((r["policy"], r["valve"]), None)
    return list(out)


def row_conditions(rows: Sequence[dict]) -> list[tuple[float, float]]:
    """The sorted (rise, mass) pairs of the rows."""
    return sorted({(r["dtheta_deg"], r["mass_kg"]) for r in rows})


def is_default_baseline(r: dict) -> bool:
    """A row of the default (corrected) baseline law, at any k_th."""
    return r["kind"] == "baseline" and r.get("controller", "corrected") == "corrected"


def is_reference_row(r: dict) -> bool:
    """Whether the row's condition is the study's reference case."""
    return is_reference_condition(r["dtheta_deg"], r["mass_kg"], r["period_s"])


def select_rows(rows: Sequence[dict], **match) -> list[dict]:
    """The rows whose columns equal every ``match`` value."""
    return [r for r in rows if all(r.get(k) == v for k, v in match.items())]
