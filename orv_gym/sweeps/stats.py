"""Aggregate statistics over seeds, in rliable's convention (Agarwal et al., NeurIPS 2021), numpy only.

``rliable`` 1.2.0 installs but does not import with the project's pandas 3
(its ``arch < 8`` pin fails at import), so the package keeps its own
implementation of rliable's estimators, checked against rliable's numbers on
a fixed case (``tests/test_stats.py``):

* IQM: the interquartile mean of all (run x task) scores pooled, i.e. the
  mean of the middle 50 % (scipy's ``trim_mean(..., 0.25)`` on the flattened
  matrix, which is what ``rliable.metrics.aggregate_iqm`` computes).
* 95 % stratified bootstrap CI: resample the runs (seeds) with replacement
  independently within each task (condition), recompute the IQM, take the
  2.5 / 97.5 percentiles of the replicates.
* the performance profile (rliable's score distribution) and the
  probability of improvement, with their stratified bootstrap CIs: see the
  section "rliable's estimators on a normalized-score matrix" below.

Scores of shape (runs, tasks). :func:`iqm`, :func:`stratified_bootstrap_ci`
and :func:`summarize` leave NaN entries (a metric undefined for an episode,
e.g. the efficiency of a failed roll-out) out; the estimators of that
section take finite matrices only.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of the finite entries: int(n / 4) entries cut from each end, the rest averaged."""
    x = np.sort(np.asarray(scores, dtype=float).ravel())
    x = x[np.isfinite(x)]
    n = x.size
    if n == 0:
        return float("nan")
    # scipy.stats.trim_mean(x, 0.25): cut int(0.25 n) from each end
    cut = int(0.25 * n)
    return float(np.mean(x[cut:n - cut]))


def stratified_bootstrap_ci(scores: np.ndarray, reps: int = 2000, confidence: float = 0.95,
                            seed: int = 0) -> tuple[float, float]:
    """Percentile CI of the IQM, resampling runs with replacement within each task (column)."""
    s = np.asarray(scores, dtype=float)
    if s.ndim == 1:
        s = s[:, None]
    runs, tasks = s.shape
    if runs == 0 or not np.isfinite(s).any():
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, runs, size=(reps, runs, tasks))  # per replicate, per task: which runs
    samples = np.take_along_axis(np.broadcast_to(s, (reps, runs, tasks)), idx, axis=1)
    stats = np.array([iqm(r) for r in samples])
    alpha = (1.0 - confidence) / 2.0
    lo, hi = np.nanpercentile(stats, [100 * alpha, 100 * (1 - alpha)])
    return float(lo), float(hi)


def summarize(scores: np.ndarray, reps: int = 2000, seed: int = 0) -> dict:
    s = np.asarray(scores, dtype=float)
    lo, hi = stratified_bootstrap_ci(s, reps=reps, seed=seed)
    finite = s[np.isfinite(s)]
    return {"iqm": iqm(s), "ci95": [lo, hi], "mean": float(np.mean(finite)) if finite.size else float("nan"),
            "runs": int(s.shape[0]), "tasks": int(s.shape[1]) if s.ndim > 1 else 1, "bootstrap_reps": reps}


# ---------------------------------------------------------------------------
# rliable's estimators on a normalized-score matrix (runs = seeds, tasks = conditions)
#
# Written from rliable 1.2.0's definitions (``rliable.metrics``, ``rliable.library``); checked against
# rliable's own numbers on a fixed case (tests/data/rliable_reference.json, made by
# benchmarks/rliable_reference.py in a throwaway venv with pandas < 3: rliable's ``arch < 8`` pin does not
# import with the project's pandas 3, so the package keeps this one implementation instead of depending on it):
#
# * IQM: ``scipy.stats.trim_mean(scores, 0.25, axis=None)`` (:func:`iqm` above);
# * performance profile (rliable's *score distribution*, ``use_score_distribution=True``): at each threshold
#   tau, the fraction of all (run, task) entries with score > tau (strictly);
# * probability of improvement of X over Y: per task, P(X > Y) = Mann-Whitney U / (m n), i.e. over all m x n
#   (run of X, run of Y) pairs, 1 for X > Y, 1/2 for a tie, 0 otherwise; averaged over the tasks;
# * CIs: percentile stratified bootstrap. Each replicate redraws, independently in every task (column), that
#   task's runs with replacement (rliable's ``StratifiedBootstrap``); for two groups, X's and Y's runs are
#   redrawn independently of each other (``StratifiedIndependentBootstrap``). rliable draws from numpy's
#   global random state through ``arch``; here a seeded ``numpy.random.default_rng`` draws, so the CIs are
#   reproducible but not rliable's replicate for replicate (its point estimates are matched exactly).
#
# Unlike :func:`iqm` (which leaves NaN entries out, for the over-seeds tables), these take only finite
# matrices: a normalized score is never undefined, and a NaN there is a bug upstream to report, not to skip.

_CHUNK_ENTRIES = 4_000_000  # bootstrap replicates are evaluated in chunks of about this many array entries


class ScoreMatrixError(ValueError):
    """A score matrix that the estimators cannot take (shape, NaN, mismatched tasks, bad threshold grid)."""


@dataclass(frozen=True)
class IntervalEstimate:
    """A point estimate with its percentile bootstrap CI."""

    point: float
    low: float
    high: float
    confidence: float
    reps: int

    def to_dict(self) -> dict[str, Any]:
        return {"point": self.point, "ci": [self.low, self.high], "confidence": self.confidence,
                "bootstrap_reps": self.reps}


@dataclass(frozen=True)
class PerformanceProfile:
    """rliable's score distribution on a threshold grid: fraction of runs with score > tau, and its CI band."""

    taus: np.ndarray
    fraction: np.ndarray
    low: np.ndarray
    high: np.ndarray
    confidence: float
    reps: int

    def to_dict(self) -> dict[str, Any]:
        return {"tau": self.taus.tolist(), "fraction_above": self.fraction.tolist(),
                "ci_low": self.low.tolist(), "ci_high": self.high.tolist(),
                "confidence": self.confidence, "bootstrap_reps": self.reps}


def check_score_matrix(scores: Any, name: str = "scores") -> np.ndarray:
    """``scores`` as a float (runs, tasks) array with at least one run and one task, every entry finite."""
    try:
        s = np.asarray(scores, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ScoreMatrixError(f"{name}: not a numeric matrix ({exc})") from None
    if s.ndim != 2:
        raise ScoreMatrixError(f"{name}: expected a (runs, tasks) matrix, got shape {s.shape}")
    if s.shape[0] == 0 or s.shape[1] == 0:
        raise ScoreMatrixError(f"{name}: needs at least one run and one task, got shape {s.shape}")
    bad = np.argwhere(~np.isfinite(s))
    if bad.size:
        run, task = (int(i) for i in bad[0])
        raise ScoreMatrixError(f"{name}: entry (run {run}, task {task}) is {float(s[run, task])!r}; "
                               f"{len(bad)} non-finite entries in all (scores must be finite)")
    return s


def _check_ci_args(reps: int, confidence: float) -> None:
    if isinstance(reps, bool) or not isinstance(reps, (int, np.integer)) or reps < 1:
        raise ScoreMatrixError(f"reps must be a positive integer, got {reps!r}")
    if not (isinstance(confidence, (int, float)) and 0.0 < confidence < 1.0):
        raise ScoreMatrixError(f"confidence must lie in (0, 1), got {confidence!r}")


def _percentile_ci(replicates: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray]:
    """Percentile CI over axis 0 of the replicates."""
    alpha = (1.0 - confidence) / 2.0
    lo, hi = np.percentile(replicates, [100 * alpha, 100 * (1 - alpha)], axis=0)
    return lo, hi


def _stratified_resamples(s: np.ndarray, reps: int, rng: np.random.Generator) -> Iterator[np.ndarray]:
    """Bootstrap copies of ``s``, (chunk, runs, tasks) at a time: each task's runs redrawn with replacement."""
    runs, tasks = s.shape
    chunk = max(1, _CHUNK_ENTRIES // (runs * tasks))
    cols = np.arange(tasks)[None, None, :]
    done = 0
    while done < reps:
        k = min(chunk, reps - done)
        idx = rng.integers(0, runs, size=(k, runs, tasks))
        yield s[idx, cols]
        done += k


def iqm_estimate(scores: Any, reps: int = 2000, confidence: float = 0.95, seed: int = 0) -> IntervalEstimate:
    """IQM over all (run, task) entries with its stratified bootstrap CI (:func:`stratified_bootstrap_ci`)."""
    s = check_score_matrix(scores)
    _check_ci_args(reps, confidence)
    lo, hi = stratified_bootstrap_ci(s, reps=reps, confidence=confidence, seed=seed)
    return IntervalEstimate(iqm(s), lo, hi, float(confidence), int(reps))


def check_taus(taus: Any) -> np.ndarray:
    """A threshold grid as a 1-D, finite, strictly increasing float array."""
    t = np.asarray(taus, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ScoreMatrixError(f"taus: expected a non-empty 1-D grid, got shape {t.shape}")
    if not np.isfinite(t).all():
        raise ScoreMatrixError(f"taus: non-finite threshold {float(t[~np.isfinite(t)][0])!r}")
    if t.size > 1 and not (np.diff(t) > 0).all():
        raise ScoreMatrixError("taus: the grid must be strictly increasing")
    return t


def tau_grid(*score_matrices: Any, points: int = 101) -> np.ndarray:
    """``points`` evenly spaced thresholds from the lowest to the highest entry of all the matrices.

    One grid for every group keeps their profiles on the same axis. For a single value the grid is that value.
    """
    if not score_matrices:
        raise ScoreMatrixError("tau_grid: give at least one score matrix")
    if points < 1:
        raise ScoreMatrixError(f"tau_grid: points must be >= 1, got {points!r}")
    pooled = np.concatenate([check_score_matrix(m, f"scores[{i}]").ravel() for i, m in enumerate(score_matrices)])
    lo, hi = float(pooled.min()), float(pooled.max())
    return np.array([lo]) if lo == hi else np.linspace(lo, hi, points)


def _fraction_above(flat: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """Per row of ``flat`` (k, N): the fraction of its N entries strictly above each tau -> (k, len(taus))."""
    ordered = np.sort(flat, axis=1)
    n = ordered.shape[1]
    # entries <= tau: a binary search of each sorted row (memory O(k N), not the O(k N T) of a broadcast compare)
    at_most = np.stack([np.searchsorted(row, taus, side="right") for row in ordered])
    return (n - at_most) / n


def performance_profile(scores: Any, taus: Any) -> np.ndarray:
    """rliable's score distribution: for each tau, the fraction of all (run, task) entries with score > tau."""
    s = check_score_matrix(scores)
    t = check_taus(taus)
    return _fraction_above(s.reshape(1, -1), t)[0]


def performance_profile_estimate(scores: Any, taus: Any, reps: int = 2000, confidence: float = 0.95,
                                 seed: int = 0) -> PerformanceProfile:
    """:func:`performance_profile` with a pointwise stratified bootstrap CI band."""
    s = check_score_matrix(scores)
    t = check_taus(taus)
    _check_ci_args(reps, confidence)
    rng = np.random.default_rng(seed)
    reps_out = [_fraction_above(chunk.reshape(chunk.shape[0], -1), t) for chunk in _stratified_resamples(s, reps, rng)]
    lo, hi = _percentile_ci(np.concatenate(reps_out, axis=0), confidence)
    return PerformanceProfile(t, _fraction_above(s.reshape(1, -1), t)[0], lo, hi, float(confidence), int(reps))


def _check_pair(scores_x: Any, scores_y: Any) -> tuple[np.ndarray, np.ndarray]:
    x = check_score_matrix(scores_x, "scores_x")
    y = check_score_matrix(scores_y, "scores_y")
    if x.shape[1] != y.shape[1]:
        raise ScoreMatrixError(f"scores_x has {x.shape[1]} tasks and scores_y {y.shape[1]}: "
                               "the probability of improvement compares the two on the same tasks")
    return x, y


def _improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) averaged over tasks, for stacks x (k, m, T) and y (k, n, T) -> (k,)."""
    d = x[:, :, None, :] - y[:, None, :, :]  # (k, m, n, T): every (run of X, run of Y) pair, per task
    per_task = (d > 0).mean(axis=(1, 2)) + 0.5 * (d == 0).mean(axis=(1, 2))
    return per_task.mean(axis=1)


def probability_of_improvement(scores_x: Any, scores_y: Any) -> float:
    """rliable's P(X > Y): per task U / (m n) with ties counted 1/2, averaged over the tasks.

    ``scores_x`` is (m runs, T tasks), ``scores_y`` (n runs, T tasks): the run counts may differ, the tasks
    (columns, in the same order) may not. 0.5 means neither is better; P(X > Y) + P(Y > X) = 1.
    """
    x, y = _check_pair(scores_x, scores_y)
    return float(_improvement(x[None], y[None])[0])


def probability_of_improvement_estimate(scores_x: Any, scores_y: Any, reps: int = 2000, confidence: float = 0.95,
                                        seed: int = 0) -> IntervalEstimate:
    """:func:`probability_of_improvement` with a CI: X's and Y's runs redrawn independently, within each task."""
    x, y = _check_pair(scores_x, scores_y)
    _check_ci_args(reps, confidence)
    # one stream per group, so that the replicates do not depend on how they are chunked
    rng_x, rng_y = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    m, n, tasks = x.shape[0], y.shape[0], x.shape[1]
    chunk = max(1, _CHUNK_ENTRIES // (m * n * tasks))
    cols = np.arange(tasks)[None, None, :]
    out = []
    done = 0
    while done < reps:
        k = min(chunk, reps - done)
        xs = x[rng_x.integers(0, m, size=(k, m, tasks)), cols]
        ys = y[rng_y.integers(0, n, size=(k, n, tasks)), cols]
        out.append(_improvement(xs, ys))
        done += k
    lo, hi = _percentile_ci(np.concatenate(out), confidence)
    return IntervalEstimate(probability_of_improvement(x, y), float(lo), float(hi), float(confidence), int(reps))
