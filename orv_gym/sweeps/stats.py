"""Aggregate statistics over seeds, in rliable's convention (Agarwal et al., NeurIPS 2021), numpy only.

``rliable`` installs but does not import with the current pandas / arch
releases (``arch`` fails at import), so the two functions it would give are
written out here:

* IQM: the interquartile mean of all (run x task) scores pooled, i.e. the
  mean of the middle 50 % (scipy's ``trim_mean(..., 0.25)`` on the flattened
  matrix, which is what ``rliable.metrics.aggregate_iqm`` computes).
* 95 % stratified bootstrap CI: resample the runs (seeds) with replacement
  independently within each task (condition), recompute the IQM, take the
  2.5 / 97.5 percentiles of the replicates.

Scores of shape (runs, tasks); NaN entries (a metric undefined for an episode,
e.g. the efficiency of a failed roll-out) are left out.
"""

from __future__ import annotations

import numpy as np


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of the finite entries (the mean of the middle 50 %, fractional ends weighted)."""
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
