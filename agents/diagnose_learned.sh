#!/usr/bin/env bash
# The recipe diagnosis behind the residual-on-the-table models (docs/learned-control.md, "Why today's
# policies stop at the table"): one ORV seed per variant, each scored on the validation draw of tasks
# (never the test grid or the generalization draw) by benchmarks/learned_validation.py:
#
#   bash agents/diagnose_learned.sh          # about 35 minutes of the 2-core machine, two runs at a time
#
# -> docs/results/learned/diagnosis/validation_orv.json (every run's final model against the table, per task).
set -euo pipefail
D=agents/diagnosis
R=runs/diagnosis
common=(--env orv_gym/ORVArm-v1 --algo ppo --vec-env batched --eval-freq 25000 --save-freq 0 --no-progress --seed 0)
train() {  # name, hyperparameter file, extra arguments
  local name=$1 file=$2; shift 2
  python train.py "${common[@]}" --hyperparams "$file" "$@" --out "$R/$name" > "$R/$name.log" 2>&1
}
mkdir -p "$R"
# the reward: absolute, normalized per task (factor clipped to 0.1..30, and to 0.5..4), at a constant rate
train absolute_200k "$D/residual_table_absolute.yml" --timesteps 200000 &
train normalized_200k "$D/residual_table_normalized.yml" --timesteps 200000 &
wait
train normalized_clip4_300k "$D/residual_table_normalized_clip4.yml" --timesteps 300000 &
# training length and exploration at a constant rate
train absolute_1m "$D/residual_table_absolute.yml" --timesteps 1000000 --eval-freq 50000 &
wait
train std2_1m "$D/residual_table_std2.yml" --timesteps 1000000 --eval-freq 50000 &
# the learning rate decayed to 0 over 500 000 steps, with the absolute reward and with the easy rises boosted
train absolute_lindecay_500k "$D/residual_table_lindecay.yml" &
wait
train boost_easy_lindecay_500k agents/ppo_residual_table.yml &
wait
python benchmarks/learned_validation.py "$R"/absolute_200k "$R"/normalized_200k "$R"/normalized_clip4_300k \
  "$R"/absolute_1m "$R"/std2_1m "$R"/absolute_lindecay_500k "$R"/boost_easy_lindecay_500k \
  agents/models/orv_threshold_absolute/seed_0 agents/models/orv_threshold/seed_0 agents/models/orv_residual/seed_0 \
  --out docs/results/learned/diagnosis/validation_orv.json
