"""Text helpers shared by the command lines and the reports: one-line messages, numbers or "n/a"."""

from __future__ import annotations

import math
from typing import Any


def one_line(message: object) -> str:
    """A message (an exception's, usually) on one line, runs of white space folded."""
    return " ".join(str(message).split())


def fmt(value: Any, spec: str = ".5g", unit: str = "") -> str:
    """``value`` formatted with ``spec`` (and `` unit``), or ``n/a`` for None, NaN and inf."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value:{spec}}{(' ' + unit) if unit else ''}"
