#!/usr/bin/env bash
# The evaluations behind the learned-control results, from the shipped models (agents/models/), -v1 envs:
#   bash agents/evaluate_learned.sh        (about 30 minutes on 2 cores)
# 1. every seed of every policy on the held-out test grid, against the best fixed k_th of each valve and
#    against the baseline's k_th frontier -> docs/results/learned/ (results.csv, summary.md,
#    over_seeds.json, frontier.json, frontier_<valve>.png, learning_curves.png, ...)
# 2. the reference case, baselines and the median seeds -> docs/results/learned/reference_<valve>/
# 3. bundles of three: the baselines and the learned k_th schedules on the bundle's test grid
#    -> docs/results/learned/units3/
# 4. robustness: baselines, median seeds and the robust policies on every fault scenario and on
#    randomized plants -> docs/results/learned/robustness/
# The best fixed k_th of each valve on -v1 (docs/results/learned/search/kth_<valve>_best.json).
set -euo pipefail
M=agents/models
KO=0.907
KM=0.730
groups=(orv_threshold mvs_threshold orv_residual mvs_residual orv_direct mvs_direct orv_threshold_robust
        mvs_threshold_robust)
refs=(--reference-kth "orv=$KO" "mvs=$KM")
policies="baseline:kth=$KO,baseline:kth=$KM"
for g in "${groups[@]}"; do policies+=",$M/$g"; done
python evaluate.py --policies "$policies" --grid test "${refs[@]}" --frontier --plots --no-progress \
  --out docs/results/learned

# the median seed of each group, from the statistics just written
median() { python -c "import json,sys; g=[x for x in json.load(open('docs/results/learned/over_seeds.json'))['groups']
if x['group']==sys.argv[1]]; print('agents/models/' + g[0]['median_seed_policy'])" "$1"; }
for v in orv mvs; do
  kth=$([ "$v" = orv ] && echo "$KO" || echo "$KM")
  python evaluate.py --policies "baseline:kth=$kth,$(median ${v}_threshold),$(median ${v}_residual),$(median ${v}_direct)" \
    --valves "$v" --grid reference --reference-kth "$v=$kth" --plots --no-progress --out "docs/results/learned/reference_$v"
done

# bundles of three: the same yardsticks on the bundle's held-out grid (k_th references: the two-muscle searches')
python evaluate.py --units 3 --policies "baseline:kth=$KO,baseline:kth=$KM,$M/orv_threshold_units3,$M/mvs_threshold_units3" \
  --grid test_units3 "${refs[@]}" --frontier --plots --no-progress --out docs/results/learned/units3

robust="baseline:kth=$KO,baseline:kth=$KM"
for g in orv_threshold mvs_threshold orv_residual mvs_residual orv_direct mvs_direct; do robust+=",$(median $g)"; done
robust+=",$M/orv_threshold_robust,$M/mvs_threshold_robust"
python evaluate.py --policies "$robust" --grid test "${refs[@]}" --randomized-plants 3 --no-progress \
  --faults burst_unit1,burst_unit1_noskip,leak_unit2,payload_step,supply_droop,degraded_valve,sensor_bias \
  --out docs/results/learned/robustness
