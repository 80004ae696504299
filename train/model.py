"""The PPO trained on UAVForest-v0: how a fresh model is built, and how a warm start is loaded.

- :func:`build_model`: a fresh PPO (:class:`train.rollout.EncodedPPO`, or SB3's own
  ``PPO`` for the pipeline before issue 13) with the actor-critic
  :class:`planners.ppo.features.LidarActorCriticPolicy` and the hyperparameters of a
  :class:`train.hyperparameters.PpoHyperparameters`;
- :func:`new_student`: the same model on one training env, the student that behaviour
  cloning fits (:mod:`train.cloning`);
- :func:`load_warm_start`: a saved model's policy parameters copied into a fresh model
  (``python -m train.ppo --init``).

Imported by :mod:`train.ppo` and the imitation modules; it imports neither.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.save_util import load_from_zip_file

from planners.ppo.features import GROUND_MARGIN, LidarActorCriticPolicy, LidarGoalExtractor
from train.buffers import EncodedRolloutBuffer
from train.envs import training_config
from train.hyperparameters import PpoHyperparameters
from train.rollout import EncodedPPO
from uav_nav_gym.config import EnvConfig
from uav_nav_gym.env import UAVForestEnv


def linear_schedule(initial: float, final_fraction: float) -> Callable[[float], float]:
    """SB3 schedule: ``initial`` at the start (progress 1) to ``initial * final_fraction``."""

    def schedule(progress_remaining: float) -> float:
        return initial * (final_fraction + (1.0 - final_fraction) * progress_remaining)

    return schedule


def policy_kwargs(hp: PpoHyperparameters, config: EnvConfig) -> dict[str, Any]:
    """The actor-critic's architecture (the extractor is shared by actor and critic); in
    the 3D world (``config.forest3d`` set) its encoding is ``"3d"``
    (:mod:`planners.ppo.features3d`); a 2D model's kwargs name no encoding, as before."""
    extractor: dict[str, Any] = {
        "channels": config.lidar.channels,
        "elevation_fov": config.lidar.elevation_fov,
        "ground_margin": GROUND_MARGIN,
        "lidar_features": hp.lidar_features,
        "state_features": hp.state_features,
    }
    if config.forest3d is not None:
        extractor["encoding"] = "3d"
    return {
        "features_extractor_class": LidarGoalExtractor,
        "features_extractor_kwargs": extractor,
        "net_arch": {"pi": list(hp.net_arch), "vf": list(hp.net_arch)},
        "log_std_init": hp.log_std_init,
        "activation_fn": torch.nn.Tanh,
    }


def algorithm(legacy: bool = False) -> type[PPO]:
    """The PPO class trained: :class:`train.rollout.EncodedPPO` (lean rollouts, same
    math), or with ``legacy`` SB3's own ``PPO`` (the pipeline before issue 13, kept
    runnable for ``benchmarks/bench_training.py``: ``--legacy-pipeline``)."""
    return PPO if legacy else EncodedPPO


def build_model(
    hp: PpoHyperparameters,
    env: Any,
    config: EnvConfig,
    tensorboard: str | None,
    legacy: bool = False,
) -> PPO:
    """A fresh PPO on ``env`` with the hyperparameters ``hp`` (CPU), CAPS weights included.

    ``legacy``: the pipeline before issue 13 (SB3's ``PPO`` and its default per-tensor
    Adam loop) instead of :class:`train.rollout.EncodedPPO` (lean rollouts, fused Adam);
    same hyperparameters, same math; it has no CAPS terms (a ``ValueError`` if ``hp`` asks
    for them)."""
    architecture = policy_kwargs(hp, config)
    extractor = architecture["features_extractor_kwargs"]
    if legacy and (hp.caps_temporal > 0 or hp.caps_spatial > 0):
        raise ValueError(
            f"caps_temporal={hp.caps_temporal}, caps_spatial={hp.caps_spatial}: the CAPS terms "
            "are part of EncodedPPO's update; drop --legacy-pipeline or set both to 0."
        )
    # The pipeline before issue 13 ran its update on hp.torch_threads like its collection.
    threads = {} if legacy else {"update_threads": hp.update_threads}
    if hp.caps_temporal > 0 or hp.caps_spatial > 0:  # else EncodedPPO's defaults: no terms
        threads |= {
            "caps_temporal": hp.caps_temporal,
            "caps_spatial": hp.caps_spatial,
            "caps_sigma": hp.caps_sigma,
            "caps_spare_velocity": hp.caps_spare_velocity,
        }
    return algorithm(legacy)(
        LidarActorCriticPolicy,
        env,
        rollout_buffer_class=EncodedRolloutBuffer,
        rollout_buffer_kwargs={
            "channels": extractor["channels"],
            "ground_margin": extractor["ground_margin"],
            "encoding": extractor.get("encoding", "2d"),
        },
        learning_rate=linear_schedule(hp.learning_rate, hp.final_learning_rate_fraction),
        n_steps=hp.n_steps,
        batch_size=hp.batch_size,
        n_epochs=hp.n_epochs,
        gamma=hp.gamma,
        gae_lambda=hp.gae_lambda,
        clip_range=hp.clip_range,
        ent_coef=hp.ent_coef,
        vf_coef=hp.vf_coef,
        max_grad_norm=hp.max_grad_norm,
        policy_kwargs=architecture,
        tensorboard_log=tensorboard,
        seed=hp.seed,
        device="cpu",
        verbose=0,
        **threads,
    )


def new_student(hp: PpoHyperparameters, base: EnvConfig | None = None) -> PPO:
    """The PPO of :func:`build_model` for ``hp`` on its training env (untrained);
    ``base`` as in :func:`train.envs.training_config` (None: the default preset)."""
    config = training_config(hp, base)
    with warnings.catch_warnings():
        # SB3 warns that one env's rollout is shorter than a minibatch: it never rolls out.
        warnings.filterwarnings("ignore", message="You have specified a mini-batch size")
        return build_model(hp, UAVForestEnv(config=config), config, None)


def load_warm_start(model: PPO, path: str | Path) -> None:
    """Copy the policy parameters (actor, critic, ``log_std``) of the model saved at
    ``path`` into ``model`` (bit for bit); the optimiser and the step count stay fresh.

    Raises:
        FileNotFoundError: no file at ``path``.
        ValueError: the file is not an SB3 model, or its observation space or network
            does not match ``model``'s (another hyperparameter preset or env).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"--init {path}: no such model file; clone one with `python -m train.imitation`."
        )
    try:
        data, params, _ = load_from_zip_file(path, device="cpu")
    except Exception as error:  # unpickling arbitrary bytes can raise almost anything
        raise ValueError(
            f"--init {path}: not a readable stable-baselines3 model ({type(error).__name__}: "
            f"{error})."
        ) from error
    if data is None or "policy" not in params:
        raise ValueError(f"--init {path}: the file holds no policy parameters.")
    space = data.get("observation_space")
    if space != model.observation_space:
        raise ValueError(
            f"--init {path}: its observation space {space} differs from this PPO's "
            f"{model.observation_space}; clone with the same env (lidar, target_speed)."
        )
    try:
        model.policy.load_state_dict(params["policy"], strict=True)
    except RuntimeError as error:
        raise ValueError(
            f"--init {path}: its network does not match this PPO's (clone with the same "
            f"--preset as the training run): {error}"
        ) from error
