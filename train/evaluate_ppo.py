"""The held-out test of a PPO model, optionally shipping it: ``python -m train.evaluate_ppo``.

``python -m train.evaluate_ppo --episodes 100`` flies the shipped model (or ``--model``),
loaded and checked against the vehicle as :class:`planners.ppo.policy.PpoPolicy` loads it
(:func:`planners.ppo.policy.load_model`), through the validation path of training
(:func:`train.validation.validate`: the same recorder, scores and statistics) on the
``default`` forests of the test seeds (:data:`uav_nav_gym.seeding.DEVELOPMENT_TEST`, never used in
training nor in picking the checkpoint), and prints a table: success with its Wilson 95%
interval, the other outcomes' rates, the mean absolute speed error and the flight's means
over the successful episodes. ``--ship RUN_DIR`` additionally copies the model to
``planners/ppo/models/ppo_uavforest.zip`` and writes ``planners/ppo/models/ppo_uavforest.json``
with the run's training command, steps, seed and wall time (from ``RUN_DIR/summary.json``)
and the test just measured. With ``--preset forest3d`` the test flies ``UAVForest3D-v0``'s
forests (the same test seeds) and ``--ship`` writes the 3D world's model,
``planners/ppo/models/ppo_uavforest3d.zip`` and its ``.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from evaluation.cells import Cell
from planners.ppo.policy import DEFAULT_MODEL, DEFAULT_MODEL_3D, load_model
from train.envs import training_config
from train.hyperparameters import PpoHyperparameters
from train.validation import validate
from uav_nav_gym.config import PRESET_NAMES, PRESET_NAMES_3D, EnvConfig
from uav_nav_gym.env import UAVForestEnv
from uav_nav_gym.seeding import DEVELOPMENT_TEST

LOGGER = logging.getLogger(__name__)
REPORTED: tuple[str, ...] = (
    "preset",
    "episodes",
    "seeds",
    "success_rate",
    "success_interval",
    "collision_rate",
    "out_of_bounds_rate",
    "timeout_rate",
    "non_finite_actions",
    "speed_error_m_s",
    "motion_time_s_mean",
    "speed_mean_m_s",
    "min_clearance_m_mean",
    "wall_time_s",
)


def evaluate_policy(
    model: Path,
    preset: str,
    episodes: int,
    seed_offset: int = DEVELOPMENT_TEST.start,
    progress: bool = True,
) -> dict[str, Any]:
    """The test figures of the model at ``model`` over ``episodes`` seeds from
    ``seed_offset`` of the ``preset`` forests at the preset's commanded speed."""
    cell = Cell(preset)
    env = UAVForestEnv(config=cell.config())
    spec = env.vehicle_spec
    env.close()
    network = load_model(model, spec)
    seeds = list(range(seed_offset, seed_offset + episodes))
    with tqdm(total=episodes, desc="test episodes", disable=not progress) as bar:
        validation = validate(network, seeds, cells=(cell,), on_episode=lambda _: bar.update())
    result = validation.cells[cell]
    figures = result.as_row()

    def rounded(value: float | None) -> float | None:
        return None if value is None else round(value, 3)

    return {
        "preset": preset,
        "episodes": episodes,
        "seeds": f"{seed_offset}..{seed_offset + episodes - 1}",
        "success_rate": figures["success_rate"],
        "success_interval": [round(bound, 4) for bound in figures["success_interval"]],
        "collision_rate": figures["collision_rate"],
        "out_of_bounds_rate": figures["out_of_bounds_rate"],
        "timeout_rate": figures["timeout_rate"],
        "non_finite_actions": figures["non_finite_actions"],
        "speed_error_m_s": rounded(figures["speed_error"]),
        # Flight quality over the successful episodes (time [s], speed [m/s], the least
        # centre-to-trunk-surface distance [m]).
        "motion_time_s_mean": rounded(result.mean_over_successes("motion_time")),
        "speed_mean_m_s": rounded(result.mean_over_successes("speed_mean")),
        "min_clearance_m_mean": rounded(result.mean_over_successes("min_clearance")),
        "failed_seeds": [e.seed for e in result.episodes if not e.success],
        "wall_time_s": round(validation.seconds, 1),
    }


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


def training_env_card(hyperparameters: dict[str, Any]) -> dict[str, Any]:
    """What the run trained on, generated from its own hyperparameters (the run's
    ``summary.json``) through the same :func:`train.envs.training_config` training uses:
    every reward term with the weight it had, the commanded speeds, the density
    curriculum and the robustness options drawn (None: the nominal world; otherwise the
    wind, lidar faults, actuation delay and model mismatch of
    :func:`uav_nav_gym.config.robust_training_config`). Nothing here is written by hand, so
    it cannot drift from the run."""
    known = {f.name for f in dataclasses.fields(PpoHyperparameters)}
    hp = PpoHyperparameters(**{k: v for k, v in hyperparameters.items() if k in known})
    config = training_config(hp)
    return {
        "env": "UAVForest3D-v0" if hp.world == "3d" else "UAVForest-v0",
        "preset": "forest3d" if hp.world == "3d" else "default",
        "reward": dataclasses.asdict(config.reward),
        "target_speed": list(config.target_speed_range),
        "density_curriculum": {
            "start": hp.density_start,
            "end": hp.density_end,
            "fraction_of_training": hp.curriculum_fraction,
        },
        "robustness": _robustness_card(config) if hp.robust_training else None,
    }


def training_loss_card(hyperparameters: dict[str, Any]) -> dict[str, Any]:
    """What the run's update minimised besides PPO's own loss, from its hyperparameters
    (fields a summary lacks read as their defaults, so an older run shows none): the CAPS
    smoothness terms on the policy mean (:mod:`train.caps`), or None when both weights
    were 0."""
    known = {f.name for f in dataclasses.fields(PpoHyperparameters)}
    hp = PpoHyperparameters(**{k: v for k, v in hyperparameters.items() if k in known})
    caps = None
    if hp.caps_temporal > 0 or hp.caps_spatial > 0:
        caps = {
            "temporal": hp.caps_temporal,
            "spatial": hp.caps_spatial,
            "sigma": hp.caps_sigma,
            "spare_velocity": hp.caps_spare_velocity,
        }
    return {"ppo": "clipped surrogate + value + entropy (stable-baselines3)", "caps": caps}


def _robustness_card(config: EnvConfig) -> dict[str, Any]:
    """The robustness options of ``config`` as JSON values (tuples as lists, as a card
    read back from its file has them)."""
    options = {
        "wind": dataclasses.asdict(config.wind),
        "sensor_faults": dataclasses.asdict(config.sensor_faults),
        "action_delay_s": config.action_delay,
        "action_delay_probability": config.action_delay_probability,
        "mismatch": dataclasses.asdict(config.mismatch),
    }
    return json.loads(json.dumps(options))


def ship(
    model: Path, run_dir: Path, evaluation: dict[str, Any], destination: Path | None = None
) -> Path:
    """Copy ``model`` to the shipped location ``destination`` (None: the 2D world's
    ``DEFAULT_MODEL``, read when called; or :data:`planners.ppo.policy.DEFAULT_MODEL_3D`)
    and write its card; returns the card's path."""
    destination = DEFAULT_MODEL if destination is None else destination
    summary = json.loads((run_dir / "summary.json").read_text())
    destination.parent.mkdir(parents=True, exist_ok=True)
    if model.resolve() != destination.resolve():
        shutil.copyfile(model, destination)
    selection_file = run_dir / "selection.json"
    selection = json.loads(selection_file.read_text()) if selection_file.is_file() else None
    card = {
        "model": destination.name,
        "source": str(model),
        "training_command": summary["command"],
        "timesteps_trained": summary["timesteps"],
        "selected_checkpoint_timesteps": selection["timesteps"] if selection else None,
        "seed": summary["hyperparameters"]["seed"],
        "wall_time_s": summary["wall_time_s"],
        "env_steps_per_s": summary["env_steps_per_s"],
        "hyperparameters": summary["hyperparameters"],
        "training_env": training_env_card(summary["hyperparameters"]),
        # The smoothness terms added to PPO's loss (CAPS), if any.
        "training_loss": training_loss_card(summary["hyperparameters"]),
        # Every run the model descends from (each --init's run), first stage first.
        "training_chain": training_chain(run_dir),
        # How the checkpoint was picked (python -m train.select_checkpoint), on seeds
        # disjoint from both the training and the test seeds.
        "validation": selection,
        "held_out_test": evaluation,
        "torch_version": torch.__version__,
    }
    path = destination.with_suffix(".json")
    path.write_text(json.dumps(card, indent=2) + "\n")
    return path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.evaluate_ppo", description=__doc__)
    parser.add_argument("--model", type=Path, default=DEFAULT_MODEL, help="model .zip")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--preset", choices=PRESET_NAMES + PRESET_NAMES_3D, default="default")
    parser.add_argument(
        "--seed-offset", type=int, default=DEVELOPMENT_TEST.start, help="first seed"
    )
    parser.add_argument("--ship", type=Path, metavar="RUN_DIR", help="ship the model of this run")
    parser.add_argument("--no-progress-bar", action="store_true")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    torch.set_num_threads(1)  # small batched forwards: a second thread only contends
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
        if args.preset not in ("default", "forest3d"):
            print(
                "error: --ship requires the evaluation on --preset default (the 2D model) "
                "or forest3d (the 3D model)",
                file=sys.stderr,
            )
            return 2
        destination = DEFAULT_MODEL_3D if args.preset == "forest3d" else DEFAULT_MODEL
        print(f"wrote {ship(args.model, args.ship, result, destination)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
