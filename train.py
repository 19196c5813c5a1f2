"""``python train.py ...``: the training command line from a checkout (the same as ``orv-train``).

See ``python train.py --help`` and :mod:`orv_gym.cli.train`; the logic is in :mod:`orv_gym.training`.
"""

from orv_gym.cli.train import main

if __name__ == "__main__":
    raise SystemExit(main())
