#!/usr/bin/env bash
# The evaluations behind the learned-control results, from the shipped models (agents/models/), -v1 envs:
#   bash agents/evaluate_learned.sh        (every part below)
#   bash agents/evaluate_learned.sh test reference     (only the parts named: test generalization reference reference_case units3 robustness)
# 1. test: every seed of every learned group (the k_th schedules, the recipe comparison, residual and direct)
#    on the held-out test grid, against the best fixed k_th of each
#    valve and against the baseline's k_th frontier -> docs/results/learned/ (results.csv, summary.md,
#    over_seeds.json, frontier.json, frontier_<valve>.png, learning_curves.png, ...)
# 1b. generalization: the residual-on-the-table groups and the previous best on the generalization draw (48 tasks drawn with seed 2602, masses up to
#    10 % beyond the range included; docs/results/yardsticks/conditions_generalization_n2.json), scored against
#    its own bound (bound_gen_n2.json) -> docs/results/learned/generalization/
# 2. reference: the reference case, the best baseline and the median seed -> docs/results/learned/reference_<valve>/
# 2b. reference_case: every group and the yardsticks on the study's reference case, against its bound
#    -> docs/results/yardsticks/reference_case/ (the yardsticks report's reference-case rungs)
# 3. units3: bundles of three: the same on the bundle's test grid -> docs/results/learned/units3/
# 4. robustness: the best baselines, the table, the median seeds and the robust schedules on every fault scenario and on
#    randomized plants
#    -> docs/results/learned/robustness/
# The best fixed k_th of each valve on -v1: docs/results/learned/search/kth_<valve>_best.json.
set -euo pipefail
# the best fixed k_th of a valve on -v1, read from the search's result file (3 decimals: the policy labels of the
# committed results, baseline:kth=0.907 for 0.9073...)
best_kth() {
  python -c 'import json, sys; print("%.3f" % json.load(open(sys.argv[1]))["best"]["params"]["kth"])' \
    "docs/results/learned/search/kth_$1_best.json"
}
M=agents/models
KO=$(best_kth orv)
KM=$(best_kth mvs)
refs=(--reference-kth "orv=$KO" "mvs=$KM")
parts=("$@")
[ ${#parts[@]} -gt 0 ] || parts=(test generalization reference reference_case units3 robustness)
wants() { [[ " ${parts[*]} " == *" $1 "* ]]; }

# the per-task k_th table (docs/results/yardsticks/kth_table_<valve>_n<units>.npz, benchmarks/kth_table.py) and its
# family over the energy weights the table was tuned for (its frontier), read from the ORV's table file
table_family() {
  python -c 'import sys; from orv_gym.yardsticks.table import KthTable, shipped_table_path
t = KthTable.load(shipped_table_path("orv", int(sys.argv[1])))
print(",".join(["baseline:kth=table"] + [f"baseline:kth=table,weight={w:g}" for w in t.energy_weights
                                         if abs(w - t.reward_energy) > 1e-15]))' "$1"
}
# the per-task bound (benchmarks/bound.py): the normalized scores in over_seeds.json (evaluate.py --bound)
bound_of() { local f="docs/results/yardsticks/bound_$1.json"; [ -f "$f" ] && echo "--bound $f" || true; }
# the learned groups of two muscles scored on the test grid and the generalization draw
GROUPS2="orv_residual_table mvs_residual_table orv_threshold mvs_threshold orv_threshold_absolute mvs_threshold_normalized
         orv_residual mvs_residual orv_direct mvs_direct"
GROUPS3="orv_residual_table_units3 mvs_residual_table_units3 orv_threshold_units3 mvs_threshold_units3"
policies_of() {  # units, groups
  local p="baseline:kth=$KO,baseline:kth=$KM,$(table_family "$1")"
  for group in $2; do p+=",$M/$group"; done
  echo "$p"
}

if wants test; then
  # shellcheck disable=SC2046
  python evaluate.py --policies "$(policies_of 2 "$GROUPS2")" --grid test "${refs[@]}" --frontier $(bound_of n2) \
    --plots --no-progress --workers 2 --out docs/results/learned
fi
if wants generalization; then
  # the new groups and the previous best of each valve; a coarser k_th sweep for the global k_th (0.4..1 by 0.05
  # with 0.99, 0.3 and 0.2: the table's range and beyond) to keep the 48 tasks at about 15 minutes
  # shellcheck disable=SC2046
  python evaluate.py --policies "$(policies_of 2 "orv_residual_table mvs_residual_table orv_threshold_absolute mvs_threshold")" \
    --conditions docs/results/yardsticks/conditions_generalization_n2.json "${refs[@]}" \
    --frontier-kth 0.4:1:0.05,0.99,0.3,0.2 $(bound_of gen_n2) --no-progress --workers 2 \
    --out docs/results/learned/generalization
fi

# the median seed of each group, from the test grid's statistics
median() { python -c "import json,sys; g=[x for x in json.load(open('docs/results/learned/over_seeds.json'))['groups']
if x['group']==sys.argv[1]]; print('agents/models/' + g[0]['median_seed_policy'])" "$1"; }
if wants reference; then
  for v in orv mvs; do
    kth=$([ "$v" = orv ] && echo "$KO" || echo "$KM")
    python evaluate.py --policies "baseline:kth=$kth,$(median ${v}_threshold)" --valves "$v" --grid reference \
      --reference-kth "$v=$kth" --plots --no-progress --out "docs/results/learned/reference_$v"
  done
fi

if wants reference_case; then
  # shellcheck disable=SC2046
  python evaluate.py --policies "baseline:kth=$KO,baseline:kth=$KM,baseline:kth=table$(for g in $GROUPS2; do printf ',%s' "$M/$g"; done)" \
    --grid reference "${refs[@]}" --frontier $(bound_of n2) --no-progress --workers 2 \
    --out docs/results/yardsticks/reference_case
fi

if wants units3; then
  # shellcheck disable=SC2046
  python evaluate.py --units 3 --policies "$(policies_of 3 "$GROUPS3")" --grid test_units3 "${refs[@]}" --frontier \
    $(bound_of n3) --plots --no-progress --workers 2 --out docs/results/learned/units3
fi


if wants robustness; then
  python evaluate.py --policies "baseline:kth=$KO,baseline:kth=$KM,baseline:kth=table,$(median orv_threshold),$(median mvs_threshold),$(median orv_residual_table),$(median mvs_residual_table),$M/orv_threshold_robust,$M/mvs_threshold_robust" \
    --grid test "${refs[@]}" --randomized-plants 3 --no-progress --workers 2 \
    --faults burst_unit1,burst_unit1_noskip,leak_unit2,payload_step,supply_droop,degraded_valve,sensor_bias \
    --out docs/results/learned/robustness
fi
