#!/usr/bin/env bash
# Train the shipped PPO pilot from nothing: PPO from scratch (3 M steps) and its
# checkpoint selection, then the energy stage (1 M steps from the selected model with the
# reward's energy term on and a heavier speed term) and its selection, the held-out test,
# then ship (planners/ppo/models/). Usage:
#   bash scripts/train_ppo.sh [RUN_ROOT] [--seed N] [--no-ship]
# RUN_ROOT defaults to runs/ppo_v2 (logs in RUN_ROOT/*.log). --seed N trains both stages
# with training seed N (the shipped model: the default, 0; env i gets N + i, so seeds of one
# recipe are best 100000 apart). --no-ship stops after the second selection: no test, no
# ship (scripts/train_recipe.sh trains a recipe's seeds so and reports them together).
# Both stages use both cores (--env-threads 2 --update-threads 2), as the shipped model
# was trained, which pays only on an otherwise idle machine: beside another CPU-bound job
# those two flags make a run about ten times slower. Dropping them changes the update's
# float rounding, so the model is then close to, not bit-equal with, the shipped one.
# See docs/training.md.
set -euo pipefail
cd "$(dirname "$0")/.."
root=runs/ppo_v2
seed=()
ship=1
while [ $# -gt 0 ]; do
    case "$1" in
        --seed)
            [ $# -ge 2 ] || { echo "train_ppo.sh: --seed needs a number" >&2; exit 2; }
            seed=(--seed "$2")
            shift 2
            ;;
        --no-ship) ship=0; shift ;;
        -*) echo "train_ppo.sh: unknown option $1 (expected --seed N or --no-ship)" >&2; exit 2 ;;
        *) root="$1"; shift ;;
    esac
done
bash scripts/setup.sh
mkdir -p "$root"
py=.venv/bin/python
threads=(--env-threads 2 --update-threads 2)
started=$(date +%s)
$py -m train.ppo --preset full "${threads[@]}" "${seed[@]}" --out "$root/ppo" \
    --no-progress-bar 2>&1 | tee "$root/ppo.log"
$py -m train.select_checkpoint "$root/ppo" --episodes 20 --last 3 | tee "$root/select.log"
$py -m train.ppo --preset full "${threads[@]}" "${seed[@]}" --init "$root/ppo/selected_model.zip" \
    --reward-energy 0.05 --reward-speed 3 --learning-rate 1e-4 --timesteps 1000000 \
    --out "$root/energy" --no-progress-bar 2>&1 | tee "$root/energy.log"
$py -m train.select_checkpoint "$root/energy" --episodes 20 --last 3 \
    | tee "$root/select_energy.log"
if [ "$ship" = 1 ]; then
    $py -m train.evaluate_ppo --model "$root/energy/selected_model.zip" --episodes 100 \
        --ship "$root/energy" --no-progress-bar | tee "$root/test.log"
    echo "train_ppo.sh: from nothing to shipped in $(( $(date +%s) - started )) s"
else
    echo "train_ppo.sh: from nothing to $root/energy/selected_model.zip in $(( $(date +%s) - started )) s"
fi
