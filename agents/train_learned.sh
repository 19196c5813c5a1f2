#!/usr/bin/env bash
# The training runs behind the README's learned-control results, from the shipped defaults
# (orv_gym/hyperparams/ppo.yml). One queue per valve; the two queues use one core each:
#
#   bash agents/train_learned.sh orv all > runs/learned_orv.log 2>&1 &
#   bash agents/train_learned.sh mvs all > runs/learned_mvs.log 2>&1 &
#
# (without `all`: only the schedules of the README's results and the bundles of three)
#
# Each `--seeds` line writes runs/<name>/seed_<N>/ (a train.py run folder each) and runs/<name>/summary.md.
# The best fixed k_th of each valve on -v1 (the references and the residual policies' baselines) comes from
#   python sweep.py --target baseline --valve orv --param kth=0.2:1.0 --trials 32 --scheduler none --train-algo ppo
# (docs/results/learned/search/kth_<valve>_best.json).
set -euo pipefail
# the best fixed k_th of a valve on -v1, read from the search's result file (3 decimals: the policy labels of the
# committed results, baseline:kth=0.907 for 0.9073...)
best_kth() {
  python -c 'import json, sys; print("%.3f" % json.load(open(sys.argv[1]))["best"]["params"]["kth"])' \
    "docs/results/learned/search/kth_$1_best.json"
}
valve="${1:?usage: train_learned.sh orv|mvs}"
case "$valve" in
  orv) env=orv_gym/ORVArm-v1 ;;
  mvs) env=orv_gym/MVSArm-v1 ;;
  *) echo "train_learned.sh: valve must be orv or mvs, got '$valve'" >&2; exit 2 ;;
esac
kth=$(best_kth "$valve")
common=(--env "$env" --algo ppo --vec-env batched --eval-freq 25000 --save-freq 100000 --no-progress)
robust='{"randomize": {"tip_mass": [0.9, 1.1], "precharge_pressure": [0.9, 1.1], "bulk_modulus": [0.8, 1.2], "nominal_flow": [0.9, 1.1]}, "obs_noise": {"angle_rad": 0.0001, "pressure_pa": 5000.0}}'

# The shipped -v1 models (orv_gym/hyperparams/ppo.yml; its orv_gym/ORVArm-v1 entry adds the per-task normalized
# tracking reward, orv_gym/training/reward_scale.py). One 500 000-step seed takes 11-16 min of one core on the
# -v1 plant, a 200 000-step one 4-6 min (docs/results/learned/training/*.json).
# the learned k_th schedule (threshold mode, the shipped default), 5 seeds
python train.py "${common[@]}" --seeds 0-4 --out "runs/${valve}_threshold"
# bundles of three (units=3, the task range of benchmarks/task_distribution.py --units 3): one k_th
# schedule shared by the recruitment stages, as with two muscles (the action stays one number). Trained
# before the ORV's reward normalization: agents/ppo_absolute_reward.yml is ppo.yml without the ORV entry.
python train.py "${common[@]}" --seeds 0-2 --env-kwargs '{"units": 3, "mass_kg": [1.7, 3.4]}' \
  --hyperparams agents/ppo_absolute_reward.yml --out "runs/${valve}_threshold_units3"
# the residual on the table (agents/ppo_residual_table.yml: a valve-command residual on the baseline with
# the per-task table's k_th, kth=table), 500 000 steps, 5 seeds, for two and for three muscles: the
# results' best learned policies (docs/learned-control.md). 215-290 s per seed with two trainings sharing the
# 2 cores (docs/results/learned/training/<valve>_residual_table*.json).
residual_table=(--hyperparams agents/ppo_residual_table.yml)
python train.py "${common[@]}" "${residual_table[@]}" --seeds 0-4 --out "runs/${valve}_residual_table"
python train.py "${common[@]}" "${residual_table[@]}" --seeds 0-4 --env-kwargs '{"units": 3, "mass_kg": [1.7, 3.4]}' \
  --out "runs/${valve}_residual_table_units3"
[ "${2:-}" = all ] || exit 0
# residual on the best fixed k_th, and direct (no baseline), 200 000 steps, 3 seeds each, with the absolute
# tracking reward on both valves: the normalized one made the ORV's residual policy worse (validation IAE
# 4.6e-3 against 1.9e-3 rad s for seed 0; docs/results/learned/design_trials/orv_residual_normalized.json
# against docs/results/learned/training/orv_residual.json)
absolute=(--hyperparams agents/ppo_absolute_reward.yml)
python train.py "${common[@]}" "${absolute[@]}" --seeds 0-2 --timesteps 200000 \
  --env-kwargs "action_mode=residual,kth=${kth}" --out "runs/${valve}_residual"
python train.py "${common[@]}" "${absolute[@]}" --seeds 0-2 --timesteps 200000 --env-kwargs action_mode=direct \
  --out "runs/${valve}_direct"
# robust: the learned k_th schedule trained on randomized plants with sensor noise (ROBUST_RANDOMIZE, ROBUST_OBS_NOISE)
python train.py "${common[@]}" --seeds 0 --env-kwargs "$robust" --out "runs/${valve}_threshold_robust"
# the recipe comparison (docs/learned-control.md): the ORV's schedule with the absolute tracking reward (5 seeds,
# the first -v1 models), and the MVS's with the normalized one (seed 3, its worst seed with the absolute reward)
if [ "$valve" = orv ]; then
  python train.py "${common[@]}" "${absolute[@]}" --seeds 0-4 --out runs/orv_threshold_absolute
else
  python train.py "${common[@]}" --seeds 3 --hyperparams agents/ppo_normalized_reward.yml --out runs/mvs_threshold_normalized
fi
