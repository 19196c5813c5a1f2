"""Text of the evaluation's reports: Markdown tables and ``IQM [low, high]`` cells.

A leaf module (it imports only :func:`orv_gym.text.fmt`), so every table
writer - :mod:`.tables`, :mod:`.over_seeds`, :mod:`.study`, :mod:`.headline`
- formats the same way without importing one another. The statistics
themselves are computed in :mod:`orv_gym.sweeps.stats`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ..text import fmt


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A Markdown table: the header, a ``|---|`` rule, one line per row (cells as ``str``)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def iqm_ci_text(stats: Mapping[str, Any], name: str, spec: str) -> str:
    """``IQM [low, high]`` of ``stats[name + "_iqm"]`` and its 95 % CI ``stats[name + "_ci95"]``, each with ``spec``.

    The keys are those :mod:`.over_seeds` writes (``iae_ratio_iqm``, ``iae_ratio_ci95``, ...).
    """
    low, high = stats[f"{name}_ci95"]
    return f"{fmt(stats[f'{name}_iqm'], spec)} [{fmt(low, spec)}, {fmt(high, spec)}]"
