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
               diffs: Sequence[float], law_grid: Sequence[dict] = (),
               law_refs: dict[tuple[str, str], dict] | None = None) -> list[str]:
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
            f"* **Dip at recruitment.** The ORV dips {fmt(o['dip_deg'], '.2f')} deg, the study's about 2 deg (its "
            "reference-case run is the ORV's). This is a calibrated quantity: the valve flow coefficient (dp_N = "
            "40 MPa at Q_N = 63 l/min) was fitted to it (docs/model.md §11), so it is not an independent "
            f"confirmation. The MVS then dips {fmt(m['dip_deg'], '.2f')} deg, with a dwell of "
            f"{fmt(m['dwell_s'], '.3f')} s against the ORV's {fmt(o['dwell_s'], '.3f')} s: the MVS's dwell is the "
            "longer, as the study says (its muscle 2 fills from the supply only, the ORV's also from muscle 1 "
            "through the shared gallery)."
        )
    if law_refs:
        def ref(valve, law, key, spec):
            r = law_refs.get((valve, law))
            return "n/a" if r is None else fmt(r[key], spec)

        def totals(law):
            sel = [r for r in law_grid if r.get("controller") == law and r["kth"] == 1.0]
            return (fmt(sum(r["reslack_count"] or 0 for r in sel), "g"),
                    fmt(sum((r["reslack_count"] or 0) > 0 for r in sel), "g"))

        (s_tot, s_cond), (c_tot, c_cond) = totals("study"), totals("corrected")
        text.append(
            "* **After recruitment (both controller laws).** With the study's printed law the recruited muscle "
            f"goes slack again {ref('orv', 'study', 'reslack_count', 'g')} (ORV) and "
            f"{ref('mvs', 'study', 'reslack_count', 'g')} (MVS) times on the reference case, and the largest "
            f"error from 0.15 s after recruitment is {ref('orv', 'study', 'late_error_deg', '.2f')} and "
            f"{ref('mvs', 'study', 'late_error_deg', '.2f')} deg; with the corrected law (the default) "
            f"{ref('orv', 'corrected', 'reslack_count', 'g')} and {ref('mvs', 'corrected', 'reslack_count', 'g')} "
            f"times, {ref('orv', 'corrected', 'late_error_deg', '.2f')} and "
            f"{ref('mvs', 'corrected', 'late_error_deg', '.2f')} deg. Over the grid at k_th = 1, both valves, "
            "re-slacks: "
            f"{s_tot} in {s_cond} runs (study law) against {c_tot} in {c_cond} (corrected). The MVS's late "
            "error stays above 1 deg under either law: its muscle 2 turns taut only after its longer dwell, at "
            "the full dip, and from there the arm can be pushed but hardly braked (muscle 2's share of the force "
            "is small and a muscle cannot push back), so it recovers over the rest of the rise. The study says "
            "tracking is accurate until recruitment and reports nothing after it."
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
            orv_gains = [k for k in lower if r_o[k] is not None and r_o[k] < 0.99]
            mvs_loses = [k for k in lower if r_m[k] is None or r_m[k] >= 1.0]
            parts = []
            if orv_gains:
                parts.append("the ORV gains a little at k_th = " + ", ".join(f"{k:g} ({fmt(r_o[k], '.3f')}x)"
                                                                          for k in orv_gains)
                             + ", where port 1 is opened fully only shortly before muscle 1 would saturate anyway")
            if mvs_loses:
                parts.append("the MVS does not gain at k_th = " + ", ".join(f"{k:g}" for k in mvs_loses))
            sentence += (" The study's finding (priming helps the MVS, not the ORV) holds except that "
                         + "; ".join(parts) + ".")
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
        recruit_trend = "; ".join(
            f"{v.upper()} " + ", ".join(f"{fmt(r['recruit_angle_deg'], '.1f')}" for r in
                                       sorted((r for r in qn if r["valve"] == v), key=lambda r: r["qn_lpm"]))
            + " deg" for v in VALVES if any(r["valve"] == v for r in qn))
        text.append(
            f"* **Nominal flow Q_N** ({', '.join(f'{q:g}' for q in qs)} l/min): " + "; ".join(lines) + ". "
            f"At {qs[0]:g} l/min tracking fails as in the study: the valve cannot pass the flow the rise needs, the "
            f"arm falls behind before recruitment (max abs error {low_err:.1f} deg against {top_err:.1f} deg at "
            f"{qs[-1]:g} l/min) and recruits early in angle. "
            + ("Our dwell does shorten monotonically with Q_N, as in the study."
               if dwell_falls and all(dwell_falls.values()) else
               "Our dwell does **not** shorten with Q_N as the study's does ("
               + "; ".join(f"{v.upper()}: it {t}" for v, t in trend.items())
               + "). The evidence (`benchmarks/qn_dwell.py`, `benchmarks/results/qn_dwell.json`): at a lower Q_N "
               "the arm already lags before recruitment and is recruited lower (" + recruit_trend + "), so "
               "muscle 2 has gone less slack when it is recruited and must take less fluid; the dwell counts "
               "from the recruitment instant, so it comes out shorter. The fill rate over the dwell grows with "
               "Q_N only up to about 16 l/min and then levels off: above that the controller (its feedforward "
               "inverts the orifice law with the plant's own Q_N, plus the PI state), not the valve's capacity, "
               "sets the opening into the slack muscle. The study's dwell measure and controller details are "
               "not in our specification; we report ours as is.")        )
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
        "* **Why numbers differ in general.** The calibrated choices of docs/model.md §11 (the valve flow "
        "coefficient, as dp_N = 40 MPa at the table's Q_N = 63 l/min, instead of the printed 350 kPa or the G761's "
        "3.5 MPa; the `min` cross-flow rule; the tip mass as a gravity load only; x_b0 = 14 mm) were made to match "
        "the reference-case recruitment angle and the ORV's dip; everything else (the grid, the k_th and Q_N "
        "sweeps, the bench) follows from them without further tuning. The controller runs at 1 kHz on sampled "
        "sensors; its priming, its anti-windup and the corrected law's additions (docs/model.md §7) are our "
        "designs."
    )
    return text
