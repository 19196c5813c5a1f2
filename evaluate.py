"""``python evaluate.py ...``: the evaluation command line from a checkout (the same as ``orv-evaluate``).

See ``python evaluate.py --help`` and :mod:`orv_gym.cli.evaluate`; the logic is in :mod:`orv_gym.evaluation`.
"""

from orv_gym.cli.evaluate import main

if __name__ == "__main__":
    raise SystemExit(main())
