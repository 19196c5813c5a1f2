"""rliable's estimators in orv_gym.sweeps.stats: against rliable's own numbers, and the bootstrap CIs' behaviour."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from orv_gym.sweeps import stats
from orv_gym.sweeps.stats import ScoreMatrixError

REFERENCE = Path(__file__).resolve().parent / "data" / "rliable_reference.json"


@pytest.fixture(scope="module")
def rliable_ref() -> dict:
    """rliable 1.2.0's point estimates (benchmarks/rliable_reference.py, run in a venv with pandas < 3)."""
    doc = json.loads(REFERENCE.read_text())
    assert doc["versions"]["rliable"] == "1.2.0"
    doc["matrices"] = {k: np.array(v, dtype=float) for k, v in doc["matrices"].items()}
    return doc


def test_iqm_equals_rliables(rliable_ref):
    for name, m in rliable_ref["matrices"].items():
        assert abs(stats.iqm(m) - rliable_ref["iqm"][name]) <= 1e-12, name
        assert abs(stats.iqm_estimate(m, reps=50).point - rliable_ref["iqm"][name]) <= 1e-12, name


def test_performance_profile_equals_rliables(rliable_ref):
    taus = rliable_ref["taus"]
    # the grid holds entries themselves (a[0, 0], e[1, 1]): "score > tau" must be strict there, as rliable's
    assert float(rliable_ref["matrices"]["a"][0, 0]) in taus
    for name, m in rliable_ref["matrices"].items():
        ours = stats.performance_profile(m, taus)
        np.testing.assert_allclose(ours, rliable_ref["performance_profile"][name], rtol=0, atol=1e-12, err_msg=name)
        band = stats.performance_profile_estimate(m, taus, reps=50)
        np.testing.assert_allclose(band.fraction, rliable_ref["performance_profile"][name], rtol=0, atol=1e-12)


def test_probability_of_improvement_equals_rliables(rliable_ref):
    m = rliable_ref["matrices"]
    for pair, want in rliable_ref["probability_of_improvement"].items():
        x, y = pair.split(">")
        assert abs(stats.probability_of_improvement(m[x], m[y]) - want) <= 1e-12, pair
        assert abs(stats.probability_of_improvement_estimate(m[x], m[y], reps=20).point - want) <= 1e-12, pair


def test_bootstrap_cis_agree_with_rliables_within_monte_carlo_error(rliable_ref):
    """Same resampling scheme as rliable's StratifiedBootstrap: CIs agree up to Monte Carlo error.

    The RNGs differ (rliable draws through arch from numpy's global state), so not replicate for replicate.
    f's runs share a per-run offset across tasks: resampling whole runs instead of each task's runs
    independently would widen the IQM CI far beyond the tolerance (checked below), so the test tells them apart.
    """
    boot = rliable_ref["bootstrap"]
    f, g = rliable_ref["matrices"]["f"], rliable_ref["matrices"]["g"]
    ours = stats.iqm_estimate(f, reps=20000, seed=0)
    theirs = boot["iqm_f"]["ci"]
    assert abs(ours.low - theirs[0]) < 0.015 and abs(ours.high - theirs[1]) < 0.015, (ours, theirs)
    rng = np.random.default_rng(0)
    whole_runs = [stats.iqm(f[i]) for i in rng.integers(0, f.shape[0], size=(4000, f.shape[0]))]
    lo, hi = np.percentile(whole_runs, [2.5, 97.5])
    assert abs(lo - theirs[0]) > 0.1 and abs(hi - theirs[1]) > 0.1  # the other scheme would fail the check
    poi = stats.probability_of_improvement_estimate(f, g, reps=20000, seed=0)
    theirs = boot["probability_of_improvement_f>g"]["ci"]  # rliable: 2000 replicates, so a wider tolerance
    assert abs(poi.low - theirs[0]) < 0.03 and abs(poi.high - theirs[1]) < 0.03, (poi, theirs)
    band = stats.performance_profile_estimate(f, boot["profile_taus"], reps=20000, seed=0)
    step = 1.0 / f.size  # the profile moves in steps of one entry
    np.testing.assert_allclose(band.low, boot["performance_profile_f"]["ci_low"], rtol=0, atol=step + 1e-12)
    np.testing.assert_allclose(band.high, boot["performance_profile_f"]["ci_high"], rtol=0, atol=step + 1e-12)


def test_hand_computed_cases():
    # IQM of 0..7 (8 entries): cut 2 each end -> mean(2, 3, 4, 5) = 3.5
    assert stats.iqm(np.arange(8.0).reshape(2, 4)) == 3.5
    # profile: 4 entries, 1 above 2.5, 2 above 1.5 ("> 2" at tau = 2 excludes the 2 itself)
    np.testing.assert_array_equal(stats.performance_profile([[0.0, 1.0], [2.0, 3.0]], [1.5, 2.0, 2.5, 3.0]),
                                  [0.5, 0.25, 0.25, 0.0])
    # P(X > Y), one task: x = [1, 2], y = [1]: pairs (1, 1) tie -> 1/2, (2, 1) win -> 1; (0.5 + 1) / 2 = 0.75
    assert stats.probability_of_improvement([[1.0], [2.0]], [[1.0]]) == 0.75
    # two tasks: 0.75 and 0 (x always below y) -> 0.375; and P(X > Y) + P(Y > X) = 1
    x, y = np.array([[1.0, 0.0], [2.0, 0.1]]), np.array([[1.0, 5.0]])
    assert stats.probability_of_improvement(x, y) == 0.375
    assert stats.probability_of_improvement(y, x) == pytest.approx(1 - 0.375, abs=1e-15)


def _matrix(runs: int, tasks: int = 6, seed: int = 7) -> np.ndarray:
    return np.random.default_rng(seed).normal(0.5, 0.3, size=(runs, tasks))


def test_bootstrap_determinism_and_shapes():
    s, t = _matrix(5), _matrix(4, seed=8)
    taus = np.linspace(-0.5, 1.5, 21)
    a = stats.iqm_estimate(s, reps=300, seed=3)
    assert a == stats.iqm_estimate(s, reps=300, seed=3)
    assert a != stats.iqm_estimate(s, reps=300, seed=4)
    # the IQM's CI is the existing stratified_bootstrap_ci's: one implementation
    assert (a.low, a.high) == stats.stratified_bootstrap_ci(s, reps=300, seed=3)
    p = stats.performance_profile_estimate(s, taus, reps=300, seed=3)
    q = stats.performance_profile_estimate(s, taus, reps=300, seed=3)
    assert p.fraction.shape == p.low.shape == p.high.shape == taus.shape
    np.testing.assert_array_equal(p.low, q.low)
    np.testing.assert_array_equal(p.high, q.high)
    i = stats.probability_of_improvement_estimate(s, t, reps=300, seed=3)
    assert i == stats.probability_of_improvement_estimate(s, t, reps=300, seed=3)
    assert i != stats.probability_of_improvement_estimate(s, t, reps=300, seed=4)
    d = p.to_dict()
    assert len(d["tau"]) == len(d["ci_low"]) == len(d["ci_high"]) == 21
    assert a.to_dict()["ci"] == [a.low, a.high]


def test_chunked_bootstrap_is_the_unchunked_one(monkeypatch):
    """Replicates evaluated in chunks draw the same numbers as one big draw would (chunking is memory only)."""
    s, t = _matrix(5), _matrix(3, seed=9)
    taus = np.linspace(0, 1, 11)
    whole_p = stats.performance_profile_estimate(s, taus, reps=97, seed=1)
    whole_i = stats.probability_of_improvement_estimate(s, t, reps=97, seed=1)
    monkeypatch.setattr(stats, "_CHUNK_ENTRIES", 1)  # one replicate per chunk
    np.testing.assert_array_equal(stats.performance_profile_estimate(s, taus, reps=97, seed=1).low, whole_p.low)
    assert stats.probability_of_improvement_estimate(s, t, reps=97, seed=1) == whole_i


def test_ci_contains_the_point_and_shrinks_with_more_runs():
    taus = np.linspace(-0.5, 1.5, 41)
    widths_iqm, widths_poi, widths_profile = [], [], []
    for runs in (5, 50):
        s = _matrix(runs, seed=11)
        t = _matrix(runs, seed=12) + 0.1
        a = stats.iqm_estimate(s, reps=500)
        assert a.low <= a.point <= a.high
        p = stats.performance_profile_estimate(s, taus, reps=500)
        assert (p.low <= p.fraction + 1e-15).all() and (p.fraction <= p.high + 1e-15).all()
        assert ((0 <= p.low) & (p.high <= 1)).all()
        i = stats.probability_of_improvement_estimate(t, s, reps=500)
        assert i.low <= i.point <= i.high and 0 <= i.low and i.high <= 1
        widths_iqm.append(a.high - a.low)
        widths_poi.append(i.high - i.low)
        widths_profile.append(float(np.mean(p.high - p.low)))
    # 10x the runs: a CI about sqrt(10) ~ 3.2x narrower; asked for at least 2x
    assert widths_iqm[1] < widths_iqm[0] / 2
    assert widths_poi[1] < widths_poi[0] / 2
    assert widths_profile[1] < widths_profile[0] / 2


def test_one_run_groups_have_a_point_ci():
    """A deterministic yardstick (one run) resamples to itself: its CI is its point."""
    y = _matrix(1)
    a = stats.iqm_estimate(y, reps=50)
    assert a.low == a.point == a.high
    i = stats.probability_of_improvement_estimate(y, y, reps=50)
    assert (i.low, i.point, i.high) == (0.5, 0.5, 0.5)


def test_bad_inputs_get_clear_errors():
    good = _matrix(3)
    with pytest.raises(ScoreMatrixError, match=r"\(runs, tasks\) matrix, got shape \(6,\)"):
        stats.iqm_estimate(good[0])
    with pytest.raises(ScoreMatrixError, match="at least one run and one task"):
        stats.performance_profile(np.zeros((3, 0)), [0.0])
    bad = good.copy()
    bad[1, 4] = np.nan
    with pytest.raises(ScoreMatrixError, match=r"entry \(run 1, task 4\) is nan"):
        stats.iqm_estimate(bad)
    with pytest.raises(ScoreMatrixError, match="scores_y: entry"):
        stats.probability_of_improvement(good, bad)
    with pytest.raises(ScoreMatrixError, match="scores_x has 6 tasks and scores_y 5"):
        stats.probability_of_improvement(good, good[:, :5])
    with pytest.raises(ScoreMatrixError, match="strictly increasing"):
        stats.performance_profile(good, [0.5, 0.2])
    with pytest.raises(ScoreMatrixError, match="non-finite threshold"):
        stats.performance_profile(good, [0.0, np.inf])
    with pytest.raises(ScoreMatrixError, match="reps must be a positive integer"):
        stats.iqm_estimate(good, reps=0)
    with pytest.raises(ScoreMatrixError, match="confidence must lie in"):
        stats.probability_of_improvement_estimate(good, good, confidence=95)
    with pytest.raises(ScoreMatrixError, match="not a numeric matrix"):
        stats.iqm_estimate([["a", "b"]])


def test_tau_grid_spans_every_group():
    a, b = np.array([[0.0, 0.5]]), np.array([[-1.0], [2.0]])
    g = stats.tau_grid(a, b, points=7)
    assert g[0] == -1.0 and g[-1] == 2.0 and g.shape == (7,)
    np.testing.assert_array_equal(stats.tau_grid(np.ones((2, 2))), [1.0])
