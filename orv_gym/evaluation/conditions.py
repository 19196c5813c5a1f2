"""The evaluation's task conditions: :class:`Condition`, the named grids (from :mod:`orv_gym.tasks`), errors."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..tasks import GRIDS, STUDY_PERIOD_S, is_reference_condition


class EvaluationError(ValueError):
    """A policy, path or setting that cannot be evaluated; the message names it."""


@dataclass(frozen=True, order=True)
class Condition:
    """One task condition of the evaluation: rise (deg), tip mass (kg), period (s)."""

    dtheta_deg: float
    mass_kg: float
    period_s: float = STUDY_PERIOD_S

    @property
    def is_reference(self) -> bool:
        return is_reference_condition(self.dtheta_deg, self.mass_kg, self.period_s)

    def label(self) -> str:
        return f"{self.dtheta_deg:g} deg / {self.mass_kg:g} kg"


def make_grid(
    grid: str = "paper",
    dtheta_deg: Sequence[float] | None = None,
    mass_kg: Sequence[float] | None = None,
    period_s: float = STUDY_PERIOD_S,
) -> list[Condition]:
    """A named grid (``reference``, ``paper``, ``fine``), with either axis replaced by an explicit list."""
    if grid not in GRIDS:
        raise EvaluationError(f"unknown grid {grid!r}; choose one of {sorted(GRIDS)}")
    rises, masses = GRIDS[grid]
    rises = tuple(dtheta_deg) if dtheta_deg else rises
    masses = tuple(mass_kg) if mass_kg else masses
    for name, values in (("dtheta_deg", rises), ("mass_kg", masses), ("period_s", (period_s,))):
        for v in values:
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise EvaluationError(f"{name} values must be finite numbers > 0, got {v!r}")
    seen: dict[Condition, None] = {}
    for r in rises:
        for m in masses:
            seen.setdefault(Condition(float(r), float(m), float(period_s)), None)
    return list(seen)


def read_conditions_file(path: str | Path, period_s: float = STUDY_PERIOD_S) -> list[Condition]:
    """The (rise, mass) pairs of a JSON file: a list ``[[deg, kg], ...]`` or an object with such a ``conditions``.

    For condition sets that are not a grid (a random draw of tasks, ``docs/results/yardsticks/conditions_*.json``).
    """
    import json

    path = Path(path)
    if not path.is_file():
        raise EvaluationError(f"no such conditions file: {str(path)!r}")
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise EvaluationError(f"{str(path)!r} is not a JSON file of conditions: {exc}") from None
    pairs = data.get("conditions") if isinstance(data, dict) else data
    if not isinstance(pairs, list) or not pairs:
        raise EvaluationError(f"{str(path)!r}: expected a non-empty list of [dtheta_deg, mass_kg] pairs")
    seen: dict[Condition, None] = {}
    for pair in pairs:
        if not (isinstance(pair, (list, tuple)) and len(pair) == 2
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0
                        for v in pair)):
            raise EvaluationError(f"{str(path)!r}: each condition must be [dtheta_deg, mass_kg] (finite, > 0), "
                                  f"got {pair!r}")
        seen.setdefault(Condition(float(pair[0]), float(pair[1]), float(period_s)), None)
    return list(seen)


def trajectory_condition(conditions: Sequence[Condition]) -> Condition:
    """The reference case if it is on the grid, else the grid's first condition."""
    return next((c for c in conditions if c.is_reference), conditions[0])
