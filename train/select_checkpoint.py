"""Pick a run's model on *validation* seeds: ``python -m train.select_checkpoint RUN_DIR``.

The periodic validation during training uses only ``eval_episodes`` (10) seeds per cell,
so its "best" is noisy. This re-flies the last checkpoints, ``best_model.zip`` and
``final_model.zip`` of a run through :func:`train.validation.validate` on more
validation seeds (:data:`uav_nav_gym.seeding.VALIDATION`, default preset and reward) in
every validation cell (:data:`train.validation.VALIDATION_CELLS`: densities 0.1 and 0.2 x
commanded speeds 1, 2, 3 m/s), prints a table and copies the winner (highest pooled
success, then smallest mean absolute speed error, then the model trained longest) to
``RUN_DIR/selected_model.zip``. The test seeds (:data:`uav_nav_gym.seeding.DEVELOPMENT_TEST`,
:mod:`train.evaluate_ppo`) stay untouched until the winner is chosen, so the reported
test figure is not inflated by the selection. A model of the 3D world (its extractor's
``encoding`` is ``"3d"``) is flown on :data:`train.validation.VALIDATION_CELLS_3D` instead.
"""

from __future__ import annotations

import argparse
import json
import shutil
from collections.abc import Sequence
from pathlib import Path

import torch
from stable_baselines3 import PPO

from train.validation import validate, validation_cells, validation_seeds


def model_world(model: PPO) -> str:
    """``"3d"`` for a model of the 3D world (its extractor's encoding), else ``"2d"``."""
    extractor = model.policy_kwargs.get("features_extractor_kwargs") or {}
    return "3d" if extractor.get("encoding") == "3d" else "2d"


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
    seeds = validation_seeds(args.episodes)
    rows = []
    cells = ()
    for path in candidates(args.run_dir, args.last):
        model = PPO.load(path, device="cpu")
        cells = validation_cells(model_world(model))
        validation = validate(model, seeds, cells)
        result = validation.pooled
        rows.append(
            (path, model.num_timesteps, result.success_rate, result.speed_error, validation)
        )
        worst = validation.worst_cell
        low, high = result.success_interval.low, result.success_interval.high
        print(
            f"{path.name:<28} steps {model.num_timesteps:>9,}  "
            f"validation success {result.success_rate:.3f} [{low:.3f}, {high:.3f}]  speed "
            f"error {result.speed_error:.3f} m/s  worst cell {worst.name} "
            f"{validation.cells[worst].success_rate:.2f}  non-finite {result.non_finite_actions}",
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
        "validation_success_interval": [
            winner[4].pooled.success_interval.low,
            winner[4].pooled.success_interval.high,
        ],
        # Mean absolute speed error [m/s] (train.validation); models selected before it
        # recorded the mean relative error per step instead.
        "validation_speed_error_m_s": winner[3],
        "validation_cells": {
            cell.name: result.success_rate for cell, result in winner[4].cells.items()
        },
        "validation_seeds": f"{seeds[0]}..{seeds[-1]} in each of {len(cells)} cells",
        "candidates": {row[0].name: [row[2], row[3]] for row in rows},
    }
    (args.run_dir / "selection.json").write_text(json.dumps(record, indent=2) + "\n")
    print(f"selected {winner[0].name} -> {args.run_dir / 'selected_model.zip'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
