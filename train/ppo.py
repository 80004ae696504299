"""Train the PPO pilot on UAVForest-v0: ``python -m train.ppo [--preset full] [...]``; on
the 3D world ``UAVForest3D-v0``: ``python -m train.ppo --preset forest3d`` (or ``--world 3d``).

Outputs in ``--out`` (default ``runs/ppo``): TensorBoard logs (``tb/``), checkpoints
(``checkpoints/``), ``best_model.zip`` (best validation success rate so far),
``final_model.zip``, ``evaluations.jsonl`` and ``summary.json`` (the command, the
hyperparameters, steps, wall time, throughput, best validation success).

What is trained: the stable-baselines3 PPO of :func:`train.model.build_model`, with
:class:`planners.ppo.features.LidarGoalExtractor` on the env's raw ``Dict`` observation
(policy class
:class:`planners.ppo.features.LidarActorCriticPolicy`; during training the rollout buffer
:class:`train.buffers.EncodedRolloutBuffer` keeps each sample's parameter-free encoding
instead of its point cloud), stepping ``num_envs`` envs in one compiled call
(:class:`uav_nav_gym.vec_env.BatchedVecEnv`) and collecting rollouts on the encodings
(:class:`train.rollout.EncodedPPO`: each observation encoded once, infos only at episode
ends; ``--legacy-pipeline`` runs SB3's own loop, same math), with the training reward of
:func:`train.envs.training_config` and a tree-density curriculum; the periodic validations
(:mod:`train.validation`) fly the *default* env (``preset="default"``, default reward) on
the validation seeds (:data:`uav_nav_gym.seeding.VALIDATION`). With ``world="3d"``
(``--world 3d``, the ``forest3d`` preset) all of it runs in the 3D world: the
``forest3d`` env preset batched by ``BatchedVecEnv``'s 3D step, the extractor's 3D
encoding (:mod:`planners.ppo.features3d`), the curriculum on the 3D forest's trunk
density and the validation on :data:`train.validation.VALIDATION_CELLS_3D` (the same
validation seeds).

Examples::

    python -m train.ppo --preset full --out runs/ppo_full
    python -m train.ppo --preset short --timesteps 200000 --num-envs 16
    python -m train.ppo --preset full --resume runs/ppo_full/checkpoints/ppo_2000000_steps.zip
"""

from __future__ import annotations

import argparse
import json
import logging
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.utils import set_random_seed

from train.callbacks import DensityCurriculumCallback, HeldOutEvalCallback
from train.envs import make_training_vec_env, training_config, world_base_config
from train.hyperparameters import (
    PRESET_NAMES,
    VEC_ENV_KINDS,
    WORLDS,
    PpoHyperparameters,
    preset,
)
from train.model import algorithm, build_model, load_warm_start
from train.rollout import EncodedPPO
from train.validation import validation_cells, validation_seeds
from uav_nav_gym.config import EnvConfig

LOGGER = logging.getLogger(__name__)


def train(
    hp: PpoHyperparameters,
    out_dir: Path,
    resume: Path | None = None,
    progress_bar: bool = True,
    base_config: EnvConfig | None = None,
    tensorboard: bool = True,
    command: str | None = None,
    legacy: bool = False,
    init: Path | None = None,
) -> tuple[PPO, dict[str, Any]]:
    """Train (or resume) a run; returns the trained model (still in memory, its envs
    closed) and the summary also written to ``out_dir/summary.json``.

    Args:
        base_config: the env trained on before the training reward and the curriculum are
            applied (default preset); held-out evaluation flies it with the default reward.
        resume: a checkpoint ``.zip``; training continues up to ``hp.total_timesteps``
            total steps, counting the checkpoint's.
        legacy: train with the pipeline before issue 13 (see :func:`train.model.build_model`).
        init: a model ``.zip`` of the same preset (``python -m train.imitation``) whose
            policy parameters the fresh PPO starts from (a warm start; not with ``resume``).
    """
    if resume is not None and init is not None:
        raise ValueError("--init and --resume are exclusive: a resumed run has its parameters.")
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(hp.torch_threads)
    set_random_seed(hp.seed)
    base = base_config if base_config is not None else world_base_config(hp)
    if (base.forest3d is not None) != (hp.world == "3d"):
        raise ValueError(
            f"world={hp.world!r} but the base config flies the "
            f"{'3D' if base.forest3d is not None else '2D'} world: pass --world to match it."
        )
    config = training_config(hp, base)
    vec_env = make_training_vec_env(hp, config)
    tb_dir = str(out_dir / "tb") if tensorboard else None
    if resume is not None:
        if not resume.is_file():
            raise FileNotFoundError(f"--resume {resume}: no such checkpoint file.")
        model = algorithm(legacy).load(resume, env=vec_env, device="cpu", tensorboard_log=tb_dir)
        LOGGER.info("resumed from %s at %d steps", resume, model.num_timesteps)
        if isinstance(model, EncodedPPO):  # this run's settings, not the checkpoint's
            model.update_threads = hp.update_threads
            model.caps_temporal, model.caps_spatial = hp.caps_temporal, hp.caps_spatial
            model.caps_sigma = hp.caps_sigma
            model.caps_spare_velocity = hp.caps_spare_velocity
    else:
        model = build_model(hp, vec_env, config, tb_dir, legacy)
        if init is not None:
            load_warm_start(model, init)
    already = model.num_timesteps
    remaining = max(0, hp.total_timesteps - already)

    callbacks: list[BaseCallback] = [DensityCurriculumCallback(hp)]
    evaluator = HeldOutEvalCallback(
        base,
        validation_seeds(hp.eval_episodes),
        hp.eval_freq,
        out_dir,
        cells=validation_cells(hp.world),
    )
    callbacks.append(evaluator)
    callbacks.append(
        CheckpointCallback(
            save_freq=max(1, hp.checkpoint_freq // hp.num_envs),
            save_path=str(out_dir / "checkpoints"),
            name_prefix="ppo",
        )
    )
    started = time.perf_counter()
    model.learn(
        total_timesteps=remaining,
        callback=callbacks,
        progress_bar=progress_bar,
        reset_num_timesteps=resume is None,
        tb_log_name="ppo",
    )
    wall = time.perf_counter() - started
    trained = model.num_timesteps - already
    model.save(out_dir / "final_model.zip")
    vec_env.close()
    summary = {
        "command": command,
        "hyperparameters": hp.as_dict(),
        "resumed_from": str(resume) if resume else None,
        "initialised_from": str(init) if init else None,
        "timesteps": int(model.num_timesteps),
        "timesteps_this_run": int(trained),
        "wall_time_s": round(wall, 1),
        "env_steps_per_s": round(trained / wall, 1) if wall > 0 else None,
        "best_held_out_success_rate": evaluator.best_success
        if evaluator.best_success >= 0
        else None,
        "held_out_episodes": hp.eval_episodes,
        "pipeline": "legacy" if legacy else "encoded",
        "torch_version": torch.__version__,
    }
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return model, summary


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m train.ppo",
        description="Train the PPO pilot on UAVForest-v0 (see train/hyperparameters.py).",
    )
    parser.add_argument(
        "--preset", choices=PRESET_NAMES, default="full", help="hyperparameter preset"
    )
    parser.add_argument("--timesteps", type=int, help="total env steps (overrides the preset)")
    parser.add_argument("--seed", type=int, help="training seed (envs get seed + i)")
    parser.add_argument("--num-envs", type=int, help="number of vectorised envs")
    parser.add_argument(
        "--vec-env", choices=VEC_ENV_KINDS, help="batched (default), dummy or subproc"
    )
    parser.add_argument("--eval-freq", type=int, help="env steps between held-out evaluations")
    parser.add_argument("--eval-episodes", type=int, help="held-out episodes per evaluation")
    parser.add_argument(
        "--torch-threads", type=int, help="torch threads while collecting rollouts (default 1)"
    )
    parser.add_argument(
        "--env-threads",
        type=int,
        help="numba threads stepping the batched envs (default 1; 2 only on an idle machine)",
    )
    parser.add_argument(
        "--update-threads",
        type=int,
        help="torch threads in the PPO update (default 1; 2 only on an idle machine)",
    )
    parser.add_argument(
        "--world",
        choices=WORLDS,
        help="2d: UAVForest-v0 (default); 3d: UAVForest3D-v0 (the forest3d preset sets it)",
    )
    parser.add_argument("--out", type=Path, default=Path("runs/ppo"), help="output directory")
    parser.add_argument("--resume", type=Path, help="checkpoint .zip to continue from")
    parser.add_argument(
        "--reward-energy", type=float, help="energy weight of the training reward (default 0)"
    )
    parser.add_argument(
        "--reward-speed", type=float, help="speed weight of the training reward (default 2)"
    )
    parser.add_argument(
        "--reward-action-rate",
        type=float,
        help="action-rate weight of the training reward (default 0)",
    )
    parser.add_argument(
        "--caps-temporal",
        type=float,
        help="CAPS temporal smoothness weight on the policy mean, in the PPO loss (default 0)",
    )
    parser.add_argument(
        "--caps-spatial",
        type=float,
        help="CAPS spatial smoothness weight on the policy mean, in the PPO loss (default 0)",
    )
    parser.add_argument(
        "--caps-sigma",
        type=float,
        help="CAPS spatial noise std on the observation encoding (default 0.05)",
    )
    parser.add_argument(
        "--caps-spare-velocity",
        action="store_true",
        help="the CAPS spatial noise leaves the velocity inputs alone (default: perturbed)",
    )
    parser.add_argument(
        "--robust-training",
        action="store_true",
        help="train under the robust training distribution (wind, faults, delay, mismatch)",
    )
    parser.add_argument(
        "--pilot-memory",
        action="store_true",
        help="the policy also reads its previous action and the last velocity change",
    )
    parser.add_argument("--learning-rate", type=float, help="initial Adam step size")
    parser.add_argument("--init", type=Path, help="cloned model .zip to warm-start from")
    parser.add_argument("--no-progress-bar", action="store_true", help="hide the progress bar")
    parser.add_argument(
        "--legacy-pipeline",
        action="store_true",
        help="SB3's own rollout loop and Adam (slower, same math; for comparisons)",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    overrides = {
        "total_timesteps": args.timesteps,
        "seed": args.seed,
        "num_envs": args.num_envs,
        "vec_env": args.vec_env,
        "eval_freq": args.eval_freq,
        "eval_episodes": args.eval_episodes,
        "torch_threads": args.torch_threads,
        "env_threads": args.env_threads,
        "update_threads": args.update_threads,
        "reward_energy": args.reward_energy,
        "reward_speed": args.reward_speed,
        "reward_action_rate": args.reward_action_rate,
        "caps_temporal": args.caps_temporal,
        "caps_spatial": args.caps_spatial,
        "caps_sigma": args.caps_sigma,
        "caps_spare_velocity": True if args.caps_spare_velocity else None,
        "robust_training": True if args.robust_training else None,
        "pilot_memory": True if args.pilot_memory else None,
        "learning_rate": args.learning_rate,
        "world": args.world,
    }
    try:
        hp = preset(args.preset).replace(**{k: v for k, v in overrides.items() if v is not None})
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.legacy_pipeline and (hp.caps_temporal > 0 or hp.caps_spatial > 0):
        print(
            "error: --caps-temporal/--caps-spatial are part of EncodedPPO's update; drop "
            "--legacy-pipeline (SB3's own PPO has no CAPS terms).",
            file=sys.stderr,
        )
        return 2
    command = "python -m train.ppo " + shlex.join(sys.argv[1:] if argv is None else list(argv))
    _, summary = train(
        hp,
        args.out,
        resume=args.resume,
        progress_bar=not args.no_progress_bar,
        command=command,
        legacy=args.legacy_pipeline,
        init=args.init,
    )
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
