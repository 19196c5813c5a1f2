"""Normalized scores (orv_gym.yardsticks.scores): the arithmetic by hand, the zero-gap rule, the errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from orv_gym.sweeps import stats
from orv_gym.yardsticks.scores import (
    BoundNotConvergedError,
    ScoreError,
    ScoreTolerance,
    aggregate_scores,
    best_global_kth,
    normalized_score,
    normalized_scores,
    score_matrix,
)

A, B, C = (20.0, 2.2), (27.0, 1.7), (38.0, 1.9)
REF = {A: -0.30, B: -0.20, C: -0.10}
BOUND = {A: -0.10, B: -0.05, C: -0.10}  # C: the bound ties the reference (zero gap)


def test_arithmetic_by_hand():
    assert normalized_score(-0.30, -0.30, -0.10) == 0.0  # policy = reference
    assert normalized_score(-0.10, -0.30, -0.10) == 1.0  # policy = bound
    assert normalized_score(-0.25, -0.30, -0.10) == pytest.approx(0.25, abs=1e-15)  # 0.05 of a 0.2 gap
    assert normalized_score(-0.50, -0.30, -0.10) == pytest.approx(-1.0, abs=1e-15)  # worse than the reference: < 0
    # the return's scale cancels out: x 1000 and shifted by a constant, the same share
    assert normalized_score(-250.0 - 7, -300.0 - 7, -100.0 - 7) == pytest.approx(0.25, abs=1e-15)


def test_better_than_the_bound_is_an_error_and_a_tie_within_tolerance_is_one():
    with pytest.raises(BoundNotConvergedError, match=r"\(dtheta_deg=20, mass_kg=2.2\).*seed 3.*-0.09.*-0.1"):
        normalized_score(-0.09, -0.30, -0.10, condition=A, seed=3)
    # just above the bound, within tol(R_bound) = 1e-9 * 0.1 + 1e-12: a tie with it, exactly 1 (not 1 + eps / gap)
    assert normalized_score(-0.10 + 5e-11, -0.30, -0.10) == 1.0
    with pytest.raises(BoundNotConvergedError):
        normalized_score(-0.10 + 5e-10, -0.30, -0.10)
    # a wider tolerance admits it
    assert normalized_score(-0.10 + 5e-10, -0.30, -0.10, tol=ScoreTolerance(rel=1e-8)) == 1.0


def test_bound_below_the_reference_is_an_error():
    with pytest.raises(BoundNotConvergedError, match=r"bound not converged at \(dtheta_deg=27, mass_kg=1.7\).*"
                                                     r"-0.3.*below the reference's -0.2"):
        normalized_score(-0.4, -0.2, -0.3, condition=B)


def test_zero_gap_rule():
    # gap within tol(R_ref) (here 1e-9 * 0.1 + 1e-12): no score, whichever side of zero the rounding fell
    assert normalized_score(-0.10, -0.10, -0.10) is None
    assert normalized_score(-0.3, -0.10, -0.10 + 5e-11) is None
    assert normalized_score(-0.3, -0.10, -0.10 - 5e-11) is None
    # just outside the tolerance: a (huge-denominator-free) ordinary score
    assert normalized_score(-0.10, -0.10, -0.10 + 1e-9) == 0.0
    # in a matrix the zero-gap condition is left out for every seed, listed with each seed's shortfall
    m = score_matrix({0: {A: -0.2, B: -0.2, C: -0.10}, 1: {A: -0.3, B: -0.05, C: -0.15}}, REF, BOUND)
    assert m.conditions == (A, B)
    np.testing.assert_allclose(m.scores, [[0.5, 0.0], [0.0, 1.0]], atol=1e-15)
    (z,) = m.zero_gap
    assert z.condition == C and z.reference_return == -0.10 and z.bound_return == -0.10
    assert z.shortfall == pytest.approx((0.0, 0.05), abs=1e-15)


def test_score_matrix_layout_and_keys():
    by_seed = {2: {A: -0.1, B: -0.125}, 0: {A: -0.3, B: -0.2}}
    ref, bound = {A: -0.3, B: -0.2}, {A: -0.1, B: -0.05}
    m = score_matrix(by_seed, ref, bound)
    assert m.seeds == (0, 2)  # sorted seeds
    assert m.scores.shape == (2, 2)
    np.testing.assert_allclose(m.scores, [[0.0, 0.0], [1.0, 0.5]], atol=1e-15)
    assert m.by_seed()[2] == {A: pytest.approx(1.0), B: pytest.approx(0.5)}
    json.dumps(m.to_dict())  # JSON-ready
    # string keys (a CSV's cells) are the same conditions
    m2 = score_matrix({0: {("20", "2.2"): -0.3, (27, 1.7): -0.2}}, ref, bound)
    np.testing.assert_array_equal(m2.scores, [[0.0, 0.0]])
    # one deterministic run
    assert normalized_scores({A: -0.2, B: -0.05}, ref, bound).scores.tolist() == [[pytest.approx(0.5), 1.0]]


def test_mismatched_conditions_are_named():
    with pytest.raises(ScoreError, match=r"policy seed 1 lacks \(dtheta_deg=27, mass_kg=1.7\)"):
        score_matrix({0: {A: -0.3, B: -0.2}, 1: {A: -0.3}}, {A: -0.3, B: -0.2}, {A: -0.1, B: -0.1})
    with pytest.raises(ScoreError, match=r"bound lacks \(dtheta_deg=38, mass_kg=1.9\)"):
        score_matrix({0: REF}, REF, {A: -0.1, B: -0.1})
    # a common subset is allowed when asked for; a condition none of them holds is named
    m = score_matrix({0: {A: -0.3, B: -0.2}}, REF, BOUND, conditions=[A, B])
    assert m.conditions == (A, B)
    with pytest.raises(ScoreError, match=r"reference: no return for 1 condition\(s\): \(dtheta_deg=45, mass_kg=1\)"):
        score_matrix({0: REF}, REF, BOUND, conditions=[A, (45.0, 1.0)])


def test_nan_and_bad_inputs_are_named():
    with pytest.raises(ScoreError, match=r"policy seed 4: the return at \(dtheta_deg=27, mass_kg=1.7\) is nan"):
        score_matrix({4: {A: -0.3, B: float("nan"), C: -0.1}}, REF, BOUND)
    with pytest.raises(ScoreError, match=r"bound: the return at \(dtheta_deg=20, mass_kg=2.2\) is -inf"):
        score_matrix({0: REF}, REF, {**BOUND, A: -np.inf})
    with pytest.raises(ScoreError, match="the reference's return is nan"):
        normalized_score(-0.1, float("nan"), -0.1)
    with pytest.raises(ScoreError, match=r"\(dtheta_deg, mass_kg\) pair"):
        score_matrix({0: {20.0: -0.1}}, REF, BOUND)
    with pytest.raises(ScoreError, match="not a number"):
        score_matrix({0: {**REF, A: "x"}}, REF, BOUND)
    with pytest.raises(ScoreError, match="given twice"):
        score_matrix({0: {(20, 2.2): -0.3, ("20.0", "2.2"): -0.3, B: -0.2, C: -0.1}}, REF, BOUND)
    with pytest.raises(BoundNotConvergedError, match=r"\(dtheta_deg=27, mass_kg=1.7\).*seed 1"):
        score_matrix({0: REF, 1: {**REF, B: -0.01}}, REF, BOUND)
    with pytest.raises(ScoreError, match="non-empty mapping"):
        score_matrix({}, REF, BOUND)
    with pytest.raises(ScoreError, match="ScoreTolerance.rel"):
        ScoreTolerance(rel=-1.0)


def test_best_global_kth():
    by_kth = {1.0: {A: -0.5, B: -0.1}, 0.9: {A: -0.2, B: -0.2}, 0.8: {A: -0.2, B: -0.2}}
    kth, returns = best_global_kth(by_kth)
    assert kth == 0.8 and returns == {A: -0.2, B: -0.2}  # mean -0.2 beats -0.3; tie of 0.8 and 0.9 -> the lower
    with pytest.raises(ScoreError, match=r"k_th 0.9 lacks \(dtheta_deg=27"):
        best_global_kth({1.0: {A: -0.5, B: -0.1}, 0.9: {A: -0.2}})


def test_aggregate_scores():
    rng = np.random.default_rng(0)
    conds = [(20.0 + i, 1.0 + 0.1 * j) for i in range(3) for j in range(2)]
    ref = {c: -1.0 for c in conds}
    bound = {c: -0.1 for c in conds}
    learned = score_matrix({s: {c: float(rng.uniform(-1.0, -0.1)) for c in conds} for s in range(5)}, ref, bound)
    table = normalized_scores({c: -0.55 for c in conds}, ref, bound)  # 0.5 everywhere
    out = aggregate_scores({"ppo": learned}, {"table": table, "global": normalized_scores(ref, ref, bound)},
                           reps=200)
    json.dumps(out)
    assert out["groups"]["table"]["iqm"]["point"] == pytest.approx(0.5)
    assert out["groups"]["global"]["iqm"]["ci"] == [0.0, 0.0]
    assert out["groups"]["ppo"]["iqm"]["point"] == stats.iqm(learned.scores)
    poi = out["probability_of_improvement"]
    assert set(poi) == {"ppo > table", "ppo > global"}
    assert poi["ppo > global"]["point"] == 1.0  # every learned score is above 0 (uniform above the reference)
    assert poi["ppo > table"]["point"] == stats.probability_of_improvement(learned.scores, table.scores)
    prof = out["groups"]["ppo"]["performance_profile"]
    assert prof["tau"][0] == pytest.approx(0.0) and prof["tau"][-1] == pytest.approx(float(learned.scores.max()))
    # groups on different conditions (another reference's zero gaps) are refused
    other = score_matrix({0: {c: -0.55 for c in conds}}, {**ref, conds[0]: -0.1}, bound)
    with pytest.raises(ScoreError, match=r"different conditions.*only in 'ppo': \(dtheta_deg=20, mass_kg=1\)"):
        aggregate_scores({"ppo": learned}, {"other": other}, reps=10)
