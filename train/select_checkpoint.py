"""Pick a run's model on *validation* seeds: ``python -m train.select_checkpoint RUN_DIR``.

The periodic evaluation during training uses only ``eval_episodes`` (10) seeds per cell,
so its "best" is noisy. This re-flies the last checkpoints, ``best_model.zip`` and
``final_model.zip`` of a run on more validation seeds (``EVAL_SEED_OFFSET + k``, default
preset and reward) in every validation cell (``train.evaluation.VALIDATION_CELLS``:
densities 0.1 and 0.2 x commanded speeds 1, 2, 3 m/s), prints a table and copies the
winner (highest pooled success, then smallest speed error) to
``RUN_DIR/selected_model.zip``. The test seeds
(``TEST_SEED_OFFSET + k``, :mod:`train.evaluate_ppo`) stay untouched until the winner is
chosen, so the reported test figure is not inflated by the selection.
"""

from __future__ import annotations

import argparse
import json
import shutil
from collections.abc import Sequence
from pathlib import Path

import torch
from stable_baselines3 import PPO

from train.evaluation import VALIDATION_CELLS, evaluate_cells, held_out_seeds, pooled
from train.hyperparameters import EVAL_SEED_OFFSET
from uav_nav_gym.config import preset


def candidates(run_dir: Path, last: int) -> list[Path]:
    """The last ``last`` checkpoints (by step count), then best and final models."""
    checkpoints = sorted(
        (run_dir / "checkpoints").glob("ppo_*_steps.zip"),
        key=lambda p: int(p.stem.split("_")[1]),
    )
    found = checkpoints[-last:] if last > 0 else []
    found += [p for p in (run_dir / "best_model.zip", run_dir / "final_model.zip") if p.is_file()]
    return found


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.select_checkpoint", description=__doc__)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument(
        "--episodes", type=int, default=20, help="validation seeds per cell (6 cells) each"
    )
    parser.add_argument("--last", type=int, default=4, help="how many latest checkpoints")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)  # small batched forwards; a second thread only contends
    config = preset("default")
    seeds = held_out_seeds(args.episodes, EVAL_SEED_OFFSET)
    rows = []
    for path in candidates(args.run_dir, args.last):
        model = PPO.load(path, device="cpu")
        cells = evaluate_cells(model, config, seeds)
        result = pooled(cells)
        rows.append(
            (path, model.num_timesteps, result.success_rate, result.mean_speed_error, cells)
        )
        worst = min(cells, key=lambda cell: cells[cell].success_rate)
        print(
            f"{path.name:<28} steps {model.num_timesteps:>9,}  "
            f"validation success {result.success_rate:.3f}  speed error "
            f"{result.mean_speed_error:.1%}  worst cell {worst[0]:g}/m2 @ {worst[1]:g} m/s "
            f"{cells[worst].success_rate:.2f}  non-finite {result.non_finite_actions}",
            flush=True,
        )
    if not rows:
        print(f"error: no models found in {args.run_dir}")
        return 2
    # Highest success; on a tie, the smaller speed error, then the model trained longest.
    winner = max(rows, key=lambda row: (row[2], -row[3], row[1]))
    shutil.copyfile(winner[0], args.run_dir / "selected_model.zip")
    record = {
        "selected": winner[0].name,
        "timesteps": winner[1],
        "validation_success_rate": winner[2],
        "validation_speed_error": winner[3],
        "validation_cells": {
            f"{density:g} trees/m2 @ {speed:g} m/s": result.success_rate
            for (density, speed), result in winner[4].items()
        },
        "validation_seeds": f"{seeds[0]}..{seeds[-1]} in each of {len(VALIDATION_CELLS)} cells",
        "candidates": {row[0].name: [row[2], row[3]] for row in rows},
    }
    (args.run_dir / "selection.json").write_text(json.dumps(record, indent=2) + "\n")
    print(f"selected {winner[0].name} -> {args.run_dir / 'selected_model.zip'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
