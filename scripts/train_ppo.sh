#!/usr/bin/env bash
# Train the shipped PPO pilot from nothing: PPO from scratch (3 M steps, seed 0),
# checkpoint selection on validation seeds, the held-out test, then ship
# (planners/ppo/models/). Usage:
#   bash scripts/train_ppo.sh [RUN_ROOT]      (default runs/ppo_v2; logs in RUN_ROOT/*.log)
# See README, "PPO" (also for the energy fine-tuning stage that was tried and not shipped).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
root="${1:-runs/ppo_v2}"
mkdir -p "$root"
py=.venv/bin/python
started=$(date +%s)
$py -m train.ppo --preset full --out "$root/ppo" --no-progress-bar 2>&1 | tee "$root/ppo.log"
$py -m train.select_checkpoint "$root/ppo" --episodes 20 --last 3 | tee "$root/select.log"
$py -m train.evaluate_ppo --model "$root/ppo/selected_model.zip" --episodes 100 \
    --ship "$root/ppo" --no-progress-bar | tee "$root/test.log"
echo "train_ppo.sh: from nothing to shipped in $(( $(date +%s) - started )) s"
