#!/usr/bin/env bash
# Train the shipped PPO pilot from nothing: three PPO stages, checkpoint selection on
# validation seeds, the held-out test, then ship (planners/ppo/models/). Usage:
#   bash scripts/train_ppo.sh [RUN_ROOT]      (default runs/ppo_v2; logs in RUN_ROOT/*.log)
# Stage 1 learns to fly the commanded speed from scratch (3 M steps); stages 2 and 3
# fine-tune it with the energy term of the reward (1 M steps each, lower step size; stage 3
# also doubles the speed weight). Seed 0 throughout. See README, "PPO".
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
root="${1:-runs/ppo_v2}"
mkdir -p "$root"
py=.venv/bin/python
started=$(date +%s)
$py -m train.ppo --preset full --out "$root/stage1" --no-progress-bar 2>&1 | tee "$root/stage1.log"
$py -m train.select_checkpoint "$root/stage1" --episodes 20 --last 3 | tee "$root/select1.log"
$py -m train.ppo --preset full --timesteps 1000000 --reward-energy 0.05 --learning-rate 1e-4 \
    --init "$root/stage1/selected_model.zip" --out "$root/stage2" --no-progress-bar \
    2>&1 | tee "$root/stage2.log"
$py -m train.ppo --preset full --timesteps 1000000 --reward-speed 4 --reward-energy 0.1 \
    --learning-rate 1e-4 --init "$root/stage2/final_model.zip" --out "$root/stage3" \
    --no-progress-bar 2>&1 | tee "$root/stage3.log"
$py -m train.select_checkpoint "$root/stage3" --episodes 20 --last 2 | tee "$root/select3.log"
$py -m train.evaluate_ppo --model "$root/stage3/selected_model.zip" --episodes 100 \
    --ship "$root/stage3" --no-progress-bar | tee "$root/test.log"
echo "train_ppo.sh: from nothing to shipped in $(( $(date +%s) - started )) s"
