"""rliable's own point estimates on fixed score matrices: the reference tests/test_stats.py checks the package against.

    python3 -m venv /tmp/rliable_venv && /tmp/rliable_venv/bin/pip install rliable "pandas<3"
    /tmp/rliable_venv/bin/python benchmarks/rliable_reference.py      # -> tests/data/rliable_reference.json

Run in a throwaway venv outside the repository, not the project's: rliable 1.2.0 imports only with pandas < 3
(its ``arch < 8`` pin breaks on pandas 3.1) and the project has pandas 3, so the package keeps its own
estimators (:mod:`orv_gym.sweeps.stats`) and this script records what rliable itself computes, for the test
to compare them at 1e-12. Only numpy and rliable are imported (not ``orv_gym``, whose dependencies that venv
lacks), so the fixture is written with a temporary file and ``os.replace`` here rather than through
``orv_gym.atomic_files``.

Point estimates (deterministic; the test asks for equality to 1e-12):

* ``rliable.metrics.aggregate_iqm`` on each matrix;
* ``rliable.library.score_distributions`` (the performance profile ``create_performance_profile`` returns
  as its point estimate with the default ``use_score_distribution=True``) on a threshold grid that includes
  values equal to entries, where "> tau" must be strict;
* ``rliable.metrics.probability_of_improvement`` for pairs with different run counts, a one-run yardstick,
  tied entries and a task whose columns are identical (rliable's 0.5 shortcut).

Bootstrap CIs, as a check of the resampling scheme only: rliable's bootstrap draws from numpy's global random
state (seeded here with ``np.random.seed``) through ``arch``, which the package does not reproduce replicate for
replicate, so the test compares its CIs with these within Monte Carlo error. The matrices for it (``f``, ``g``)
carry a strong per-run offset shared by all tasks, where resampling each task's runs independently (rliable's
``StratifiedBootstrap``) gives a markedly narrower IQM CI than resampling whole runs would: the check tells the
two schemes apart. IQM and profile with 20000 replicates; the probability of improvement with 2000 (rliable
evaluates it in a Python loop over tasks per replicate: about 25 s for 2000).

The matrices are drawn from a seeded generator, rounded (2 decimals; 3 for ``f``, ``g``) so that ties occur,
and stored in the fixture beside the results, so the test reads exactly the inputs rliable saw. About a
minute on one core.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import platform
import tempfile
from pathlib import Path

import numpy as np
from rliable import library, metrics

OUT = Path(__file__).resolve().parents[1] / "tests" / "data" / "rliable_reference.json"


def matrices() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(20211206)  # fixed: the fixture is a function of this script only
    a = np.round(rng.normal(0.4, 0.5, size=(5, 7)), 2)  # 35 entries: IQM cuts int(35 / 4) = 8 from each end
    b = np.round(rng.normal(0.6, 0.4, size=(3, 7)), 2)  # fewer runs than a
    c = np.round(rng.normal(0.5, 0.3, size=(1, 7)), 2)  # a deterministic yardstick: one run
    b[1, 2] = a[3, 2]  # a tie across groups
    b[:, 4] = a[:3, 4]  # overlapping runs on one task
    d = a.copy()
    d[:, 0] = d[:, 0] + 0.25  # differs from a on task 0 only; identical columns elsewhere (the 0.5 shortcut)
    e = np.round(rng.uniform(-1.0, 1.5, size=(4, 6)), 1)  # 24 entries (a multiple of 4), many ties
    boot = np.random.default_rng(5)
    f = np.round(boot.normal(0, 0.4, size=(6, 1)) + boot.normal(0.5, 0.1, size=(6, 5)), 3)  # per-run offsets
    g = np.round(boot.normal(0, 0.4, size=(4, 1)) + boot.normal(0.6, 0.1, size=(4, 5)), 3)
    return {"a": a, "b": b, "c": c, "d": d, "e": e, "f": f, "g": g}


def bootstrap_cis(f: np.ndarray, g: np.ndarray, profile_taus: list[float]) -> dict:
    out: dict = {"profile_taus": profile_taus}
    np.random.seed(0)
    _, ci = library.get_interval_estimates({"f": f}, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=20000)
    out["iqm_f"] = {"reps": 20000, "ci": [float(v) for v in ci["f"][:, 0]]}
    np.random.seed(0)
    _, ci = library.get_interval_estimates(
        {"fg": [f, g]}, lambda x, y: np.array([metrics.probability_of_improvement(x, y)]), reps=2000)
    out["probability_of_improvement_f>g"] = {"reps": 2000, "ci": [float(v) for v in ci["fg"][:, 0]]}
    np.random.seed(0)
    _, ci = library.create_performance_profile({"f": f}, profile_taus, reps=20000)
    out["performance_profile_f"] = {"reps": 20000, "ci_low": [float(v) for v in ci["f"][0]],
                                    "ci_high": [float(v) for v in ci["f"][1]]}
    return out


def main() -> None:
    m = matrices()
    taus = sorted({-1.0, -0.5, 0.0, 0.25, 0.5, 0.75, 1.0, 1.5, float(m["a"][0, 0]), float(m["e"][1, 1])})
    iqm = {k: float(metrics.aggregate_iqm(v)) for k, v in m.items()}
    profile = {k: [float(f) for f in library.score_distributions(v, taus)] for k, v in m.items()}
    pairs = [("a", "b"), ("b", "a"), ("a", "c"), ("c", "a"), ("b", "c"), ("a", "d"), ("d", "a"), ("a", "a")]
    poi = {f"{x}>{y}": float(metrics.probability_of_improvement(m[x], m[y])) for x, y in pairs}
    versions = {name: importlib.metadata.version(name) for name in ("rliable", "numpy", "scipy", "arch", "pandas")}
    doc = {
        "made_by": "benchmarks/rliable_reference.py (run in a venv with rliable and pandas < 3)",
        "versions": versions, "python": platform.python_version(),
        "matrices": {k: v.tolist() for k, v in m.items()},
        "taus": taus,
        "iqm": iqm,
        "performance_profile": profile,
        "probability_of_improvement": poi,
        "bootstrap": bootstrap_cis(m["f"], m["g"], [0.2, 0.4, 0.6, 0.8]),
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=OUT.parent, prefix=f".{OUT.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(doc, f, indent=1)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, OUT)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
