#!/usr/bin/env bash
# The shipped recipe (scripts/train_ppo.sh) over several training seeds, reported as a
# recipe rather than one draw (docs/training.md#reporting-a-recipe-over-its-training-seeds).
# Usage:
#   bash scripts/train_recipe.sh [RUN_ROOT] [SEED ...]
# RUN_ROOT defaults to runs/recipe, the seeds to 0 100000 200000. Each seed is one
# uninterrupted `scripts/train_ppo.sh RUN_ROOT/seed_SEED --seed SEED --no-ship` (about 20
# minutes each on the idle machine; both cores, so run nothing else beside it). Then
# `python -m train.recipe` flies every seed's model on the same 100 held-out test forests
# and writes RUN_ROOT/recipe.json, .md and .png (each seed's success, energy and speed
# error, and the stratified bootstrap interval across seeds), and `python -m
# train.learning_curves` draws the seeds' first stages (validation success against env
# steps and minutes) to RUN_ROOT/learning_curves.png. Nothing is shipped: ship the chosen
# seed with `python -m train.evaluate_ppo --model RUN_ROOT/seed_S/energy/selected_model.zip
# --episodes 100 --ship RUN_ROOT/seed_S/energy`.
set -euo pipefail
cd "$(dirname "$0")/.."
root="${1:-runs/recipe}"
shift $(( $# > 0 ? 1 : 0 ))
seeds=("$@")
[ ${#seeds[@]} -gt 0 ] || seeds=(0 100000 200000)
mkdir -p "$root"
started=$(date +%s)
runs=()
curves=()
for s in "${seeds[@]}"; do
    bash scripts/train_ppo.sh "$root/seed_$s" --seed "$s" --no-ship
    runs+=(--run "s$s=$root/seed_$s/energy")
    curves+=(--run "s$s=$root/seed_$s/ppo")
done
py=.venv/bin/python
$py -m train.recipe "${runs[@]}" --episodes 100 --out "$root/recipe.json" --no-progress-bar \
    | tee "$root/recipe.log"
$py -m train.learning_curves "${curves[@]}" --out "$root/learning_curves.png" \
    | tee "$root/learning_curves.log"
echo "train_recipe.sh: ${#seeds[@]} seeds trained and reported in $(( $(date +%s) - started )) s"
