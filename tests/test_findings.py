"""The study's findings (orv_gym.evaluation.findings): the criteria on hand-made rows, and the default preset.

The default preset's test pins which findings hold and which do not, each with the reason, so that a change of
the model that flips a finding fails here and docs/reproduction.md (which says the same) is regenerated.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from orv_gym.evaluation.findings import (
    FINDINGS,
    GRID_KTHS,
    REFERENCE_KTHS,
    recruitment_facts,
    simulate_study_rows,
    study_findings,
)
from orv_gym.tasks import PAPER_MASSES_KG, PAPER_RISES_DEG, QN_SWEEP_LPM

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _row(valve, kth, iae, eff=0.5, rise=20.0, mass=2.2, experiment="grid", qn=63.0, dwell=0.05, failed=0,
         law="corrected"):
    return {"kind": "baseline", "valve": valve, "controller": law, "kth": kth, "experiment": experiment,
            "dtheta_deg": rise, "mass_kg": mass, "period_s": 0.5, "qn_lpm": qn, "iae": iae, "efficiency": eff,
            "dwell_s": dwell, "tracking_failed": failed, "max_lag_deg": 1.0, "reslack_count": 0}


def _fake_rows(orv_ref, mvs_ref, grid, qn):
    """Rows with the given reference-case series (per REFERENCE_KTHS), grid means and Q_N series."""
    rows = []
    for valve, series in (("orv", orv_ref), ("mvs", mvs_ref)):
        for k, v in zip(REFERENCE_KTHS, series):
            if k not in GRID_KTHS:
                rows.append(_row(valve, k, v))
    for valve, (iaes, effs) in grid.items():
        for k, i, e in zip(GRID_KTHS, iaes, effs):
            ref = dict(zip(REFERENCE_KTHS, orv_ref if valve == "orv" else mvs_ref)).get(k)
            # the reference cell carries the reference series; a second cell makes the grid mean what is asked
            cell_ref = ref if ref is not None else i
            rows.append(_row(valve, k, cell_ref, e))
            rows.append(_row(valve, k, 2 * i - cell_ref, e, rise=45.0, mass=1.0))
    for valve, (iaes, dwells, failed) in qn.items():
        for q, i, d, f in zip(QN_SWEEP_LPM, iaes, dwells, failed):
            rows.append(_row(valve, 1.0, i, experiment="qn_sweep", qn=q, dwell=d, failed=f))
    return rows


GOOD = dict(
    orv_ref=[1.0, 1.1, 1.3, 1.6, 2.0],
    mvs_ref=[2.0, 1.5, 1.0, 0.6, 0.3],
    grid={"orv": ([3.0, 5.0, 9.0, 20.0], [0.60, 0.55, 0.52, 0.50]),
          "mvs": ([4.0, 3.6, 3.2, 1.5], [0.58, 0.54, 0.50, 0.45])},
    qn={"orv": ([9.0, 6.0, 4.0, 2.0, 1.0], [0.09, 0.08, 0.07, 0.06, 0.05], [1, 1, 0, 0, 0]),
        "mvs": ([9.5, 6.5, 4.5, 3.0, 2.0], [0.12, 0.11, 0.10, 0.09, 0.08], [1, 0, 0, 0, 0])},
)


def _holds(rows):
    return {f.key: f.holds for f in study_findings(rows)}


def test_every_finding_holds_on_rows_made_to_show_it():
    assert _holds(_fake_rows(**GOOD)) == {f.key: True for f in FINDINGS}


@pytest.mark.parametrize("key, change", [
    (1, {"orv_ref": [2.5, 2.6, 2.8, 3.0, 3.5]}),
    (2, {"orv_ref": [1.0, 0.9, 1.3, 1.6, 2.0]}),  # priming helps the ORV at 0.95
    (2, {"orv_ref": [1.0, 1.005, 1.3, 1.6, 2.0]}),  # a rise within 1 % is no distinct step
    (3, {"mvs_ref": [2.0, 1.5, 1.0, 0.3, 0.3]}),  # 0.85 and 0.8 the same run
    (4, {"grid": {**GOOD["grid"], "orv": ([5.0, 5.0, 9.0, 20.0], [0.60, 0.55, 0.52, 0.50])}}),
    (5, {"grid": {**GOOD["grid"], "orv": ([3.0, 5.0, 9.0, 20.0], [0.57, 0.55, 0.52, 0.50])}}),
    # the MVS matches the ORV's grid IAE already at k_th = 0.8
    (6, {"grid": {**GOOD["grid"], "mvs": ([4.0, 2.9, 2.5, 1.5], [0.58, 0.54, 0.50, 0.45])}}),
    # ... or is not clearly less efficient where it does
    (6, {"grid": {**GOOD["grid"], "mvs": ([4.0, 3.6, 3.2, 1.5], [0.62, 0.61, 0.60, 0.59])}}),
    # its efficiency rises at one step
    (6, {"grid": {**GOOD["grid"], "mvs": ([4.0, 3.6, 3.2, 1.5], [0.58, 0.59, 0.50, 0.45])}}),
    (7, {"qn": {**GOOD["qn"], "orv": ([9.0, 6.0, 4.0, 2.0, 1.0], [0.03, 0.04, 0.07, 0.06, 0.05], [1, 1, 0, 0, 0])}}),
    (7, {"qn": {**GOOD["qn"], "mvs": ([9.5, 6.5, 4.5, 3.0, 2.0], [0.12, 0.11, 0.10, 0.09, 0.08], [0, 0, 0, 0, 0])}}),
    (8, {"grid": {**GOOD["grid"], "orv": ([1.5, 5.0, 9.0, 20.0], [0.60, 0.55, 0.52, 0.50])}}),
])
def test_each_finding_fails_when_its_criterion_does(key, change):
    assert _holds(_fake_rows(**{**GOOD, **change}))[key] is False


def test_findings_not_in_the_rows_are_not_decided():
    rows = [r for r in _fake_rows(**GOOD) if r["experiment"] != "qn_sweep"]
    assert _holds(rows)[7] is None


# ---------------------------------------------------------------------------------------------------
# The default preset (the -v1 envs' plant). Why each finding does or does not hold is docs/reproduction.md's
# findings table and docs/model.md section 11; the evidence for the readings of the ORV's flow is
# benchmarks/results/findings_readings.md.
DEFAULT_HOLDS = {
    1: True,
    2: False,  # priming at 0.95 removes most of the ORV's dwell before the 5 % excess force of port 1 matters
    3: False,  # P_req / P_s is 0.88 at rest: k_th 0.85 and 0.8 both prime from t = 0 and are the same run
    4: True,
    5: False,  # E_in is the supply pressure times the swept volume: equal for both valves to first order
    6: False,  # the MVS's priming is effective at once: it passes the ORV's grid IAE at k_th ~ 0.97
    7: False,  # the error shrinks and tracking fails at 4 l/min, but the dwell grows above 16 l/min
    8: False,  # the grid is 1.4x (ORV) and 0.9x (MVS) the reference case
}


@pytest.fixture(scope="module")
def default_rows():
    return simulate_study_rows()


def test_the_default_preset_shows_the_findings_the_docs_say_it_shows(default_rows):
    holds = {f.key: f.holds for f in study_findings(default_rows)}
    assert holds == DEFAULT_HOLDS


def test_the_reference_case_keeps_the_recruitment_facts(default_rows):
    facts = recruitment_facts(default_rows)
    orv, mvs = facts["orv"], facts["mvs"]
    # the study's facts (-13 deg recruitment, a 2 deg dip for the ORV): benchmarks/results/calibration.json,
    # "study_facts"; the tolerances are docs/model.md section 7's acceptance bounds
    assert orv["recruit_angle_deg"] == pytest.approx(-13.0, abs=0.5)
    assert mvs["recruit_angle_deg"] == pytest.approx(-13.0, abs=0.5)
    assert orv["dip_deg"] == pytest.approx(2.0, abs=0.5)
    assert orv["reslack_count"] == 0 and mvs["reslack_count"] == 0
    assert orv["late_error_deg"] <= 1.0
    assert mvs["dwell_s"] > orv["dwell_s"]  # the MVS's muscle 2 fills from the supply only
    assert facts["grid_conditions"] == len(PAPER_RISES_DEG) * len(PAPER_MASSES_KG)


def test_docs_reproduction_reports_the_same_findings(default_rows):
    text = (DOCS / "reproduction.md").read_text()
    table = text[text.index("## Findings"):]
    table = table[: table.index("\n## ", 4)]
    rows = [line for line in table.splitlines() if re.match(r"\|\s*\d\s*\|", line)]
    corrected = {}
    for line in rows:
        cells = [c.strip() for c in line.strip("|").split("|")]
        corrected.setdefault(int(cells[0]), cells)
    holds = {f.key: f.holds for f in study_findings(default_rows)}
    for key, cells in corrected.items():
        word = "yes" if holds[key] else ("no" if holds[key] is False else "n/a")
        assert cells[4].strip("*") == word, f"finding {key}: docs say {cells[4]!r}, the model says {word}"
