"""Values read from evaluation rows, which hold numbers or, read back from ``results.csv``, strings.

A leaf module: the condition key every table and statistic matches rows on,
and the number of a cell (NaN when it holds none).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any


def condition_key(row: Mapping[str, Any]) -> tuple[float, float]:
    """The row's condition as ``(dtheta_deg, mass_kg)`` floats (``"20.0"`` and ``20`` are the same condition)."""
    return float(row["dtheta_deg"]), float(row["mass_kg"])


def row_conditions_float(rows: Sequence[Mapping[str, Any]]) -> list[tuple[float, float]]:
    """The sorted, distinct condition keys of the rows (:func:`condition_key`)."""
    return sorted({condition_key(r) for r in rows})


def number(value: Any) -> float:
    """A cell as a float; NaN for a cell that holds no number (None, ``""``, text)."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan
