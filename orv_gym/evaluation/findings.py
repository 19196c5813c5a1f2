"""The study's findings over its reference case, its condition grid and its Q_N sweep, checked against our numbers.

The study states its conclusions in words; each :class:`FindingSpec` below is
one of them with the test that decides whether our numbers show it (the
thresholds that turn "several times" or "clearly less" into numbers are named
constants, so a reader can disagree with them in one place). The functions
take the baseline's result rows (the ``--study paper`` rows of
``evaluate.py``, or :func:`simulate_study_rows`, the same runs through
``simulate_arm``) and return one :class:`Finding` per statement: what the
study says, what we measured, and whether it holds.

Rows are dicts with at least ``valve``, ``controller``, ``kth``,
``experiment`` (``"grid"`` or ``"qn_sweep"``), ``dtheta_deg``, ``mass_kg``,
``period_s``, ``qn_lpm``, ``iae``, ``efficiency``, ``dwell_s``,
``tracking_failed`` and ``reslack_count`` (orv_gym.result_rows.CSV_COLUMNS).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..metrics import TRACKING_FAILURE_LAG_FRACTION
from ..params import LPM, ControllerParams, preset
from ..result_rows import is_reference_row, mean_of
from ..simulation import simulate_arm
from ..tasks import PAPER_MASSES_KG, PAPER_RISES_DEG, QN_SWEEP_LPM, REFERENCE_CASE, placed_task

REFERENCE_KTHS = (1.0, 0.95, 0.9, 0.85, 0.8)  # the study's k_th sweep on the reference case
GRID_KTHS = (1.0, 0.8, 0.6, 0.4)  # the study's k_th sweep over the grid
# Two runs count as different when their IAE differs by more than this (relative): "each step a distinct run";
# the same margin decides "the ORV's IAE is below the MVS's" (a 0.2 % difference is a tie, not a finding).
DISTINCT_RELATIVE = 0.01
# ... and two mean efficiencies differ when they differ by more than this (absolute).
DISTINCT_EFFICIENCY = 0.005
# "The MVS only matches the ORV's grid IAE after priming well below k_th = 0.8": at k_th <= 0.7.
WELL_BELOW_KTH = 0.7
# "... and at that k_th it is clearly less efficient than the ORV": by at least this much mean efficiency.
CLEARLY_LESS_EFFICIENT = 0.02
# "The grid-average IAE is several times the reference case's": at least this ratio, for both valves.
SEVERAL_TIMES = 2.0


@dataclass(frozen=True)
class FindingSpec:
    key: int
    statement: str  # the study's statement (spec section 8)
    criterion: str  # how our numbers decide it


FINDINGS: tuple[FindingSpec, ...] = (
    FindingSpec(1, "Reference case, k_th = 1: the ORV's IAE is below the MVS's.",
                "IAE_ORV < IAE_MVS by more than 1 %"),
    FindingSpec(2, "Reference case: the ORV's IAE rises at every step of the k_th sweep 1, 0.95, 0.9, 0.85, 0.8 "
                   "(priming opens port 1 fully to supply and the overshoot negates the gain).",
                "each step's IAE above the previous one by more than 1 %"),
    FindingSpec(3, "Reference case: the MVS's IAE falls at every step of the k_th sweep, each step a distinct run; "
                   "its best is at 0.8.", "each step's IAE below the previous one by more than 1 %"),
    FindingSpec(4, "Grid, k_th = 1: the ORV's mean IAE is below the MVS's.",
                "mean IAE_ORV < mean IAE_MVS by more than 1 %"),
    FindingSpec(5, "Grid, k_th = 1: the ORV's mean efficiency is above the MVS's.",
                f"mean efficiency_ORV > mean efficiency_MVS by more than {DISTINCT_EFFICIENCY:g}"),
    FindingSpec(6, "Grid: the MVS's mean IAE and mean efficiency both fall at every step of its k_th sweep "
                   "1, 0.8, 0.6, 0.4; it matches the ORV's k_th = 1 grid IAE only after priming well below 0.8, "
                   "and is then clearly less efficient than the ORV.",
                f"both fall at every step; the k_th where the MVS's mean IAE reaches the ORV's (interpolated in "
                f"log IAE) is <= {WELL_BELOW_KTH:g}; the MVS's mean efficiency there is at least "
                f"{CLEARLY_LESS_EFFICIENT:g} below the ORV's"),
    FindingSpec(7, "Q_N sweep 4-63 l/min (reference case): the dwell and the error shrink as Q_N grows; at 4 l/min "
                   "the valve cannot supply the flow the trajectory needs and tracking fails.",
                f"IAE falls and the dwell does not grow at every step, for both valves; tracking failed (a lag "
                f"beyond {TRACKING_FAILURE_LAG_FRACTION:g} x the rise) at 4 l/min and not at 63 l/min"),
    FindingSpec(8, "The grid is hard: the grid-average IAE is several times the reference case's, for both valves.",
                f"mean grid IAE / reference-case IAE >= {SEVERAL_TIMES:g} for both valves (k_th = 1)"),
)


@dataclass(frozen=True)
class Finding:
    key: int
    statement: str
    criterion: str
    measured: str  # our numbers, in words
    holds: bool | None  # None: the rows do not have what it needs
    numbers: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"key": self.key, "statement": self.statement, "criterion": self.criterion,
                "measured": self.measured, "holds": self.holds, "numbers": self.numbers}


def _g(value: float | None, spec: str = ".3g") -> str:
    return "n/a" if value is None or not math.isfinite(value) else format(value, spec)


def _steps(values: Sequence[float | None], rising: bool) -> bool:
    """Each value moves in the given direction from the previous one by more than DISTINCT_RELATIVE."""
    if any(v is None for v in values):
        return False
    vals = [float(v) for v in values if v is not None]
    for a, b in zip(vals, vals[1:]):
        if rising and not b > a * (1.0 + DISTINCT_RELATIVE):
            return False
        if not rising and not b < a * (1.0 - DISTINCT_RELATIVE):
            return False
    return True


def _below(a: float, b: float) -> bool:
    """``a`` below ``b`` by more than DISTINCT_RELATIVE."""
    return a < b * (1.0 - DISTINCT_RELATIVE)


class _Rows:
    """Index of the rows of one controller law."""

    def __init__(self, rows: Sequence[Mapping[str, Any]], law: str) -> None:
        self.law = law
        self.rows = [r for r in rows if r.get("kind", "baseline") == "baseline" and r.get("controller") == law]

    def reference(self, valve: str, kth: float) -> Mapping[str, Any] | None:
        return next((r for r in self.rows if r["experiment"] == "grid" and r["valve"] == valve
                     and r["kth"] == kth and is_reference_row(dict(r))), None)

    def grid(self, valve: str, kth: float) -> list[Mapping[str, Any]]:
        return [r for r in self.rows if r["experiment"] == "grid" and r["valve"] == valve and r["kth"] == kth]

    def grid_mean(self, valve: str, kth: float, key: str) -> float | None:
        sel = self.grid(valve, kth)
        return mean_of(r[key] for r in sel) if sel else None

    def qn(self, valve: str) -> list[Mapping[str, Any]]:
        return sorted((r for r in self.rows if r["experiment"] == "qn_sweep" and r["valve"] == valve
                       and r["kth"] == 1.0), key=lambda r: r["qn_lpm"])


def _crossing(kths: Sequence[float], iaes: Sequence[float], effs: Sequence[float], target: float):
    """(k_th, efficiency) where the IAE series first reaches ``target``, linear in k_th on log IAE; None if never."""
    if iaes[0] <= target:
        return kths[0], effs[0]
    for k0, k1, i0, i1, e0, e1 in zip(kths, kths[1:], iaes, iaes[1:], effs, effs[1:]):
        if i0 > target >= i1 > 0.0:
            f = (math.log(i0) - math.log(target)) / (math.log(i0) - math.log(i1))
            return k0 + f * (k1 - k0), e0 + f * (e1 - e0)
    return None


def study_findings(rows: Sequence[Mapping[str, Any]], law: str = "corrected") -> list[Finding]:
    """The eight findings of the study for the rows of one controller law."""
    x = _Rows(rows, law)
    out: list[Finding] = []
    spec = {f.key: f for f in FINDINGS}

    def add(key: int, measured: str, holds: bool | None, **numbers: Any) -> None:
        s = spec[key]
        out.append(Finding(key, s.statement, s.criterion, measured, holds, numbers))

    ref = {v: [x.reference(v, k) for k in REFERENCE_KTHS] for v in ("orv", "mvs")}
    ref_iae = {v: [None if r is None else r["iae"] for r in ref[v]] for v in ref}
    o1, m1 = ref_iae["orv"][0], ref_iae["mvs"][0]
    add(1, f"ORV {_g(o1)}, MVS {_g(m1)} rad s", None if o1 is None or m1 is None else _below(o1, m1),
        orv_iae=o1, mvs_iae=m1)
    for key, valve, rising in ((2, "orv", True), (3, "mvs", False)):
        series = ref_iae[valve]
        text = ", ".join(_g(v) for v in series) + f" rad s at k_th {', '.join(f'{k:g}' for k in REFERENCE_KTHS)}"
        add(key, f"{valve.upper()} {text}", None if any(v is None for v in series) else _steps(series, rising),
            kth=list(REFERENCE_KTHS), iae=series)

    gi = {v: [x.grid_mean(v, k, "iae") for k in GRID_KTHS] for v in ("orv", "mvs")}
    ge = {v: [x.grid_mean(v, k, "efficiency") for k in GRID_KTHS] for v in ("orv", "mvs")}
    n_grid = len(x.grid("orv", 1.0))
    o_iae, m_iae, o_eff, m_eff = gi["orv"][0], gi["mvs"][0], ge["orv"][0], ge["mvs"][0]
    add(4, f"ORV {_g(o_iae)}, MVS {_g(m_iae)} rad s over {n_grid} conditions",
        None if o_iae is None or m_iae is None else _below(o_iae, m_iae), orv_mean_iae=o_iae, mvs_mean_iae=m_iae)
    add(5, f"ORV {_g(o_eff, '.4f')}, MVS {_g(m_eff, '.4f')}",
        None if o_eff is None or m_eff is None else o_eff > m_eff + DISTINCT_EFFICIENCY,
        orv_mean_efficiency=o_eff, mvs_mean_efficiency=m_eff)

    mv = [v for v in gi["mvs"] if v is not None]
    me = [v for v in ge["mvs"] if v is not None]
    if o_iae is not None and o_eff is not None and len(mv) == len(me) == len(GRID_KTHS):
        falls = _steps(mv, rising=False) and all(b < a for a, b in zip(me, me[1:]))
        cross = _crossing(GRID_KTHS, mv, me, o_iae)
        gap = None if cross is None else o_eff - cross[1]
        holds6 = bool(falls and cross is not None and cross[0] <= WELL_BELOW_KTH and gap is not None
                      and gap >= CLEARLY_LESS_EFFICIENT)
        where = ("never within the sweep" if cross is None else
                 f"at k_th {cross[0]:.2f}, where its mean efficiency is {cross[1]:.4f} "
                 f"({gap:+.4f} below the ORV's {o_eff:.4f})")
        add(6, f"MVS mean IAE {', '.join(_g(v) for v in mv)} rad s and mean efficiency "
               f"{', '.join(_g(v, '.4f') for v in me)} at k_th {', '.join(f'{k:g}' for k in GRID_KTHS)}; "
               f"it reaches the ORV's k_th = 1 mean IAE {where}", holds6,
            kth=list(GRID_KTHS), mvs_mean_iae=mv, mvs_mean_efficiency=me, orv_kth1_mean_iae=o_iae,
            crossing_kth=None if cross is None else cross[0],
            mvs_efficiency_at_crossing=None if cross is None else cross[1], efficiency_gap=gap)
    else:
        add(6, "needs the grid at every k_th of the sweep", None)

    qn = {v: x.qn(v) for v in ("orv", "mvs")}
    if all(len(rows_v) >= 2 for rows_v in qn.values()):
        iae_ok = all(_steps([r["iae"] for r in qn[v]], rising=False) for v in qn)
        dwell_ok = all(all(a is not None and b is not None and b <= a + 1e-12 for a, b in
                           zip([r["dwell_s"] for r in qn[v]], [r["dwell_s"] for r in qn[v]][1:])) for v in qn)
        low = {v: next((r for r in qn[v] if abs(r["qn_lpm"] - min(QN_SWEEP_LPM)) < 1e-9), None) for v in qn}
        high = {v: next((r for r in qn[v] if abs(r["qn_lpm"] - max(QN_SWEEP_LPM)) < 1e-9), None) for v in qn}
        fails = all(lo is not None and bool(lo["tracking_failed"]) for lo in low.values()) and \
            all(hi is not None and not bool(hi["tracking_failed"]) for hi in high.values())
        qs = [r["qn_lpm"] for r in qn["orv"]]
        text = "; ".join(
            f"{v.upper()} IAE {', '.join(_g(r['iae']) for r in qn[v])} rad s, dwell "
            f"{', '.join(_g(r['dwell_s'], '.3f') for r in qn[v])} s, largest lag "
            f"{', '.join(_g(r.get('max_lag_deg'), '.1f') for r in qn[v])} deg" for v in qn)
        add(7, f"at Q_N {', '.join(f'{q:g}' for q in qs)} l/min: {text}", iae_ok and dwell_ok and fails,
            qn_lpm=qs, error_shrinks=iae_ok, dwell_shrinks=dwell_ok, fails_at_lowest=fails,
            **{f"{v}_iae": [r["iae"] for r in qn[v]] for v in qn},
            **{f"{v}_dwell_s": [r["dwell_s"] for r in qn[v]] for v in qn},
            **{f"{v}_tracking_failed": [bool(r["tracking_failed"]) for r in qn[v]] for v in qn})
    else:
        add(7, "needs the Q_N sweep", None)

    ratios: dict[str, float | None] = {}
    for v in ("orv", "mvs"):
        grid_mean, ref_one = gi[v][0], ref_iae[v][0]
        ratios[v] = None if grid_mean is None or not ref_one else grid_mean / ref_one
    known = [r for r in ratios.values() if r is not None]
    add(8, f"grid mean / reference case: ORV {_g(ratios['orv'], '.2f')}x, MVS {_g(ratios['mvs'], '.2f')}x",
        None if len(known) < 2 else all(r >= SEVERAL_TIMES for r in known),
        orv_ratio=ratios["orv"], mvs_ratio=ratios["mvs"])
    return out


# ---------------------------------------------------------------------------------------------------
# The same rows without the environments: simulate_arm runs (what the env's residual mode with a zero
# action reproduces exactly), for calibration scans and the readings' comparison.

def _row(valve: str, law: str, kth: float, experiment: str, rise: float, mass: float, qn_lpm: float,
         metrics: Mapping[str, Any], status: str) -> dict[str, Any]:
    first = metrics["recruit_angles_deg"][0] if metrics["recruit_angles_deg"] else None
    return {"kind": "baseline", "valve": valve, "controller": law, "kth": kth, "experiment": experiment,
            "dtheta_deg": rise, "mass_kg": mass, "period_s": REFERENCE_CASE.period_s, "qn_lpm": qn_lpm,
            "recruit_angle_deg": first, "status": status, **{k: v for k, v in metrics.items()
                                                              if k != "recruit_angles_deg"}}


def simulate_study_rows(
    overrides: Mapping[str, Any] | None = None,
    controller: ControllerParams | None = None,
    placement: str = "start_at_-20",
    laws: Sequence[str] = ("corrected",),
    preset_name: str = "default",
    grid: bool = True,
    qn_sweep: bool = True,
    rises_deg: Sequence[float] = PAPER_RISES_DEG,
    masses_kg: Sequence[float] = PAPER_MASSES_KG,
) -> list[dict[str, Any]]:
    """The baseline's rows for :func:`study_findings`: the reference case's k_th sweep, the grid at the grid's
    k_th values, the Q_N sweep; for both valves and every law in ``laws``. ``overrides`` are dotted plant
    parameters (``{"valve.nominal_pressure_drop_pa": 3.5e6}``), ``controller`` the baseline's design
    (its ``kth`` and ``law`` are set per run)."""
    from dataclasses import replace

    overrides = dict(overrides or {})
    design = controller or ControllerParams()
    nominal_qn = preset(preset_name, **overrides).valve.nominal_flow_m3_s / LPM
    rows: list[dict[str, Any]] = []
    for valve in ("orv", "mvs"):
        plant = preset(preset_name, valve_type=valve, **overrides)
        for law in laws:
            grid_kths = sorted(set(GRID_KTHS) | set(REFERENCE_KTHS), reverse=True)
            cells = [(r, m) for r in rises_deg for m in masses_kg] if grid else []
            if REFERENCE_CASE.rise_deg not in rises_deg or REFERENCE_CASE.tip_mass_kg not in masses_kg or not grid:
                cells.append((REFERENCE_CASE.rise_deg, REFERENCE_CASE.tip_mass_kg))
            for kth in grid_kths:
                for rise, mass in cells:
                    on_ref = rise == REFERENCE_CASE.rise_deg and mass == REFERENCE_CASE.tip_mass_kg
                    if kth not in GRID_KTHS and not on_ref:
                        continue
                    task = placed_task(rise, mass, placement)
                    result = simulate_arm(plant, task, replace(design, kth=kth, law=law))
                    rows.append(_row(valve, law, kth, "grid", rise, mass, nominal_qn, result.metrics, result.status))
            if qn_sweep:
                for q in QN_SWEEP_LPM:
                    p = preset(preset_name, valve_type=valve, **{**overrides, "valve.nominal_flow_m3_s": q * LPM})
                    result = simulate_arm(p, REFERENCE_CASE, replace(design, kth=1.0, law=law))
                    rows.append(_row(valve, law, 1.0, "qn_sweep", REFERENCE_CASE.rise_deg,
                                     REFERENCE_CASE.tip_mass_kg, q, result.metrics, result.status))
    return rows


def recruitment_facts(rows: Sequence[Mapping[str, Any]], law: str = "corrected") -> dict[str, Any]:
    """The reference case's recruitment facts (k_th = 1): recruitment angle, dips, re-slacks, late errors."""
    x = _Rows(rows, law)
    out: dict[str, Any] = {}
    for valve in ("orv", "mvs"):
        r = x.reference(valve, 1.0)
        if r is None:
            continue
        out[valve] = {k: r.get(k) for k in ("recruit_angle_deg", "dip_deg", "dwell_s", "reslack_count",
                                            "late_error_deg", "iae", "efficiency")}
    grid1 = {v: x.grid(v, 1.0) for v in ("orv", "mvs")}
    out["grid_reslacks"] = {v: int(np.nansum([r["reslack_count"] or 0 for r in grid1[v]])) for v in grid1}
    out["grid_recruiting"] = {v: sum(1 for r in grid1[v] if r.get("recruit_angle_deg") is not None) for v in grid1}
    out["grid_conditions"] = len(grid1["orv"])
    return out
