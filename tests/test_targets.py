"""The learned-control targets (orv_gym.yardsticks.targets) on hand-made rows whose answers are known."""

from __future__ import annotations

import pytest

from orv_gym.yardsticks.targets import allowed_worse, efficiency_at, group_targets, within

CONDITIONS = [(20.0 + i, 1.5) for i in range(20)]


def row(policy: str, condition, iae: float, efficiency: float = 0.5, energy: float = 0.0) -> dict:
    return {"policy": policy, "valve": "orv", "kind": "learned", "experiment": "grid", "dtheta_deg": condition[0],
            "mass_kg": condition[1], "iae": iae, "energy_supply_j": energy, "efficiency": efficiency,
            "status": "ok"}


def rows_for(table_iae: float, seed_iaes: dict[int, list[float]]) -> list[dict]:
    out = [dict(row("baseline:kth=table", c, table_iae), kind="table") for c in CONDITIONS]
    for s, iaes in seed_iaes.items():
        out += [row(f"g/seed_{s}", c, v) for c, v in zip(CONDITIONS, iaes)]
    return out


def targets(rows, seeds, **kw):
    best = {c: -100 * 1e-3 for c in CONDITIONS}  # the per-condition best k_th: objective 0.1 everywhere
    family = [{"mean_iae": 1e-3, "mean_efficiency": 0.5}, {"mean_iae": 2e-3, "mean_efficiency": 0.6}]
    return group_targets(rows, {s: f"g/seed_{s}" for s in seeds}, "orv", "baseline:kth=table", best, family,
                         kw.get("gap"), kw.get("residual", False), CONDITIONS, reps=200)


def test_a_group_better_everywhere_meets_a_b_and_e():
    rows = rows_for(1e-3, {0: [0.5e-3] * 20, 1: [0.6e-3] * 20})
    t = targets(rows, [0, 1], residual=True, gap={"point": 0.55, "ci": [0.5, 0.6]})
    assert t["a"]["met"] and t["a"]["gain_over_table_iqm"]["point"] == pytest.approx(0.045)
    assert t["a"]["moonshot_met"]  # objective 0.05-0.06 against the per-condition best's 0.1
    assert t["b"]["met"] and t["e"]["met"] and t["c"]["met"] and not t["c"]["moonshot_met"]


def test_two_losses_are_allowed_three_are_not_and_a_large_ratio_fails_b():
    two = [0.5e-3] * 18 + [1.2e-3] * 2  # two conditions worse, by 1.2x
    three = [0.5e-3] * 17 + [1.2e-3] * 3
    assert targets(rows_for(1e-3, {0: two}), [0])["b"]["met"]
    assert not targets(rows_for(1e-3, {0: three}), [0])["b"]["met"]
    spike = [0.5e-3] * 19 + [1.3e-3]  # one condition, 1.3x the table's objective: over 1.25x
    t = targets(rows_for(1e-3, {0: spike}), [0], residual=True)
    assert not t["b"]["met"] and t["per_seed"][0]["worst_objective_ratio"] == pytest.approx(1.3)
    assert not t["e"]["met"]


def test_efficiency_at_matched_iae_is_linear_between_the_family_and_flat_below_it():
    family = [{"mean_iae": 1e-3, "mean_efficiency": 0.5}, {"mean_iae": 2e-3, "mean_efficiency": 0.6}]
    assert efficiency_at(family, 1.5e-3) == pytest.approx(0.55)
    assert efficiency_at(family, 0.2e-3) == 0.5
    assert efficiency_at([], 1e-3) is None


def test_allowed_losses_scale_with_the_set_and_within_is_relative():
    assert allowed_worse(20) == 2 and allowed_worse(48) == 4 and allowed_worse(9) == 0
    assert within(0.5, 0.46) and not within(0.5, 0.44) and within(-0.02, -0.021)


def test_a_missing_row_is_named():
    rows = rows_for(1e-3, {0: [0.5e-3] * 20})[:-1]
    with pytest.raises(ValueError, match="seed 0 .* has no orv row on 1 conditions"):
        targets(rows, [0])
