"""Sweeps on Ray: multi-seed training, hyperparameter / k_th search, evaluation fan-out.

Nothing here imports Ray at import time: ``import orv_gym`` and the local
paths of ``train.py`` / ``evaluate.py`` stay as light as before. Ray is
imported by the functions that need it (``backend.init`` first).

* :mod:`.backend`      Ray start-up: an embedded local instance, or joining a cluster
  (``--ray-address`` / ``RAY_ADDRESS``), with a one-line error for an unreachable one.
* :mod:`.seeds`        ``train.py --seeds 0-4``: one Ray task per seed (retried on a worker's
  death, resuming from the seed's last checkpoint), then IQM + 95 % stratified
  bootstrap CI over the seeds (JSON + Markdown).
* :mod:`.stats`        IQM and the stratified bootstrap (rliable's convention, numpy only).
* :mod:`.search`       ``python -m orv_gym.sweeps.search``: Ray Tune + Optuna (+ ASHA / median
  stopping) over an algorithm's hyperparameters or the baseline's ``k_th``.
* :mod:`.evaluate_ray` ``evaluate.py --backend ray``: the evaluation jobs as Ray tasks.
"""

from __future__ import annotations


class SweepError(ValueError):
    """A sweep setting that cannot run; the message names the value (exit code 2 at the command lines)."""
