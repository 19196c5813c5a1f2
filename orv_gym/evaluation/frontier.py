"""The baseline's trade-off as the reference: its (mean IAE, mean efficiency) frontier over a ``k_th`` sweep.

Priming buys tracking with efficiency, so a learned policy is judged against
the whole curve the fixed-``k_th`` baseline traces, not one point of it.
``evaluate.py --frontier`` runs the corrected baseline at every ``k_th`` of
the sweep on the evaluation's conditions; per valve, each ``k_th`` gives one
point (mean IAE, mean efficiency over the conditions). Here, pure functions of
those points (docs/model.md, section 13):

* the **Pareto-efficient** points (no other point has IAE <= and efficiency
  >=, one of them strictly), sorted by efficiency; on them IAE rises strictly
  with efficiency (more efficiency costs tracking);
* the frontier between them: **piecewise linear in (efficiency, log IAE)**
  (a straight line on the figure's log axis; ratios are what is reported, and
  log IAE makes an interpolation error a symmetric factor);
* :meth:`Frontier.iae_at` - the frontier's IAE at an efficiency, and
  :meth:`Frontier.efficiency_at` - its efficiency at an IAE. Outside the
  frontier's range the **nearer end** is used, so a comparison is never
  flattered: above the most efficient point no baseline reaches that
  efficiency, and its IAE there could only be higher than the end's; below
  the least efficient point the baseline's best IAE is the end's (spending
  more energy bought nothing more). The same holds for the IAE axis;
* :meth:`Frontier.dominating` - the measured points (interpolation plays no
  part) with IAE <= and efficiency >= a policy's, one of them strictly.

A policy's **IAE ratio at matched efficiency** is its IAE over
``iae_at(its efficiency)``; its **efficiency gain at matched IAE** is its
efficiency minus ``efficiency_at(its IAE)``. An undefined efficiency (every
roll-out failed) is matched to the frontier's lowest IAE, the largest ratio.
Per condition, the **matched baseline** (:meth:`Frontier.matched`) is the
frontier point at the policy's mean efficiency as the same log-IAE weights on
its two neighbouring ``k_th`` values, applied to their IAEs on that condition.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..result_rows import is_default_baseline, mean_of
from .row_values import condition_key, number

FRONTIER_EXPERIMENT = "frontier"  # the experiment name of the sweep's rows in results.csv
# The default sweep of `evaluate.py --frontier`: 0.4..1 in steps of 0.01 (the study's range and the threshold
# mode's), 0.995 and 0.999 where the ORV's curve turns, and 0.3, 0.2 (priming from the start). The spacing is
# measured by benchmarks/frontier_interpolation.py against a sweep twice as fine (docs/model.md, section 13).
FRONTIER_KTH_SWEEP: tuple[float, ...] = tuple(sorted(
    {round(0.4 + 0.01 * i, 10) for i in range(61)} | {0.995, 0.999, 0.3, 0.2}, reverse=True))


@dataclass(frozen=True)
class FrontierPoint:
    """One fixed-``k_th`` baseline: its mean IAE (rad s) and mean efficiency over the conditions."""

    kth: float
    iae: float
    efficiency: float
    condition_iae: Mapping[tuple[float, float], float] = field(default_factory=dict, compare=False, repr=False)

    def dominates(self, iae: float, efficiency: float) -> bool:
        """IAE <= and efficiency >= (``efficiency`` NaN: any efficiency), one of them strictly."""
        if not math.isfinite(efficiency):
            return self.iae < iae
        return self.iae <= iae and self.efficiency >= efficiency and (self.iae < iae or self.efficiency > efficiency)


class FrontierError(ValueError):
    """Points that make no frontier (none, or a non-finite or non-positive IAE); the message names the point."""


class Frontier:
    """The baseline's Pareto frontier of (efficiency, IAE) and its interpolation (module docstring)."""

    def __init__(self, points: Iterable[FrontierPoint]) -> None:
        pts = sorted(points, key=lambda p: -p.kth)
        if not pts:
            raise FrontierError("a frontier needs at least one baseline point")
        for p in pts:
            if not (math.isfinite(p.iae) and p.iae > 0):
                raise FrontierError(f"baseline k_th = {p.kth:g}: mean IAE must be finite and > 0, got {p.iae!r}")
        self.points: tuple[FrontierPoint, ...] = tuple(pts)
        finite = [p for p in pts if math.isfinite(p.efficiency)]
        if not finite:
            raise FrontierError("no baseline point has a defined efficiency")
        pareto: list[FrontierPoint] = []
        for p in finite:
            if any(q.dominates(p.iae, p.efficiency) for q in finite):
                continue
            if any(q.iae == p.iae and q.efficiency == p.efficiency for q in pareto):
                continue  # the same point twice (e.g. the k_th values below which the MVS primes from the start)
            pareto.append(p)
        self.pareto: tuple[FrontierPoint, ...] = tuple(sorted(pareto, key=lambda p: p.efficiency))
        self._eff = np.array([p.efficiency for p in self.pareto])
        self._log_iae = np.log([p.iae for p in self.pareto])

    @property
    def efficiency_range(self) -> tuple[float, float]:
        return float(self._eff[0]), float(self._eff[-1])

    @property
    def iae_range(self) -> tuple[float, float]:
        return float(math.exp(self._log_iae[0])), float(math.exp(self._log_iae[-1]))

    def iae_at(self, efficiency: float) -> float:
        """The frontier's IAE at ``efficiency`` (the nearer end outside the range; NaN: the lowest IAE)."""
        if not math.isfinite(efficiency):
            return float(math.exp(self._log_iae[0]))
        return float(math.exp(np.interp(efficiency, self._eff, self._log_iae)))

    def matched(self, efficiency: float) -> list[tuple[FrontierPoint, float]]:
        """The frontier point at ``efficiency`` as weights on its two neighbours: log IAE = sum(w log IAE_k).

        One point (weight 1) at or beyond an end; a NaN efficiency is matched to the lowest IAE, as in
        :meth:`iae_at`. Per condition, the same weights give the **matched baseline**'s IAE
        (:meth:`matched_condition_iae`): the (virtual) fixed-``k_th`` baseline at the policy's efficiency.
        """
        eff = self._eff
        if not math.isfinite(efficiency) or efficiency <= eff[0]:
            return [(self.pareto[0], 1.0)]
        if efficiency >= eff[-1]:
            return [(self.pareto[-1], 1.0)]
        i = int(np.searchsorted(eff, efficiency, side="right")) - 1
        w = float((efficiency - eff[i]) / (eff[i + 1] - eff[i]))
        return [(self.pareto[i], 1.0 - w), (self.pareto[i + 1], w)]

    def matched_condition_iae(self, efficiency: float, condition: tuple[float, float]) -> float:
        """The matched baseline's IAE on ``condition`` (NaN if a neighbour has no IAE there)."""
        total = 0.0
        for p, w in self.matched(efficiency):
            value = p.condition_iae.get(condition, math.nan)
            if not (math.isfinite(value) and value > 0):
                return math.nan
            total += w * math.log(value)
        return math.exp(total)

    def efficiency_at(self, iae: float) -> float:
        """The frontier's efficiency at ``iae`` (the nearer end outside the range)."""
        if not (math.isfinite(iae) and iae > 0):
            return math.nan
        return float(np.interp(math.log(iae), self._log_iae, self._eff))

    def dominating(self, iae: float, efficiency: float) -> list[FrontierPoint]:
        """The measured baseline points that dominate (``iae``, ``efficiency``), best IAE first."""
        return sorted((p for p in self.points if p.dominates(iae, efficiency)), key=lambda p: p.iae)

    def compare(self, iae: float, efficiency: float) -> dict[str, Any]:
        """A policy's point against the frontier: ratio, gain, dominance, and whether each match is inside."""
        lo_e, hi_e = self.efficiency_range
        lo_i, hi_i = self.iae_range
        dom = self.dominating(iae, efficiency)
        gain = efficiency - self.efficiency_at(iae) if math.isfinite(efficiency) else math.nan
        return {
            "iae_ratio_matched_efficiency": iae / self.iae_at(efficiency),
            "efficiency_gain_matched_iae": gain,
            "efficiency_inside": bool(math.isfinite(efficiency) and lo_e <= efficiency <= hi_e),
            "iae_inside": bool(lo_i <= iae <= hi_i),
            "dominated": bool(dom),
            "dominated_by_kth": [p.kth for p in dom],
            "matched_baseline": [{"kth": p.kth, "weight": w} for p, w in self.matched(efficiency)],
        }

    def to_json(self) -> dict[str, Any]:
        return {
            "points": [{"kth": p.kth, "mean_iae": p.iae, "mean_efficiency": p.efficiency,
                        "pareto": p in self.pareto} for p in self.points],
            "pareto_kth": [p.kth for p in self.pareto],
            "efficiency_range": list(self.efficiency_range), "iae_range": list(self.iae_range),
        }


def baseline_points(rows: Sequence[dict], valve: str,
                    conditions: Iterable[tuple[float, float]]) -> list[FrontierPoint]:
    """One point per corrected-law baseline ``k_th`` of ``valve`` that covers every one of ``conditions``.

    Rows of the same ``k_th`` from several experiments (a grid baseline and the
    sweep) are the same deterministic roll-outs; the first row of a condition is used.
    """
    want = set(conditions)
    by_kth: dict[float, dict[tuple[float, float], dict]] = {}
    for r in rows:
        if r["valve"] == valve and is_default_baseline(r) and condition_key(r) in want:
            by_kth.setdefault(float(r["kth"]), {}).setdefault(condition_key(r), r)
    out = []
    for kth, sel in by_kth.items():
        if len(sel) != len(want):
            continue
        eff = mean_of(number(r["efficiency"]) for r in sel.values())
        out.append(FrontierPoint(kth, float(np.mean([number(r["iae"]) for r in sel.values()])),
                                 math.nan if eff is None else eff, {c: number(r["iae"]) for c, r in sel.items()}))
    return out


def frontier_rows(rows: Sequence[dict], frontier: Sequence[dict]) -> list[dict]:
    """The rows the frontier is built from: the sweep's and the grid's corrected baselines (same plant, conditions)."""
    return [r for r in [*frontier, *rows] if is_default_baseline(r)]


def parse_kth_sweep(text: str) -> list[float]:
    """A ``k_th`` sweep from ``START:STOP:STEP`` (STOP included) and/or single values, comma or space separated.

    ``"0.4:1:0.1"`` -> 0.4, 0.5, ..., 1.0; ``"0.5:1:0.25,0.98"`` -> 0.5, 0.75, 1.0, 0.98. Every value in (0, 1].
    """
    values: list[float] = []
    for part in text.replace(",", " ").split():
        if ":" in part:
            bits = part.split(":")
            try:
                start, stop, step = (float(b) for b in bits)
            except ValueError:
                raise ValueError(f"k_th sweep {part!r}: expected START:STOP:STEP (three numbers)") from None
            if not (math.isfinite(step) and step > 0 and start <= stop):
                raise ValueError(f"k_th sweep {part!r}: need START <= STOP and STEP > 0")
            count = int(math.floor((stop - start) / step + 1e-9)) + 1
            values += [round(start + i * step, 10) for i in range(count)]
        else:
            try:
                values.append(float(part))
            except ValueError:
                raise ValueError(f"k_th sweep: {part!r} is not a number") from None
    bad = [v for v in values if not (math.isfinite(v) and 0.0 < v <= 1.0)]
    if bad:
        raise ValueError(f"k_th sweep: every k_th must be in (0, 1], got {bad[0]!r}")
    if not values:
        raise ValueError("k_th sweep: no value given")
    return sorted(set(values), reverse=True)


def valve_frontiers(rows: Sequence[dict],
                    conditions: Iterable[tuple[float, float]]) -> dict[str, Frontier]:
    """Per valve in ``rows`` (the corrected baselines'), its frontier on ``conditions``; FrontierError if none."""
    keys = list(conditions)
    out = {}
    for valve in dict.fromkeys(r["valve"] for r in rows if is_default_baseline(r)):
        out[valve] = Frontier(baseline_points(rows, valve, keys))
    return out
