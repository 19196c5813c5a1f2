"""Validation of the environments' "a value or a (low, high) range" settings (task ranges, randomization, faults)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def value_or_range(name: str, value: Any, minimum: float = -math.inf, *, strict: bool = False) -> tuple[float, float]:
    """A fixed value or a (low, high) pair, validated, as (low, high).

    ``minimum`` bounds the low end: ``low >= minimum``, or ``low > minimum``
    with ``strict``. Every message names the setting and the value given.
    """
    if _is_number(value):
        lo = hi = float(value)
    elif isinstance(value, (tuple, list)) and len(value) == 2 and all(_is_number(v) for v in value):
        lo, hi = float(value[0]), float(value[1])
    else:
        raise ValueError(f"{name} must be a number or a (low, high) pair of numbers, got {value!r}")
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if lo > hi:
        raise ValueError(f"{name} range must have low <= high, got {value!r}")
    if strict and lo <= minimum:
        raise ValueError(f"{name} must be > {minimum:g}, got {value!r}")
    if not strict and lo < minimum:
        raise ValueError(f"{name} must be >= {minimum:g}, got {value!r}")
    return lo, hi


def positive_range(name: str, value: Any) -> tuple[float, float]:
    """:func:`value_or_range` for a quantity that must be > 0 (a rise, a mass, a period, a factor)."""
    return value_or_range(name, value, 0.0, strict=True)
