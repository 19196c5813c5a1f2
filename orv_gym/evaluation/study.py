"""The study's parametric studies with the baseline (``evaluate --study paper``): the bench, figures, the report.

:func:`write_study` writes the figures under ``docs/figures/`` and
``docs/reproduction.md`` (:func:`study_report`; its closing discussion, prose
templates filled with our numbers, is :mod:`.discussion`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import VALVES
from ..atomic_files import atomic_write_text
from ..metrics import TRACKING_FAILURE_LAG_FRACTION
from ..params import preset
from ..plotting import (
    plot_bench,
    plot_efficiency_maps,
    plot_efficiency_vs_iae,
    plot_iae_heatmaps,
    plot_qn_sweep,
    plot_trajectories,
    plot_vs_kth,
)
from ..result_rows import is_default_baseline, is_reference_row, mean_of, select_rows
from ..simulation import simulate_bench
from ..tasks import RISE_PLACEMENTS
from ..text import fmt
from ..versions import LATEST_VERSION, VERSIONS
from .conditions import Condition
from .discussion import discussion
from .findings import study_findings
from .formatting import markdown_table
from .tables import kth_table


def run_bench() -> dict[str, Any]:
    """The bench validation experiment; returns its metrics, the muscle-1 dip and the sampled series."""
    params = preset("bench")
    result = simulate_bench(params)
    tr = result.trajectory
    p1, p2, ps = tr.muscle_pressures[:, 0], tr.muscle_pressures[:, 1], tr.supply_pressure
    w = params.valve.rated_stroke_m
    first = [int(np.argmax(p > 0.5 * p[-1])) for p in (p1, p2)]
    i_open = int(np.argmax(tr.spool[:, 0] > 2 * w))  # port 2 starts to open to supply at s = 2w
    window = slice(i_open, min(i_open + 500, len(p1)))
    out = dict(result.metrics)
    out.update({
        "status": result.status,
        "supply_start_kpa": float(ps[0] / 1e3),
        "supply_min_while_m1_fills_kpa": float(ps[: first[0] + 200].min() / 1e3),
        "port2_opens_s": float(tr.time[i_open]),
        "muscle1_before_port2_kpa": float(p1[i_open - 1] / 1e3),
        "muscle1_dip_after_port2_kpa": float((p1[i_open - 1] - p1[window].min()) / 1e3),
        "supply_dip_after_port2_kpa": float((ps[i_open - 1] - ps[window].min()) / 1e3),
        "sequential": bool(0 < first[0] < first[1]),
        "result": result,
    })
    return out


def _rel_path(path: Path, start: Path) -> str:
    try:
        return os.path.relpath(path, start)
    except ValueError:
        return str(path)


READINGS_RESULTS = Path(__file__).resolve().parents[2] / "benchmarks" / "results" / "findings_readings.json"


def _placement_words(placement: str) -> str:
    anchor, angle = RISE_PLACEMENTS[placement]
    return f"each rise {'starting' if anchor == 'start' else 'ending'} at {angle:g} deg (`{placement}`)"


def _holds_word(holds: bool | None) -> str:
    return "n/a" if holds is None else ("**yes**" if holds else "no")


def findings_section(rows: Sequence[dict], docs: Path) -> list[str]:
    """The study's eight findings against our numbers, both laws (orv_gym.evaluation.findings)."""
    laws = [law for law in ("corrected", "study") if any(r.get("controller") == law for r in rows)]
    if not laws:
        return []
    by_law = {law: study_findings(rows, law) for law in laws}
    header = ["#", "the study", "criterion", "our numbers (corrected law)", "holds (corrected law)"]
    if "study" in by_law:
        header += ["our numbers (study's law)", "holds (study's law)"]
    body = []
    for i, f in enumerate(by_law[laws[0]]):
        line = [str(f.key), f.statement, f.criterion, f.measured, _holds_word(f.holds)]
        if "study" in by_law:
            g = by_law["study"][i]
            line += [g.measured, _holds_word(g.holds)]
        body.append(line)
    held = {law: [f.key for f in fs if f.holds] for law, fs in by_law.items()}
    law_names = {"corrected": "the corrected law", "study": "the study's law"}
    out = ["## Findings: the study's statements against our numbers", "",
           "The study states its conclusions over its reference case, its grid and its Q_N sweep; each row is one "
           "of them with the test that decides it (the thresholds are constants of "
           "`orv_gym.evaluation.findings`). Held: "
           + "; ".join(f"{', '.join(map(str, keys)) or 'none'} ({law_names[law]})" for law, keys in held.items())
           + ". Why the others do not, with the evidence: "
           "docs/model.md §11.", "", markdown_table(header, body), ""]
    out += readings_paragraph(docs)
    return out


def readings_paragraph(docs: Path) -> list[str]:
    """The other readings of the ORV's flow, from benchmarks/results/findings_readings.json (if it was run)."""
    if not READINGS_RESULTS.is_file():
        return []
    import json

    data = json.loads(READINGS_RESULTS.read_text())
    body = []
    for r in data.get("readings", []):
        if "laws" not in r:
            continue
        for law, block in r["laws"].items():
            held = [f["key"] for f in block["findings"] if f["holds"]]
            facts = block["facts"]
            body.append((r["reading"], f"`{r['placement']}`", law, f"{r['fit']['dp_pa'] / 1e6:.3g}",
                         ", ".join(map(str, held)) or "none",
                         f"{facts['orv']['reslack_count']} / {facts['mvs']['reslack_count']}",
                         f"{facts['grid_reslacks']['orv']} / {facts['grid_reslacks']['mvs']}"))
    # a path, not a link: the table is a file of the checkout, outside the documentation site's pages
    table = READINGS_RESULTS.with_suffix(".md").relative_to(READINGS_RESULTS.parents[2]).as_posix()
    return ["### Every reading of the ORV's flow", "",
            "Each reading with its own flow coefficient fitted to the ORV's 2 deg dip (docs/model.md §3, §11); "
            f"`python benchmarks/findings_readings.py`, every number in its table, `{table}`.", "",
            markdown_table(("reading", "placement", "law", "fitted dp_N (MPa)", "findings held",
                            "re-slacks, reference case (ORV / MVS)", "re-slacks, grid (ORV / MVS)"), body), ""]


def study_report(rows: Sequence[dict], bench: dict[str, Any] | None, figures: dict[str, Path], docs: Path,
                 conditions: Sequence[Condition], valves: Sequence[str], command: str, wall_s: float,
                 version: str = LATEST_VERSION) -> str:
    """docs/reproduction.md: the study's parametric studies with the baseline, and how our numbers compare."""
    grid_all = [r for r in rows if r["experiment"] == "grid" and r["kind"] == "baseline"]
    qn_all = [r for r in rows if r["experiment"] == "qn_sweep"]
    # sections 1-5 show the default (corrected) law; section 6 sets both laws side by side
    grid = [r for r in grid_all if is_default_baseline(r)]
    qn = [r for r in qn_all if is_default_baseline(r)]
    base1 = select_rows(grid, kth=1.0)
    refs = {v: next((r for r in base1 if r["valve"] == v and is_reference_row(r)), None) for v in valves}
    kths = sorted({r["kth"] for r in grid}, reverse=True)
    fig = {k: _rel_path(p, docs) for k, p in figures.items()}
    dyn = VERSIONS[version]
    n_cond = len(conditions)
    rises = sorted({c.dtheta_deg for c in conditions})
    masses = sorted({c.mass_kg for c in conditions})
    out = [
        "# Reproduction of the study's parametric studies",
        "",
        "Generated by `" + command + "` (the baseline controller through the same environment roll-out and "
        f"metric code as any policy; {wall_s:.1f} s wall). Raw rows: `results.csv` in the evaluation's --out "
        "folder. Numbers are ours; the study's findings quoted are the ones the specification states "
        "(recruitment at about -13 deg with a dip of about 2 deg in the reference case, priming helps the MVS "
        "but not the ORV, the dwell shortens with Q_N and tracking fails at 4 l/min, the bench's sequential "
        "pressurization with its dips); we quote no other study numbers.",
        "",
        f"Grid: {n_cond} condition(s), rise in {{{', '.join(f'{d:g}' for d in rises)}}} deg x tip mass in "
        f"{{{', '.join(f'{m:g}' for m in masses)}}} kg, T = 0.5 s, {_placement_words(dyn.rise_placement)}; the "
        f"`-{dyn.name}` envs' plant (preset `{dyn.preset_name}`, docs/model.md), 2 muscles. IAE in rad s over "
        "[0, T]; efficiency = bundle work / E_in; dip = largest reference - angle in the 0.15 s after "
        "recruitment; dwell = time from recruitment until muscle 2 exceeds 1 kPa (de-slacked); tracking failed = "
        f"a lag beyond {TRACKING_FAILURE_LAG_FRACTION:g} x the rise.",
        "",
        "Sections 1-5 use the default baseline, the corrected law (docs/model.md §7); section 6 compares it "
        "with the study's printed law on every condition and every k_th.",
        "",
        *findings_section(rows, docs),
        "## 1. Reference case (20 deg, 2.2 kg, k_th = 1)",
        "",
    ]
    ref_rows = [(v.upper(), fmt(r["recruit_angle_deg"], ".2f"), fmt(r["dip_deg"], ".2f"),
                 fmt(r["max_abs_error_deg"], ".2f"), fmt(r["dwell_s"], ".3f"), fmt(r["iae"]),
                 fmt(r["efficiency"], ".4f"), r["status"]) for v, r in refs.items() if r is not None]
    if ref_rows:
        out += [markdown_table(("valve", "recruitment (deg)", "dip (deg)", "max abs error (deg)", "dwell (s)",
                                "IAE (rad s)", "efficiency", "status"), ref_rows), ""]
    else:
        out += ["The reference case is not on this grid.", ""]
    if "trajectories" in fig:
        out += [f"![reference-case trajectories]({fig['trajectories']})", ""]
    out += [
        "## 2. Priming threshold k_th",
        "",
        "Baseline for each k_th in the study's sweep, averaged over the grid (IAE / k_th=1: the ratio of "
        "the grid means) and on the reference case.",
        "",
        kth_table(grid),
        "",
    ]
    if "kth" in fig:
        out += [f"![IAE and efficiency against k_th]({fig['kth']})", ""]
    out += ["## 3. Efficiency, ORV against MVS (k_th = 1)", ""]
    index = {(r["valve"], r["dtheta_deg"], r["mass_kg"]): r for r in base1}
    eff_rows, diffs = [], []
    for c in conditions:
        o, m = index.get(("orv", c.dtheta_deg, c.mass_kg)), index.get(("mvs", c.dtheta_deg, c.mass_kg))
        if o is None or m is None:
            continue
        d = None if o["efficiency"] is None or m["efficiency"] is None else o["efficiency"] - m["efficiency"]
        if d is not None:
            diffs.append(d)
        eff_rows.append((f"{c.dtheta_deg:g}", f"{c.mass_kg:g}", fmt(o["iae"]), fmt(m["iae"]),
                         fmt(o["efficiency"], ".4f"), fmt(m["efficiency"], ".4f"), fmt(d, "+.4f")))
    mean_o = mean_of(r["efficiency"] for r in base1 if r["valve"] == "orv")
    mean_m = mean_of(r["efficiency"] for r in base1 if r["valve"] == "mvs")
    if eff_rows:
        eff_rows.append(("**mean**", "", fmt(mean_of(r["iae"] for r in base1 if r["valve"] == "orv")),
                         fmt(mean_of(r["iae"] for r in base1 if r["valve"] == "mvs")), fmt(mean_o, ".4f"),
                         fmt(mean_m, ".4f"), fmt(mean_of(diffs), "+.4f")))
        out += [markdown_table(("rise (deg)", "mass (kg)", "ORV IAE", "MVS IAE", "ORV efficiency",
                                "MVS efficiency", "ORV - MVS"), eff_rows), ""]
    else:
        out += ["(needs both valves)", ""]
    for key, alt in (("efficiency", "efficiency maps"), ("heatmaps", "IAE over the grid"),
                     ("eff_vs_iae", "efficiency against IAE")):
        if key in fig:
            out += [f"![{alt}]({fig[key]})", ""]
    out += ["## 4. Nominal flow Q_N (reference case, k_th = 1)", ""]
    qn_rows = [(f"{r['qn_lpm']:g}", r["valve"].upper(), fmt(r["iae"]), fmt(r["max_abs_error_deg"], ".2f"),
                fmt(r["recruit_angle_deg"], ".2f"), fmt(r["dip_deg"], ".2f"), fmt(r["dwell_s"], ".3f"),
                fmt(r["efficiency"], ".4f"), r["status"])
               for r in sorted(qn, key=lambda r: (r["valve"], r["qn_lpm"]))]
    if qn_rows:
        out += [markdown_table(("Q_N (l/min)", "valve", "IAE (rad s)", "max abs error (deg)", "recruitment (deg)",
                                "dip (deg)", "dwell (s)", "efficiency", "status"), qn_rows), ""]
    if "qn" in fig:
        out += [f"![Q_N sweep]({fig['qn']})", ""]
    out += ["## 5. Bench validation experiment (preset `bench`)", ""]
    if bench is not None:
        first = bench.get("first_pressurized_s") or []
        final = bench.get("final_pressures_kpa") or []
        out += [markdown_table(("quantity", "value"), [
            ("source pressure at the start (kPa)", fmt(bench["supply_start_kpa"], ".1f")),
            ("source minimum while muscle 1 fills (kPa)", fmt(bench["supply_min_while_m1_fills_kpa"], ".1f")),
            *[(f"muscle {i + 1} at half its final pressure (s)", fmt(t, ".3f")) for i, t in enumerate(first)],
            ("port 2 starts to open (spool at 2w) (s)", fmt(bench["port2_opens_s"], ".3f")),
            ("muscle 1 dip after port 2 opens (kPa)", fmt(bench["muscle1_dip_after_port2_kpa"], ".2f")),
            ("source dip after port 2 opens (kPa)", fmt(bench["supply_dip_after_port2_kpa"], ".2f")),
            *[(f"muscle {i + 1} final pressure (kPa)", fmt(p, ".1f")) for i, p in enumerate(final)],
            ("status", bench["status"]),
        ]), ""]
        if "bench" in fig:
            out += [f"![bench pressures]({fig['bench']})", ""]
    else:
        out += ["(the bench runs with the ORV only; not requested)", ""]
    law_refs = {(r["valve"], r["controller"]): r for r in grid_all if r["kth"] == 1.0 and is_reference_row(r)}
    out += recruitment_fidelity_section(grid_all, qn_all, valves)
    out += ["## 7. Discussion: where our numbers agree with the study and where they do not", ""]
    out += discussion(grid, qn, refs, kths, bench, mean_o, mean_m, diffs, law_grid=grid_all, law_refs=law_refs)
    return "\n".join(out) + "\n"


def recruitment_fidelity_section(grid_all: Sequence[dict], qn_all: Sequence[dict], valves: Sequence[str]) -> list[str]:
    """Section 6: re-slacks, late error, dip and dwell for both controller laws, every condition and every k_th."""
    laws = [law for law in ("study", "corrected") if any(r.get("controller") == law for r in grid_all)]
    out = ["## 6. Recruitment fidelity: the study's printed law against the corrected law", "",
           "re-slack = times the recruited muscle went slack again after it first turned taut, while the "
           "reference rises; late = largest |error| (deg) from 0.15 s after recruitment to the end of the rise; "
           "dip and dwell as above; n/a where muscle 2 is not recruited (or, for late, recruited within the last "
           "0.15 s). Columns `results.csv`: `reslack_count`, `late_error_deg`, `dip_deg`, `dwell_s`, `controller`.",
           ""]
    if len(laws) < 2:
        return out + ["(both laws are needed: run with --study paper)", ""]
    index = {(r["valve"], r["controller"], r["kth"], r["dtheta_deg"], r["mass_kg"]): r for r in grid_all}
    law_columns = [f"{law} {name}" for law in laws
                   for name in ("re-slack", "late (deg)", "dip (deg)", "dwell (s)", "IAE")]
    header = ["rise (deg)", "mass (kg)", "valve", *law_columns]
    conds = sorted({(r["dtheta_deg"], r["mass_kg"]) for r in grid_all if r["kth"] == 1.0})

    def cells(r):
        if r is None:
            return ["-"] * 5
        return [fmt(r["reslack_count"], "g"), fmt(r["late_error_deg"], ".2f"), fmt(r["dip_deg"], ".2f"),
                fmt(r["dwell_s"], ".3f"), fmt(r["iae"])]

    body = []
    for d, m in conds:
        for v in valves:
            line = [f"{d:g}", f"{m:g}", v.upper()]
            for law in laws:
                line += cells(index.get((v, law, 1.0, d, m)))
            body.append(line)
    out += ["### Every condition of the grid (k_th = 1)", "", markdown_table(header, body), ""]
    all_kths = sorted({r["kth"] for r in grid_all}, reverse=True)
    if len(all_kths) > 1:
        header = ["k_th", "valve"]
        for law in laws:
            header += [f"{law} re-slacks (conditions)", f"{law} max late (deg)", f"{law} mean dip (deg)",
                       f"{law} mean dwell (s)", f"{law} mean IAE"]
        body = []
        for k in all_kths:
            for v in valves:
                line = [f"{k:g}", v.upper()]
                for law in laws:
                    sel = [r for r in grid_all if r["kth"] == k and r["valve"] == v and r["controller"] == law]
                    counts = [r["reslack_count"] for r in sel if r["reslack_count"] is not None]
                    lates = [r["late_error_deg"] for r in sel if r["late_error_deg"] is not None]
                    line += [f"{fmt(sum(counts), 'g')} ({sum(c > 0 for c in counts)})",
                             fmt(max(lates) if lates else None, ".2f"), fmt(mean_of(r["dip_deg"] for r in sel), ".2f"),
                             fmt(mean_of(r["dwell_s"] for r in sel), ".3f"), fmt(mean_of(r["iae"] for r in sel))]
                body.append(line)
        out += [f"### Every k_th of the study's sweep over the grid ({len(conds)} conditions each; every row in "
                "`results.csv`)", "", markdown_table(header, body), ""]
    ref = [r for r in grid_all if is_reference_row(r)]
    kths = sorted({r["kth"] for r in ref}, reverse=True)
    if ref:
        header = ["k_th", "valve", *law_columns]
        ref_index = {(r["valve"], r["controller"], r["kth"]): r for r in ref}
        body = [[f"{k:g}", v.upper()] + [c for law in laws for c in cells(ref_index.get((v, law, k)))]
                for k in kths for v in valves]
        out += ["### Every k_th of the study's sweep (reference case)", "", markdown_table(header, body), ""]
    if qn_all:
        header = ["Q_N (l/min)", "valve", *law_columns]
        q_index = {(r["valve"], r["controller"], r["qn_lpm"]): r for r in qn_all}
        body = [[f"{q:g}", v.upper()] + [c for law in laws for c in cells(q_index.get((v, law, q)))]
                for q in sorted({r["qn_lpm"] for r in qn_all}) for v in valves]
        out += ["### Every Q_N of the sweep (reference case, k_th = 1)", "", markdown_table(header, body), ""]
    return out


def write_study(rows: Sequence[dict], trajectories: Sequence[dict], bench: dict[str, Any] | None, docs: Path,
                conditions: Sequence[Condition], valves: Sequence[str], command: str, wall_s: float,
                version: str = LATEST_VERSION) -> list[Path]:
    """Figures under docs/figures/ and docs/reproduction.md (all atomic); returns the paths written."""
    figdir = docs / "figures"
    grid = [r for r in rows if r["experiment"] == "grid" and is_default_baseline(r)]
    base1 = select_rows(grid, kth=1.0)
    figures: dict[str, Path] = {}
    ref_traj = [t for t in trajectories if t["experiment"] == "grid" and t["kth"] == 1.0]
    ref_traj.sort(key=lambda t: (t["controller"] != "study", VALVES.index(t["valve"])))
    if ref_traj:
        c = ref_traj[0]["condition"]
        figures["trajectories"] = figdir / "repro_reference_trajectories.png"
        plot_trajectories(ref_traj, figures["trajectories"],
                          f"{'reference case' if c.is_reference else 'condition'} {c.label()}: both baseline laws, "
                          "k_th = 1")
    if plot_vs_kth(grid, figdir / "repro_kth_sweep.png"):
        figures["kth"] = figdir / "repro_kth_sweep.png"
    if {"orv", "mvs"} <= set(valves) and plot_efficiency_maps(base1, figdir / "repro_efficiency_maps.png"):
        figures["efficiency"] = figdir / "repro_efficiency_maps.png"
    if plot_iae_heatmaps(base1, figdir / "repro_iae_heatmaps.png"):
        figures["heatmaps"] = figdir / "repro_iae_heatmaps.png"
    plot_efficiency_vs_iae(grid, figdir / "repro_efficiency_vs_iae.png")
    figures["eff_vs_iae"] = figdir / "repro_efficiency_vs_iae.png"
    qn_traj = [t for t in trajectories if t["experiment"] == "qn_sweep"]
    if qn_traj:
        figures["qn"] = figdir / "repro_qn_sweep.png"
        plot_qn_sweep(qn_traj, figures["qn"])
    if bench is not None and bench.get("result") is not None:
        figures["bench"] = figdir / "repro_bench.png"
        plot_bench(bench["result"], figures["bench"])
    text = study_report(rows, bench, figures, docs, conditions, valves, command, wall_s, version)
    atomic_write_text(docs / "reproduction.md", text)
    return [*figures.values(), docs / "reproduction.md"]
