#!/usr/bin/env bash
# Copy the trained seeds of the learned-control results from runs/ into agents/models/ (committed):
# per seed its config, final model, VecNormalize statistics and learning curve; no checkpoints, no
# TensorBoard logs, no best_model (the results score the final models).
#
#   bash agents/ship_models.sh orv_threshold mvs_threshold ...
set -euo pipefail
for group in "$@"; do
  src="runs/$group"
  dst="agents/models/$group"
  [ -f "$src/seeds.json" ] || { echo "ship_models.sh: $src is not a multi-seed root (no seeds.json)" >&2; exit 2; }
  rm -rf "$dst.tmp" && mkdir -p "$dst.tmp"
  cp "$src/seeds.json" "$dst.tmp/"
  for run in "$src"/seed_*; do
    seed="$(basename "$run")"
    mkdir -p "$dst.tmp/$seed/eval"
    cp "$run/config.json" "$run/model.zip" "$run/vecnormalize.pkl" "$dst.tmp/$seed/"
    cp "$run/eval/tracking.json" "$dst.tmp/$seed/eval/"
  done
  rm -rf "$dst" && mv "$dst.tmp" "$dst"   # the old copy goes only once the new one is complete
  echo "shipped $dst ($(du -sh "$dst" | cut -f1))"
done
