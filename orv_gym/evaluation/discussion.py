"""The closing discussion of docs/reproduction.md: prose templates filled with the study's numbers.

Each bullet states one of the study's findings the specification quotes, our
number for it, and whether (and why) they agree. Only text lives here; the
numbers come in from :func:`orv_gym.evaluation.study.study_report`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import VALVES
from ..result_rows import is_reference_row, mean_of
from ..text import fmt


def discussion(grid: Sequence[dict], qn: Sequence[dict], refs: dict[str, dict | None], kths: Sequence[float],
               bench: dict[str, Any] | None, mean_o: float | None, mean_m: float | None,
               diffs: Sequence[float]) -> list[str]:
    """The report's closing bullets: where our numbers agree with the study's findings and where they do not."""
    text = []
    o, m = refs.get("orv"), refs.get("mvs")
    if o is not None and m is not None:
        text.append(
            f"* **Recruitment angle.** Muscle 2 is recruited at {fmt(o['recruit_angle_deg'], '.2f')} deg (ORV) and "
            f"{fmt(m['recruit_angle_deg'], '.2f')} deg (MVS); the study reports about -13 deg. This agreement is "
            "by construction: the bundle's rest offset x_b0 = 14 mm was calibrated for it (docs/model.md §11), "
            "so it is not an independent confirmation."
        )
        text.append(
            f"* **Dip at recruitment.** The MVS dips {fmt(m['dip_deg'], '.2f')} deg, as the study's about 2 deg "
            f"(again a calibrated quantity: dp_N = 3.5 MPa was chosen for it). The ORV dips only "
            f"{fmt(o['dip_deg'], '.2f')} deg: the gap the calibration states (0.77 vs about 2 deg). In our ORV, "
            "the shared spool chamber lets muscle 1's fluid cross-flow into the slack muscle 2 when port 2 opens, "
            "and with the `min` cross-flow rule no variant that keeps cross-flow reaches 2 deg (`max` gives "
            "0.26 deg with a 6.4 deg overshoot; only `none`, the MVS in ORV clothing, gives 2 deg). We keep the gap "
            "rather than tune it away."
        )
        text.append(
            f"* **After recruitment.** Both architectures overshoot once muscle 2 turns taut: max abs error "
            f"{fmt(o['max_abs_error_deg'], '.2f')} deg (ORV) and {fmt(m['max_abs_error_deg'], '.2f')} deg (MVS), "
            "in the second half of the rise (the calibration's ~3 deg post-recruitment overshoot). The PI alone "
            "absorbs the step in force when the second muscle takes load; the study says tracking is accurate "
            "until recruitment and reports nothing after it, so this is a difference we cannot check against it."
        )
    # k_th
    def ratio(valve, k):
        sel = mean_of(r["iae"] for r in grid if r["valve"] == valve and r["kth"] == k)
        one = mean_of(r["iae"] for r in grid if r["valve"] == valve and r["kth"] == 1.0)
        return None if sel is None or not one else sel / one

    lower = [k for k in kths if k < 1.0]
    if lower:
        r_m = {k: ratio("mvs", k) for k in lower}
        r_o = {k: ratio("orv", k) for k in lower}
        mvs_helps = all(v is not None and v < 1.0 for v in r_m.values())
        orv_no = all(v is not None and v >= 0.99 for v in r_o.values())
        ref_dip = {v: {r["kth"]: r["dip_deg"] for r in grid if r["valve"] == v and is_reference_row(r)} for v in VALVES}
        k95 = 0.95 if 0.95 in lower else lower[0]
        sentence = (
            f"* **Priming (k_th < 1).** Over the grid the MVS's mean IAE falls to "
            f"{fmt(r_m[k95], '.2f')}x its k_th = 1 value at k_th = {k95:g} and to {fmt(r_m[lower[-1]], '.2f')}x at "
            f"{lower[-1]:g}; on the reference case its dip goes from {fmt(ref_dip['mvs'].get(1.0), '.2f')} to "
            f"{fmt(ref_dip['mvs'].get(k95), '.2f')} deg at k_th = {k95:g}. The ORV gains nothing: "
            f"{fmt(r_o[k95], '.3f')}x at {k95:g}, then worse, {fmt(r_o[lower[-1]], '.1f')}x at {lower[-1]:g} "
            f"(reference-case dip {fmt(ref_dip['orv'].get(k95), '.2f')} deg at {k95:g}, "
            f"{fmt(ref_dip['orv'].get(lower[-1]), '.2f')} deg at {lower[-1]:g}): to prime muscle k+1 the ORV's "
            "spool must pass port k, which it then opens fully, so muscle k can no longer be metered."
        )
        if mvs_helps and orv_no:
            sentence += " This is the study's finding, qualitatively."
        else:
            sentence += " This departs from the study's finding (priming helps the MVS, not the ORV) where noted."
        eff_m = {k: mean_of(r["efficiency"] for r in grid if r["valve"] == "mvs" and r["kth"] == k) for k in kths}
        sentence += (
            f" Priming costs the MVS efficiency (mean {fmt(eff_m.get(1.0), '.3f')} at k_th = 1, "
            f"{fmt(eff_m.get(lower[-1]), '.3f')} at {lower[-1]:g}): muscle 2 is filled before it is needed. "
            "How much fluid priming delivers is our design (docs/model.md §7: 10 % of stroke until 10 kPa, then a "
            "5 kPa hold); the study does not give it, so the size of these effects is ours."
        )
        text.append(sentence)
    # Q_N
    if qn:
        lines = []
        for v in VALVES:
            sel = sorted((r for r in qn if r["valve"] == v), key=lambda r: r["qn_lpm"])
            if not sel:
                continue
            dw = ", ".join(f"{fmt(r['dwell_s'], '.3f')} s" for r in sel)
            ia = ", ".join(fmt(r["iae"], ".2g") for r in sel)
            lines.append(f"{v.upper()} dwell {dw}; IAE {ia}")
        qs = sorted({r["qn_lpm"] for r in qn})
        low = [r for r in qn if r["qn_lpm"] == qs[0]]
        top = [r for r in qn if r["qn_lpm"] == qs[-1]]
        low_err = max(r["max_abs_error_deg"] for r in low)
        top_err = max(r["max_abs_error_deg"] for r in top)
        dwell_falls, trend = {}, {}
        for v in VALVES:
            sel = sorted((r for r in qn if r["valve"] == v), key=lambda r: r["qn_lpm"])
            d = [r["dwell_s"] for r in sel]
            if d and all(x is not None for x in d):
                dwell_falls[v] = all(b <= a + 1e-9 for a, b in zip(d, d[1:]))
                grows = all(b >= a - 1e-9 for a, b in zip(d, d[1:]))
                shortest = sel[int(np.argmin(d))]["qn_lpm"]
                trend[v] = ("shortens with Q_N" if dwell_falls[v] else "grows with Q_N" if grows else
                            "is not monotone in Q_N") + f", shortest at {shortest:g} l/min"
        text.append(
            f"* **Nominal flow Q_N** ({', '.join(f'{q:g}' for q in qs)} l/min): " + "; ".join(lines) + ". "
            f"At {qs[0]:g} l/min tracking fails as in the study: the valve cannot pass the flow the rise needs, the "
            f"arm falls behind before recruitment (max abs error {low_err:.1f} deg against {top_err:.1f} deg at "
            f"{qs[-1]:g} l/min) and recruits early in angle. "
            + ("Our dwell does shorten monotonically with Q_N, as in the study."
               if dwell_falls and all(dwell_falls.values()) else
               "Our dwell does **not** shorten with Q_N as the study's does ("
               + "; ".join(f"{v.upper()}: it {t}" for v, t in trend.items())
               + "). Our reading: the baseline's feedforward inverts the "
               "orifice law with the same Q_N as the plant, so at a larger Q_N it opens the port proportionally "
               "less and the flow into the slack muscle is set by the controller (feedforward plus its PI state "
               "at recruitment) rather than by the valve's capacity; at low Q_N the arm already lags at "
               "recruitment and the wound-up PI opens port 2 wider, so muscle 2 de-slacks sooner. The study's "
               "controller details and its dwell measure are not in our specification; we report ours as is.")
        )
    if mean_o is not None and mean_m is not None:
        wins = sum(d > 1e-6 for d in diffs)
        ties = sum(abs(d) <= 1e-6 for d in diffs)
        text.append(
            f"* **Efficiency.** Mean over the grid at k_th = 1: ORV {mean_o:.4f}, MVS {mean_m:.4f} "
            f"(ORV higher in {wins}, equal to 1e-6 in {ties}, lower in {len(diffs) - wins - ties} of {len(diffs)} "
            "conditions). Where one muscle suffices (light loads) the two are the same machine and tie; "
            "where muscle 2 is recruited they differ by the ORV's cross-flow and its port-k-fully-open state. "
            "The study compares the two architectures' efficiency on this grid; its values are not in our "
            "specification, so we state ours without a numeric comparison. Our E_in is the spec's "
            "`integral P_s sum V_i' dt` (geometric volume), not the supply's hydraulic energy (`energy_supply_j`)."
        )
    if bench is not None:
        seq = "in sequence" if bench.get("sequential") else "NOT in sequence"
        first = bench.get("first_pressurized_s") or [None, None]
        text.append(
            f"* **Bench.** The muscles pressurize {seq} (half pressure at {fmt(first[0], '.2f')} s and "
            f"{fmt(first[1], '.2f')} s); the source droops to {fmt(bench['supply_min_while_m1_fills_kpa'], '.1f')} "
            f"kPa from {fmt(bench['supply_start_kpa'], '.0f')} kPa while muscle 1 fills, and when port 2 opens "
            f"muscle 1 dips by {fmt(bench['muscle1_dip_after_port2_kpa'], '.1f')} kPa (the source by "
            f"{fmt(bench['supply_dip_after_port2_kpa'], '.1f')} kPa): the three features the study describes, "
            "qualitatively. The sizes depend on values the study does not give (the regulator, the load damping "
            "of 100 N s/m that we chose, docs/model.md §6)."
        )
    text.append(
        "* **Why numbers differ in general.** The calibrated choices of docs/model.md §11 (dp_N = 3.5 MPa per land "
        "instead of the printed 350 kPa, the `min` cross-flow rule, the tip mass as a gravity load only) were made "
        "to match the reference-case recruitment angle and MVS dip; everything else (the grid, the k_th and Q_N "
        "sweeps, the bench) follows from them without further tuning. The controller runs at 1 kHz on sampled "
        "sensors, and its priming and anti-windup are our designs."
    )
    return text
