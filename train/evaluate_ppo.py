"""Evaluate a PPO model on held-out seeds through the real pilot interface, optionally ship it.

``python -m train.evaluate_ppo --episodes 100`` flies :class:`planners.ppo.policy.PpoPolicy` (the
shipped model unless ``--model``) with ``uav_nav_gym.rollout.run_episode`` on ``default``
forests of seeds ``TEST_SEED_OFFSET + k`` (never used in training nor in picking the best
checkpoint) and prints a table. ``--ship RUN_DIR`` additionally copies the model to
``planners/ppo/models/ppo_uavforest.zip`` and writes ``planners/ppo/models/ppo_uavforest.json``
with the run's training command, steps, seed and wall time (from ``RUN_DIR/summary.json``)
and the evaluation just measured.
"""

from __future__ import annotations

import argparse
import json
import logging
import shutil
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from planners.ppo.policy import DEFAULT_MODEL, PpoPolicy
from train.hyperparameters import TEST_SEED_OFFSET
from uav_nav_gym.config import PRESET_NAMES
from uav_nav_gym.env import UAVForestEnv
from uav_nav_gym.rollout import run_episode

LOGGER = logging.getLogger(__name__)
REPORTED: tuple[str, ...] = (
    "preset",
    "episodes",
    "seeds",
    "success_rate",
    "collision_rate",
    "out_of_bounds_rate",
    "timeout_rate",
    "non_finite_actions",
    "motion_time_s_mean",
    "speed_mean_m_s",
    "min_clearance_m_mean",
    "wall_time_s",
)


class _FiniteCheck:
    """Wraps a pilot; counts non-finite actions (replaced by hover so the episode goes on)."""

    def __init__(self, policy: PpoPolicy) -> None:
        self.policy = policy
        self.name = policy.name
        self.non_finite = 0

    def reset(self, seed: int | None = None) -> None:
        self.policy.reset(seed)

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        action = self.policy.act(obs)
        if not np.all(np.isfinite(action)):
            self.non_finite += 1
            return np.zeros(4, dtype=np.float32)
        return action


def evaluate_policy(
    model: Path, preset: str, episodes: int, seed_offset: int, progress: bool = True
) -> dict[str, Any]:
    """Success, collision, out-of-bounds and timeout rates over ``episodes`` seeds."""
    env = UAVForestEnv(preset=preset)
    pilot = _FiniteCheck(PpoPolicy(env.vehicle_spec, model=model))
    rows = []
    started = time.perf_counter()
    for k in tqdm(range(episodes), desc="held-out episodes", disable=not progress):
        seed = seed_offset + k
        metrics = run_episode(env, pilot, seed).metrics
        rows.append(
            {
                "seed": seed,
                "success": bool(metrics.success),
                "collision": bool(metrics.collision),
                "out_of_bounds": bool(metrics.out_of_bounds),
                "timeout": bool(metrics.timeout),
                "motion_time": float(metrics.motion_time),
                "speed_mean": float(metrics.speed_mean),
                "min_clearance": float(metrics.min_clearance),
            }
        )
    wall = time.perf_counter() - started

    def rate(key: str) -> float:
        return float(np.mean([r[key] for r in rows]))

    return {
        "preset": preset,
        "episodes": episodes,
        "seeds": f"{seed_offset}..{seed_offset + episodes - 1}",
        "success_rate": rate("success"),
        "collision_rate": rate("collision"),
        "out_of_bounds_rate": rate("out_of_bounds"),
        "timeout_rate": rate("timeout"),
        "non_finite_actions": pilot.non_finite,
        # Flight quality over the successful episodes (time [s], speed [m/s], the least
        # centre-to-trunk-surface distance [m]).
        "motion_time_s_mean": _mean_over_successes(rows, "motion_time"),
        "speed_mean_m_s": _mean_over_successes(rows, "speed_mean"),
        "min_clearance_m_mean": _mean_over_successes(rows, "min_clearance"),
        "failed_seeds": [r["seed"] for r in rows if not r["success"]],
        "wall_time_s": round(wall, 1),
    }


def _mean_over_successes(rows: list[dict[str, Any]], key: str) -> float | None:
    values = [r[key] for r in rows if r["success"]]
    return round(float(np.mean(values)), 3) if values else None


def training_chain(run_dir: Path) -> list[dict[str, Any]]:
    """The runs behind ``run_dir``, oldest first: each run's ``--init`` model's directory
    holds the summary of the run it came from (as far as those summaries exist)."""
    chain: list[dict[str, Any]] = []
    current: Path | None = run_dir
    while current is not None and (current / "summary.json").is_file() and len(chain) < 20:
        summary = json.loads((current / "summary.json").read_text())
        chain.append(
            {
                key: summary.get(key)
                for key in ("command", "timesteps", "wall_time_s", "env_steps_per_s", "pipeline")
            }
        )
        parent = summary.get("initialised_from")
        current = Path(parent).parent if parent else None
    return chain[::-1]


def ship(model: Path, run_dir: Path, evaluation: dict[str, Any]) -> Path:
    """Copy ``model`` to the shipped location and write its card; returns the card's path."""
    summary = json.loads((run_dir / "summary.json").read_text())
    DEFAULT_MODEL.parent.mkdir(parents=True, exist_ok=True)
    if model.resolve() != DEFAULT_MODEL.resolve():
        shutil.copyfile(model, DEFAULT_MODEL)
    selection_file = run_dir / "selection.json"
    selection = json.loads(selection_file.read_text()) if selection_file.is_file() else None
    card = {
        "model": DEFAULT_MODEL.name,
        "source": str(model),
        "training_command": summary["command"],
        "timesteps_trained": summary["timesteps"],
        "selected_checkpoint_timesteps": selection["timesteps"] if selection else None,
        "seed": summary["hyperparameters"]["seed"],
        "wall_time_s": summary["wall_time_s"],
        "env_steps_per_s": summary["env_steps_per_s"],
        "hyperparameters": summary["hyperparameters"],
        "training_env": (
            "UAVForest-v0 default preset with RewardConfig(collision=reward_collision, "
            "success=reward_success, speed=reward_speed) (10, 10 and 2 = the defaults), "
            "commanded speeds drawn uniformly from target_speed_low..target_speed_high per "
            "episode, and a tree-density curriculum from density_start to density_end over "
            "the first curriculum_fraction of training"
        ),
        # Every run the model descends from (each --init's run), first stage first.
        "training_chain": training_chain(run_dir),
        # How the checkpoint was picked (python -m train.select_checkpoint), on seeds
        # disjoint from both the training and the test seeds.
        "validation": selection,
        "held_out_test": evaluation,
        "torch_version": torch.__version__,
    }
    path = DEFAULT_MODEL.with_suffix(".json")
    path.write_text(json.dumps(card, indent=2) + "\n")
    return path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.evaluate_ppo", description=__doc__)
    parser.add_argument("--model", type=Path, default=DEFAULT_MODEL, help="model .zip")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--preset", choices=PRESET_NAMES, default="default")
    parser.add_argument("--seed-offset", type=int, default=TEST_SEED_OFFSET)
    parser.add_argument("--ship", type=Path, metavar="RUN_DIR", help="ship the model of this run")
    parser.add_argument("--no-progress-bar", action="store_true")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    torch.set_num_threads(1)  # batch-1 inference: more threads only add overhead
    try:
        result = evaluate_policy(
            args.model, args.preset, args.episodes, args.seed_offset, not args.no_progress_bar
        )
    except (ValueError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"{'model':<40} {args.model}")
    for key in REPORTED:
        print(f"{key:<40} {result[key]}")
    if args.ship is not None:
        if args.preset != "default":
            print("error: --ship requires the evaluation on --preset default", file=sys.stderr)
            return 2
        print(f"wrote {ship(args.model, args.ship, result)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
