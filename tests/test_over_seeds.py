"""Learned policies over seeds: policy lists, multi-seed roots, reference baselines, IQM/CI and worst conditions."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import fake_seed_root

from orv_gym import evaluation
from orv_gym.cli import evaluate
from orv_gym.evaluation.over_seeds import group_of, seed_groups
from orv_gym.sweeps.stats import iqm


def _row(policy: str, valve: str, rise: float, mass: float, iae: float, eff: float | None = 0.5,
         status: str = "ok") -> dict:
    return {"policy": policy, "valve": valve, "dtheta_deg": rise, "mass_kg": mass, "iae": iae,
            "efficiency": eff, "status": status, "kind": "learned" if "/seed_" in policy else "baseline",
            "kth": 1.0}


def test_policy_list_keeps_a_baselines_own_options():
    assert evaluation.split_policy_list("baseline:controller=study,kth=0.8,runs/a, baseline:kth=0.5,b") == [
        "baseline:controller=study,kth=0.8", "runs/a", "baseline:kth=0.5", "b"]
    specs = evaluation.parse_policies("baseline:controller=study,kth=0.8,baseline")
    assert [(s.controller, s.kth) for s in specs] == [("study", 0.8), ("corrected", 1.0)]


def test_group_of_labels():
    assert group_of("orv_thr/seed_3") == ("orv_thr", 3)
    assert group_of("orv_thr/seed_12/model") == ("orv_thr", 12)
    assert group_of("orv_thr/seed_x") is None and group_of("baseline") is None


def test_seed_groups_ratio_ci_worst_condition_and_median_seed():
    conds = [(20.0, 1.5), (30.0, 2.1), (40.0, 1.9)]
    ref_iae = [1e-4, 2e-3, 1e-3]
    rows = [_row("baseline:kth=0.5", "mvs", r, m, i, 0.4) for (r, m), i in zip(conds, ref_iae)]
    # seed k: every condition at factor f_k of the reference, except a bad easy condition on seed 2
    factors = {0: 0.5, 1: 0.6, 2: 0.7, 3: 0.8, 4: 0.9}
    for seed, f in factors.items():
        for (r, m), i in zip(conds, ref_iae):
            bad = seed == 2 and r == 20.0
            rows.append(_row(f"g/seed_{seed}", "mvs", r, m, i * (30.0 if bad else f), 0.41))
    (g,) = seed_groups(rows, {"mvs": "baseline:kth=0.5"})
    assert g["group"] == "g" and g["valve"] == "mvs" and g["seeds"] == [0, 1, 2, 3, 4]
    ratios = [s["iae_ratio"] for s in g["per_seed"]]
    total_ref = sum(ref_iae)
    assert ratios[2] == pytest.approx((ref_iae[0] * 30 + 0.7 * (ref_iae[1] + ref_iae[2])) / total_ref)
    assert ratios[0] == pytest.approx(0.5)
    assert g["iae_ratio_iqm"] == pytest.approx(iqm(np.array(ratios)))
    lo, hi = g["iae_ratio_ci95"]
    assert lo <= g["iae_ratio_iqm"] <= hi and min(ratios) <= lo and hi <= max(ratios)
    assert g["efficiency_diff_iqm"] == pytest.approx(0.01)
    # per condition the median over the seeds: 0.8 on the easy one (seed 2's 30 x is an outlier), 0.7 elsewhere
    assert g["median_condition_ratios"]["20/1.5"] == pytest.approx(0.8)
    assert g["median_condition_ratios"]["30/2.1"] == pytest.approx(0.7)
    assert g["worst_condition"] == "20/1.5" and g["worst_condition_ratio"] == pytest.approx(0.8)
    assert g["worst_seed_condition_ratio"] == pytest.approx(30.0)
    # seed 2's ratio is the largest (its bad condition): by ratio the seeds are 0, 1, 3, 4, 2, the middle one 3
    assert g["median_seed"] == 3


def test_seed_groups_need_the_reference():
    rows = [_row("g/seed_0", "orv", 20.0, 1.5, 1e-3)]
    assert seed_groups(rows, {"orv": "baseline"}) == []


def test_a_multi_seed_root_is_evaluated_seed_by_seed(tmp_path, tiny_threshold_model):
    root = tmp_path / "orv_thr"
    fake_seed_root(root, [0, 1, 2], tiny_threshold_model)
    (root / "seed_7").mkdir()  # no model yet: left out
    specs = evaluation.parse_policies(f"baseline,{root}")
    assert [s.label for s in specs] == ["baseline", "orv_thr/seed_0", "orv_thr/seed_1", "orv_thr/seed_2"]
    out = tmp_path / "out"
    code = evaluate.main(["--policies", f"baseline,{root}", "--valves", "orv", "--dtheta", "20", "30",
                          "--mass", "2.1", "--reference-kth", "orv=0.95", "--out", str(out), "--no-progress",
                          "--workers", "1"])
    assert code == 0
    summary = (out / "summary.md").read_text()
    assert "## Learned policies over seeds" in summary and "| orv_thr | ORV | 3 | baseline:kth=0.95 |" in summary
    data = json.loads((out / "over_seeds.json").read_text())
    (g,) = data["groups"]
    assert g["reference"] == "baseline:kth=0.95" and g["seeds"] == [0, 1, 2]
    # the same model in every seed: identical ratios, a degenerate CI
    ratios = [s["iae_ratio"] for s in g["per_seed"]]
    assert ratios[0] == ratios[1] == ratios[2] == pytest.approx(g["iae_ratio_ci95"][0])
    assert "IAE / reference" in summary and "ORV: baseline:kth=0.95" in summary


def test_an_empty_seed_root_and_a_bad_reference_are_clear_errors(tmp_path, capsys):
    root = tmp_path / "empty_root"
    root.mkdir()
    (root / "seeds.json").write_text("{}")
    with pytest.raises(SystemExit):
        evaluate.main(["--policies", str(root), "--dtheta", "20", "--mass", "2.2", "--out", str(tmp_path / "o")])
    assert "no model" in capsys.readouterr().err
    for bad in ("xyz=0.5", "orv=1.5", "orv"):
        with pytest.raises(SystemExit):
            evaluate.main(["--reference-kth", bad, "--dtheta", "20", "--mass", "2.2", "--out", str(tmp_path / "o")])
        assert bad in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
