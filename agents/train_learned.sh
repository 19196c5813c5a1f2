#!/usr/bin/env bash
# The training runs behind the README's learned-control results, from the shipped defaults
# (orv_gym/hyperparams/ppo.yml). One queue per valve; the two queues use one core each:
#
#   bash agents/train_learned.sh orv > runs/learned_orv.log 2>&1 &
#   bash agents/train_learned.sh mvs > runs/learned_mvs.log 2>&1 &
#
# Each `--seeds` line writes runs/<name>/seed_<N>/ (a train.py run folder each) and runs/<name>/summary.md.
# The best fixed k_th of each valve on -v1 (the references and the residual policies' baselines) comes from
#   python sweep.py --target baseline --valve orv --param kth=0.2:1.0 --trials 32 --scheduler none --train-algo ppo
# (docs/results/learned/search_kth_<valve>.json).
set -euo pipefail
valve="${1:?usage: train_learned.sh orv|mvs}"
case "$valve" in
  orv) env=orv_gym/ORVArm-v1; kth=0.907 ;;
  mvs) env=orv_gym/MVSArm-v1; kth=0.730 ;;
  *) echo "train_learned.sh: valve must be orv or mvs, got '$valve'" >&2; exit 2 ;;
esac
common=(--env "$env" --algo ppo --vec-env batched --eval-freq 25000 --save-freq 100000 --no-progress)
robust='{"randomize": {"tip_mass": [0.9, 1.1], "precharge_pressure": [0.9, 1.1], "bulk_modulus": [0.8, 1.2], "nominal_flow": [0.9, 1.1]}, "obs_noise": {"angle_rad": 0.0001, "pressure_pa": 5000.0}}'

# The shipped -v1 models: the learned k_th schedule (5 seeds) and its bundle-of-three variant (3 seeds). One
# 500 000-step seed takes 11-16 min of one core on the -v1 plant (docs/results/learned/training/*.json).
# `bash agents/train_learned.sh <valve> all` also trains the residual, robust and direct policies (not
# retrained for the -v1 results: docs/learned-control.md says what that leaves out).
# the learned k_th schedule (threshold mode, the shipped default)
python train.py "${common[@]}" --seeds 0-4 --out "runs/${valve}_threshold"
# bundles of three (units=3, the task range of benchmarks/task_distribution.py --units 3): one k_th
# schedule shared by the recruitment stages, as with two muscles (the action stays one number)
python train.py "${common[@]}" --seeds 0-2 --env-kwargs '{"units": 3, "mass_kg": [1.7, 3.4]}' \
  --out "runs/${valve}_threshold_units3"
[ "${2:-}" = all ] || exit 0
# residual on the best fixed k_th, and direct (no baseline), 200 000 steps
python train.py "${common[@]}" --seeds 0-2 --timesteps 200000 --env-kwargs "action_mode=residual,kth=${kth}" \
  --out "runs/${valve}_residual"
# robust: the learned k_th schedule trained on randomized plants with sensor noise (ROBUST_RANDOMIZE, ROBUST_OBS_NOISE)
python train.py "${common[@]}" --seeds 0 --env-kwargs "$robust" --out "runs/${valve}_threshold_robust"
python train.py "${common[@]}" --seeds 0-2 --timesteps 200000 --env-kwargs action_mode=direct --out "runs/${valve}_direct"
