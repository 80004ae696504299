"""Every knob of a PPO training run, in one frozen dataclass, with named presets.

``python -m train.ppo --preset full`` trains the shipped model; ``--preset smoke`` is a
seconds-long run for tests. Any field can be overridden on the command line (see
``python -m train.ppo --help``); the values actually used are written next to the model.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

from train.caps import check_caps_weights
from uav_nav_gym.seeding import TRAINING

VecEnvKind = Literal["batched", "dummy", "subproc"]
VEC_ENV_KINDS: tuple[str, ...] = ("batched", "dummy", "subproc")
World = Literal["2d", "3d"]
WORLDS: tuple[str, ...] = ("2d", "3d")


@dataclass(frozen=True)
class PpoHyperparameters:
    """A PPO run on UAVForest-v0.

    Attributes:
        total_timesteps: env steps to train for (summed over the vectorised envs).
        seed: seeds torch, numpy and the training envs (env i gets ``seed + i``, all in
            :data:`uav_nav_gym.seeding.TRAINING`, so a training forest is never a
            validation or test forest).
        num_envs: envs stepped together; ``vec_env`` chooses how.
        vec_env: ``"batched"`` (all envs stepped in one compiled call,
            :class:`uav_nav_gym.vec_env.BatchedVecEnv`), ``"dummy"`` (SB3's in-process
            DummyVecEnv, one ``env.step`` after another) or ``"subproc"`` (one process per
            env). They give the same transitions; ``"batched"`` is the fastest by far on
            the 2-core reference machine (see ``benchmarks/bench_training.py``).
        torch_threads: torch intra-op threads while collecting rollouts (and evaluating).
            1: their forward passes are 64-row batches, which a second thread only slows
            down.
        env_threads: numba threads of the batched env's compiled step
            (:class:`uav_nav_gym.vec_env.BatchedVecEnv` ``threads``; same transitions).
        update_threads: torch intra-op threads during the PPO update
            (:class:`train.rollout.EncodedPPO`; the float rounding depends on it).
            ``env_threads`` and ``update_threads`` are 1 by default: 2 and 2 train about a
            fifth faster on an otherwise idle 2-core machine, but both libraries' OpenMP
            workers spin while they wait, so beside another CPU-bound process (a second
            training, the tests) a run becomes about ten times slower
            (``benchmarks/bench_training.py --contention``). The shipped model was trained
            with 2 and 2 (``scripts/train_ppo.sh``).
        n_steps: steps per env per rollout (rollout = ``n_steps * num_envs`` samples).
        batch_size: minibatch size for the gradient steps.
        n_epochs: passes over each rollout.
        learning_rate: Adam step size, linearly annealed to ``final_learning_rate_fraction``
            of itself over the run.
        final_learning_rate_fraction: see ``learning_rate``.
        gamma, gae_lambda, clip_range, ent_coef, vf_coef, max_grad_norm: the PPO usual.
        log_std_init: initial log standard deviation of the Gaussian actions. Below 0
            because full-scale random thrust/attitude noise (std 1) crashes the vehicle
            within a second, which starves learning of any forward flight.
        net_arch: hidden layers of the policy and value heads after the extractor.
        lidar_features, state_features: output widths of the extractor's two branches.
        density_start, density_end: curriculum over tree density [trees/m^2]: it rises
            linearly from ``density_start`` to ``density_end`` over the first
            ``curriculum_fraction`` of training, then stays. ``density_end`` 0.3 is the
            densest forest of the ``speed`` suite.
        curriculum_fraction: see ``density_start``.
        reward_collision: collision penalty of the training RewardConfig (the default env
            uses 10); the other reward weights are the env's defaults.
        reward_success: success bonus of the training RewardConfig (default 10).
        reward_speed: speed-tracking weight of the training RewardConfig (default 2,
            the env's default).
        reward_energy: energy weight of the training RewardConfig (default 0, the env's
            default; the shipped model's second stage uses 0.05 with ``reward_speed`` 3,
            ``scripts/train_ppo.sh``).
        reward_action_rate: action-rate weight of the training RewardConfig (default 0,
            the env's default; ``-w |a_t - a_(t-1)|^2``, :mod:`uav_nav_gym.rewards`).
        caps_temporal, caps_spatial: weights of the CAPS smoothness terms (Mysore et al.
            2021) added to the PPO loss (:class:`train.rollout.EncodedPPO`): the mean
            Euclidean distance between the policy's mean actions (before the clip, in the
            action space's [-1, 1] units) at consecutive steps of an episode, and at an
            observation and its perturbation. 0 (the default) turns a term off; with both 0
            the update is SB3's own, bit for bit. Not with the legacy pipeline.
        caps_sigma: standard deviation of the spatial term's Gaussian perturbation of the
            observation encoding (:class:`planners.ppo.features.ObservationEncoder`, whose
            entries mostly lie in [-1, 1]); in (0, 1], default 0.05.
        caps_spare_velocity: the spatial term leaves the three velocity entries of the
            encoding unperturbed too (default False: only the commanded speed is spared).
            A spatial term on the velocity bounds the mean's gain on it, and a pilot that
            sees a steady wind only through its drift needs that gain to lean into it.
        robust_training: train under the robust training distribution
            (:func:`uav_nav_gym.config.robust_training_config`: wind, lidar faults,
            actuation delay and model mismatch, each drawn in half the episodes) instead of
            the nominal world (default False, the v3 recipe).
        pilot_memory: the policy also reads its previous action and the velocity change
            since the previous observation (:mod:`planners.ppo.memory`; the training envs
            are wrapped in :class:`train.memory.MemoryVecEnv`, the pilot keeps the same
            memory in flight); default False (v3 and earlier read the observation alone).
        target_speed_low, target_speed_high: each training episode's commanded speed is
            drawn uniformly from this range [m/s] (``EnvConfig.target_speed``), so the
            policy learns to fly the speed it observes.
        eval_freq: env steps between held-out evaluations.
        eval_episodes: validation seeds per validation cell and validation (the first
            of :data:`uav_nav_gym.seeding.VALIDATION`, each flown in every cell of
            ``train.validation.VALIDATION_CELLS``).
        checkpoint_freq: env steps between checkpoints.
        world: ``"2d"`` trains on ``UAVForest-v0`` (the ``default`` preset, the 2D
            encoding, validated on :data:`train.validation.VALIDATION_CELLS`), ``"3d"`` on
            ``UAVForest3D-v0`` (the ``forest3d`` preset, the 3D encoding of
            :mod:`planners.ppo.features3d`, validated on
            :data:`train.validation.VALIDATION_CELLS_3D`); the densities are then the 3D
            forest's trunks per m^2.
    """

    total_timesteps: int = 3_000_000
    seed: int = 0
    num_envs: int = 64
    vec_env: VecEnvKind = "batched"
    torch_threads: int = 1
    env_threads: int = 1
    update_threads: int = 1
    n_steps: int = 64
    batch_size: int = 1024
    n_epochs: int = 3
    learning_rate: float = 3e-4
    final_learning_rate_fraction: float = 0.2
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    log_std_init: float = -1.0
    net_arch: tuple[int, ...] = (128, 128)
    lidar_features: int = 64
    state_features: int = 64
    density_start: float = 0.05
    density_end: float = 0.3
    curriculum_fraction: float = 0.4
    reward_collision: float = 10.0
    reward_success: float = 10.0
    reward_speed: float = 2.0
    reward_energy: float = 0.0
    reward_action_rate: float = 0.0
    caps_temporal: float = 0.0
    caps_spatial: float = 0.0
    caps_sigma: float = 0.05
    caps_spare_velocity: bool = False
    robust_training: bool = False
    pilot_memory: bool = False
    target_speed_low: float = 0.5
    target_speed_high: float = 4.0
    eval_freq: int = 250_000
    eval_episodes: int = 10
    checkpoint_freq: int = 500_000
    world: World = "2d"

    def __post_init__(self) -> None:
        positive_ints = (
            "total_timesteps", "num_envs", "torch_threads", "env_threads", "update_threads",
            "n_steps",
            "batch_size", "n_epochs", "eval_freq", "eval_episodes", "checkpoint_freq",
        )  # fmt: skip
        for name in positive_ints:
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name}={value!r} is invalid: expected an integer >= 1.")
        if self.world not in WORLDS:
            raise ValueError(f"world={self.world!r} is invalid: expected one of {WORLDS}.")
        if self.vec_env not in VEC_ENV_KINDS:
            raise ValueError(
                f"vec_env={self.vec_env!r} is invalid: expected one of {VEC_ENV_KINDS}."
            )
        if not TRAINING.covers(self.seed, self.num_envs):
            raise ValueError(
                f"seed={self.seed} is invalid: training seeds seed..seed+num_envs-1 must lie in "
                f"[{TRAINING.start}, {TRAINING.stop}) (uav_nav_gym.seeding.TRAINING) so they "
                "never overlap the held-out validation and test seeds."
            )
        if (self.n_steps * self.num_envs) % self.batch_size:
            raise ValueError(
                f"batch_size={self.batch_size} does not divide the rollout of "
                f"n_steps * num_envs = {self.n_steps * self.num_envs} samples; pick a divisor."
            )
        for name in ("learning_rate", "final_learning_rate_fraction", "gamma", "gae_lambda",
                     "clip_range", "curriculum_fraction"):  # fmt: skip
            value = getattr(self, name)
            if not (math.isfinite(value) and 0 < value <= 1):
                raise ValueError(f"{name}={value!r} is invalid: expected a value in (0, 1].")
        for name in ("density_start", "density_end"):
            value = getattr(self, name)
            if not 0 <= value <= 1:
                raise ValueError(f"{name}={value!r} is invalid: expected trees/m^2 in [0, 1].")
        if not (0 < self.target_speed_low <= self.target_speed_high <= 5):
            raise ValueError(
                f"target_speed_low={self.target_speed_low!r}, target_speed_high="
                f"{self.target_speed_high!r} are invalid: expected 0 < low <= high <= 5 m/s."
            )
        for name in ("reward_speed", "reward_energy", "reward_action_rate"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name}={value!r} is invalid: expected a weight >= 0.")
        check_caps_weights(self.caps_temporal, self.caps_spatial, self.caps_sigma)
        if not isinstance(self.caps_spare_velocity, bool):
            raise ValueError(
                f"caps_spare_velocity={self.caps_spare_velocity!r} is invalid: expected True "
                "or False."
            )
        for name in ("robust_training", "pilot_memory"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(
                    f"{name}={getattr(self, name)!r} is invalid: expected True or False."
                )
        if not self.net_arch or any(width < 1 for width in self.net_arch):
            raise ValueError(f"net_arch={self.net_arch!r} is invalid: expected widths >= 1.")

    def replace(self, **changes: object) -> PpoHyperparameters:
        """A validated copy with ``changes`` applied."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready field values."""
        return {
            k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()
        }


PRESETS: dict[str, PpoHyperparameters] = {
    # The shipped (v3) model's first stage: 3.0M steps in 12.2 minutes with its validations
    # on the idle 2-core machine, with env_threads=2 and update_threads=2
    # (scripts/train_ppo.sh; the second stage overrides the reward and the step budget).
    "full": PpoHyperparameters(),
    # A quick look at whether learning starts (a few minutes).
    "short": PpoHyperparameters(total_timesteps=500_000, eval_freq=100_000, eval_episodes=20),
    # The 3D world's model (planners/ppo/models/ppo_uavforest3d.zip): the full recipe on
    # UAVForest3D-v0, a trunk-density curriculum up to the forest3d preset's 0.11 and
    # commanded speeds to 3 m/s (its validation cells fly 1 and 2 m/s). 1M steps: what
    # fits in an hour on one shared core, where a 3D reset (its route check) costs
    # 0.2-0.3 s and short early episodes make resets most of a step's time.
    "forest3d": PpoHyperparameters(
        world="3d",
        total_timesteps=1_000_000,
        density_start=0.03,
        density_end=0.11,
        target_speed_high=3.0,
        checkpoint_freq=250_000,
    ),
    # Seconds: for tests and smoke checks; a tiny net and few envs.
    "smoke": PpoHyperparameters(
        total_timesteps=2_048,
        num_envs=4,
        n_steps=256,
        batch_size=256,
        n_epochs=2,
        net_arch=(32,),
        lidar_features=16,
        state_features=16,
        eval_freq=10**9,
        eval_episodes=2,
        checkpoint_freq=10**9,
    ),
}
PRESET_NAMES: tuple[str, ...] = tuple(PRESETS)


def preset(name: str) -> PpoHyperparameters:
    """The named preset (``full``, ``short``, ``forest3d`` or ``smoke``)."""
    if name not in PRESETS:
        raise ValueError(
            f"hyperparameter preset {name!r} is unknown: expected one of {PRESET_NAMES}."
        )
    return PRESETS[name]
