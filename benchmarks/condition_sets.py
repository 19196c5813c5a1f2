"""Write the tables' task draws as condition files that ``evaluate.py --conditions`` reads.

The validation draw (seed 2601, 48 tasks: where the table's scheme and the learned recipe were chosen) and
the generalization draw (seed 2602: 40 tasks uniform over the task distribution plus 8 with masses up to
10 % beyond its ends; never trained or selected on) were drawn by ``benchmarks/kth_table.py`` and live in
its reports (``sets`` of ``docs/results/yardsticks/kth_table_<valve>_n<units>.json``, the same for both
valves). This copies them out, one file per set and bundle size:

    python benchmarks/condition_sets.py     # -> docs/results/yardsticks/conditions_<set>_n<units>.json
"""

from __future__ import annotations

import json
import sys

from orv_gym.atomic_files import atomic_write_text
from orv_gym.yardsticks.table import TABLE_FOLDER, shipped_table_path

SETS = ("validation", "generalization")


def main() -> int:
    for units in (2, 3):
        reports = {v: json.loads(shipped_table_path(v, units).with_suffix(".json").read_text()) for v in ("orv", "mvs")}
        for name in SETS:
            pairs = [reports[v]["sets"][name]["conditions"] for v in reports]
            if pairs[0] != pairs[1]:
                raise SystemExit(f"the ORV's and the MVS's {name} draws differ (n={units})")
            out = TABLE_FOLDER / f"conditions_{name}_n{units}.json"
            atomic_write_text(out, json.dumps({
                "set": name, "units": units, "source": str(shipped_table_path("orv", units).with_suffix(".json").name),
                "command": "python benchmarks/condition_sets.py", "conditions": pairs[0]}, indent=1) + "\n")
            print(f"{out}: {len(pairs[0])} conditions")
    return 0


if __name__ == "__main__":
    sys.exit(main())
