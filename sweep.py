#!/usr/bin/env python
"""Hyperparameter / k_th search on Ray Tune + Optuna: a shim for ``python -m orv_gym.sweeps.search``.

    python sweep.py --target baseline --valve mvs --param kth=0.5:1.0 --trials 24
"""

from orv_gym.sweeps.search import main

if __name__ == "__main__":
    raise SystemExit(main())
