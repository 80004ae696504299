"""Behaviour cloning (and DAgger) of a demonstrator onto the PPO's actor-critic.

``python -m train.imitation --demos runs/demos --out runs/bc [--dagger-rounds K]`` fits the
SB3 PPO that :func:`train.ppo.build_model` builds (same hyperparameter preset, so same
architecture, as the PPO it will warm-start) to the demonstrations of
:mod:`train.demonstrations`, and saves ``bc_model.zip``, loadable by ``PPO.load``, by
:class:`planners.ppo.policy.PpoPolicy` and by ``python -m train.ppo --init``.

**What is fitted.** The policy :class:`planners.ppo.features.LidarActorCriticPolicy` takes
an already encoded tensor as its observation, so the cloning trains on the stored
encodings directly (no point clouds are kept or re-encoded).

- *Actor* (the shared extractor, the policy MLP and the action head): mean squared error
  of the Gaussian's mean against the demonstrator's action. Not the Gaussian negative
  log-likelihood: the teacher is deterministic, so the likelihood would drive
  ``log_std`` down to the fit's residual and scale the mean's gradient by ``1 / std^2``,
  coupling the two; MSE fits the mean alone (the NLL's optimum for the mean at any fixed
  std) and leaves the exploration noise as a separate, explicit choice (below).
- *Critic* (the value MLP and head, on the actor's extractor, frozen): mean squared error
  against the discounted returns (``gamma`` of the preset) of the training reward, so PPO's
  first advantages are not those of a random critic. The extractor is frozen for this
  stage so that the critic cannot change what the actor learned (in PPO both then train).
- *log_std*: per action dimension, the log of the actor's root-mean-square residual on
  the validation split, clipped to ``[min_log_std, hp.log_std_init]``: fine-tuning then
  explores about as far as the clone already errs, never more than a PPO from scratch
  starts with (a full-scale std on a clone that flies would throw away most of its
  successes in the first rollouts). ``--log-std X`` sets it by hand.

- *Mirror* (on by default, ``--no-mirror``): every sample is also added mirrored about
  the x-z plane (:func:`mirror`): the task is symmetric, so that doubles the data for no
  flight (the demonstrator's few-ms-per-step decisions are the pipeline's cost).

Both stages hold out a validation split *by episode* (neighbouring steps are nearly
identical, so a split by step would validate on the training set), stop early when the
validation loss has not improved for ``patience`` epochs, and keep the best epoch.

**DAgger** (``--dagger-rounds K``): after the cloning, each round flies the current student
(deterministic actions) on fresh training forests (seeds ``DAGGER_SEED_OFFSET + 10,000 *
round + k``, below the held-out seeds) while the demonstrator acts on the same
observations alongside and labels every visited state; the labelled states join the
data set and the student is re-fitted (from its current parameters). Every student state
is kept, failures included: the states it crashes from are the ones it must learn. The
demonstrator's labels off its own path are approximate: the MPC's warm start (the
previous plan's commanded acceleration as its state, the shifted previous solution as the
initial guess) assumes its own commands were flown, while the student's were.

**Validation.** After the cloning and each DAgger round the student flies validation
seeds ``EVAL_SEED_OFFSET + k`` of the ``default`` preset at commanded speeds 1, 2, 3 m/s
and densities 0.1 and 0.2 trees/m^2 (:class:`evaluation.cells.Cell` configs, as the
``speed`` suite), as :class:`planners.ppo.policy.PpoPolicy` through
:func:`uav_nav_gym.rollout.run_episode`; success (95% Clopper-Pearson interval) and mean
flown speed of the successful episodes come from :mod:`uav_nav_gym.metrics`. These seeds
are the PPO's validation seeds too (its checkpoint selection), never the test seeds.
"""

from __future__ import annotations

import argparse
import json
import logging
import shlex
import sys
import time
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy import stats
from stable_baselines3 import PPO
from torch import nn

from train.demonstrations import (
    DEMONSTRATORS,
    DemoSettings,
    collect,
    discounted_returns,
    load_shards,
    parallel_map,
)
from train.hyperparameters import EVAL_SEED_OFFSET, PRESET_NAMES, PpoHyperparameters, preset
from uav_nav_gym.config import EnvConfig

LOGGER = logging.getLogger(__name__)

DAGGER_SEED_OFFSET = 700_000
"""First DAgger seed; round r flies ``DAGGER_SEED_OFFSET + 10,000 * r + k``."""
DAGGER_ROUND_STRIDE = 10_000
EVAL_SPEEDS: tuple[float, ...] = (1.0, 2.0, 3.0)
EVAL_DENSITIES: tuple[float, ...] = (0.1, 0.2)


@dataclass(frozen=True)
class CloningSettings:
    """How the student is fitted (module docstring).

    Attributes:
        max_epochs: passes over the training split, at most, per fit.
        batch_size: samples per Adam step.
        learning_rate: Adam's step size.
        patience: epochs without a better validation loss before stopping.
        validation_fraction: share of the episodes held out for early stopping.
        log_std: the Gaussian's log std for fine-tuning, every dimension; None = from the
            validation residuals, clipped to ``[min_log_std, hp.log_std_init]``.
        min_log_std: the least log std the residual rule may give.
        include_failures: keep the demonstrator's failed episodes (default: dropped;
            DAgger's student episodes are always kept).
        mirror: add every sample's mirror image y -> -y (:func:`mirror`): twice the data
            for no flight, and a student that dodges left as well as right.
        seed: torch's seed (initialisation, shuffling) and the split's.
    """

    max_epochs: int = 200
    batch_size: int = 256
    learning_rate: float = 1e-3
    patience: int = 10
    validation_fraction: float = 0.15
    log_std: float | None = None
    min_log_std: float = -3.0
    include_failures: bool = False
    mirror: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("max_epochs", "batch_size", "patience"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name}={value!r} is invalid: expected an integer >= 1.")
        if not (0 < self.learning_rate <= 1):
            raise ValueError(
                f"learning_rate={self.learning_rate!r} is invalid: expected a value in (0, 1]."
            )
        if not (0 < self.validation_fraction < 1):
            raise ValueError(
                f"validation_fraction={self.validation_fraction!r} is invalid: expected a "
                "share in (0, 1)."
            )
        for name in ("log_std", "min_log_std"):
            value = getattr(self, name)
            if value is not None and not (-10 <= value <= 2):
                raise ValueError(
                    f"{name}={value!r} is invalid: expected a log standard deviation in "
                    "[-10, 2] (std 4.5e-5 to 7.4)."
                )


@dataclass(frozen=True)
class Dataset:
    """Labelled states.

    Attributes:
        observations: (N, D) float32 encodings (the policy's input).
        actions: (N, 4) float32 labels in [-1, 1].
        returns: (N,) float32 discounted returns of the training reward from each state.
        episodes: (N,) int64 index of each sample's episode (for the split).
    """

    observations: np.ndarray
    actions: np.ndarray
    returns: np.ndarray
    episodes: np.ndarray

    def __len__(self) -> int:
        return len(self.actions)


def build_dataset(
    episodes: Sequence[dict[str, Any]], gamma: float, include_failures: bool = False
) -> Dataset:
    """Concatenate episodes (shards' arrays) into one data set.

    The demonstrator's own failed episodes are dropped unless ``include_failures``; the
    student's (DAgger) episodes are always kept.
    """
    kept = [
        e
        for e in episodes
        if include_failures or bool(e["success"]) or str(e["flown_by"]) == "student"
    ]
    kept = [e for e in kept if len(e["actions"])]
    if not kept:
        raise ValueError(
            f"no usable episodes among {len(episodes)}: every demonstration failed; collect "
            "more, or pass --include-failures."
        )
    return Dataset(
        observations=np.concatenate([e["observations"] for e in kept]).astype(np.float32),
        actions=np.clip(np.concatenate([e["actions"] for e in kept]), -1, 1).astype(np.float32),
        returns=np.concatenate([discounted_returns(e["rewards"], gamma) for e in kept]),
        episodes=np.concatenate(
            [np.full(len(e["actions"]), i, dtype=np.int64) for i, e in enumerate(kept)]
        ),
    )


# Encoding inputs (after the azimuth profile) that change sign under the mirror y -> -y:
# the goal direction's and the velocity's y (yaw frame), world up's body y component, the
# position's y in the flight volume (centred on y = 0) and the heading's sine; see
# planners.ppo.features (state row 1, 5, 8, 11, 14).
_MIRRORED_STATE = (1, 5, 8, 11, 14)
_MIRRORED_ACTIONS = (1, 3)  # roll and yaw rate


def mirror(
    observations: np.ndarray, actions: np.ndarray, azimuth_bins: int
) -> tuple[np.ndarray, np.ndarray]:
    """The same samples in the forest mirrored about the x-z plane (y -> -y).

    The task is symmetric under that mirror (the forest generator, the flight volume, the
    dynamics and the reward are), so a demonstration mirrored is a demonstration: the
    azimuth profile runs the other way round (bin ``k`` -> ``-k mod bins``; bin 0 looks
    straight ahead), the y-like state inputs change sign and so do the roll and yaw-rate
    commands. ``tests/test_imitation.py`` checks it against a flight in a mirrored forest.

    Args:
        observations: (N, D) encodings (``azimuth_bins`` profile, then the state).
        actions: (N, 4) normalised actions.
    """
    profile = observations[:, :azimuth_bins]
    flipped = observations.copy()
    flipped[:, :azimuth_bins] = profile[:, (-np.arange(azimuth_bins)) % azimuth_bins]
    for column in _MIRRORED_STATE:
        flipped[:, azimuth_bins + column] *= -1
    mirrored_actions = actions.copy()
    mirrored_actions[:, list(_MIRRORED_ACTIONS)] *= -1
    return flipped, mirrored_actions


def with_mirror(dataset: Dataset, azimuth_bins: int) -> Dataset:
    """``dataset`` plus its mirror image (:func:`mirror`); a mirrored sample stays in its
    episode, so the split by episode keeps both sides of an episode together."""
    observations, actions = mirror(dataset.observations, dataset.actions, azimuth_bins)
    return Dataset(
        observations=np.concatenate([dataset.observations, observations]),
        actions=np.concatenate([dataset.actions, actions]),
        returns=np.concatenate([dataset.returns, dataset.returns]),
        episodes=np.concatenate([dataset.episodes, dataset.episodes]),
    )


def split_by_episode(dataset: Dataset, fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(train, validation) sample indices; whole episodes go to one side (at least one each
    when there are two or more episodes)."""
    ids = np.unique(dataset.episodes)
    rng = np.random.default_rng(seed)
    shuffled = rng.permutation(ids)
    held = max(1, round(fraction * len(ids))) if len(ids) > 1 else 0
    validation = np.isin(dataset.episodes, shuffled[:held])
    if held == 0:
        # One episode: validate on every fifth step (the split cannot be by episode).
        validation = np.arange(len(dataset)) % 5 == 4
    return np.flatnonzero(~validation), np.flatnonzero(validation)


def new_student(hp: PpoHyperparameters, base: EnvConfig | None = None) -> PPO:
    """The PPO of ``train.ppo.build_model`` for ``hp`` on its training env (untrained);
    ``base`` as in :func:`train.envs.training_config` (None: the default preset)."""
    from train.envs import training_config
    from train.ppo import build_model
    from uav_nav_gym.env import UAVForestEnv

    config = training_config(hp, base)
    with warnings.catch_warnings():
        # SB3 warns that one env's rollout is shorter than a minibatch: it never rolls out.
        warnings.filterwarnings("ignore", message="You have specified a mini-batch size")
        return build_model(hp, UAVForestEnv(config=config), config, None)


def action_mean(policy: Any, observations: torch.Tensor) -> torch.Tensor:
    """(B, 4) the Gaussian's mean for encoded observations (B, D)."""
    features = policy.extract_features(observations)
    return policy.action_net(policy.mlp_extractor.forward_actor(features))


def state_value(policy: Any, observations: torch.Tensor) -> torch.Tensor:
    """(B, 1) the critic's value for encoded observations (B, D)."""
    features = policy.extract_features(observations)
    return policy.value_net(policy.mlp_extractor.forward_critic(features))


def _fit(
    groups: list[dict[str, Any]],
    loss_of: Any,
    inputs: torch.Tensor,
    targets: torch.Tensor,
    train_idx: np.ndarray,
    val_idx: np.ndarray,
    settings: CloningSettings,
    generator: torch.Generator,
) -> dict[str, Any]:
    """Adam on ``loss_of(inputs[batch], targets[batch])`` (a mean over the batch) with early
    stopping on the validation loss; the best epoch's parameters are restored.

    ``groups``: Adam parameter groups (``{"params": [...]}``, optionally with their own
    ``lr``; the default is ``settings.learning_rate``)."""
    optimizer = torch.optim.Adam(groups, lr=settings.learning_rate)
    parameters: list[nn.Parameter] = [p for group in groups for p in group["params"]]
    train_t = torch.from_numpy(train_idx)
    val_t = torch.from_numpy(val_idx)

    def validation_loss() -> float:
        with torch.no_grad():
            return float(loss_of(inputs[val_t], targets[val_t]))

    best = validation_loss()
    best_state = [p.detach().clone() for p in parameters]
    best_epoch, epochs = 0, 0
    train_loss = float("nan")
    for epoch in range(1, settings.max_epochs + 1):
        order = train_t[torch.randperm(len(train_t), generator=generator)]
        total = 0.0
        for start in range(0, len(order), settings.batch_size):
            batch = order[start : start + settings.batch_size]
            loss = loss_of(inputs[batch], targets[batch])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total += loss.item() * len(batch)
        train_loss = total / len(order)
        epochs = epoch
        current = validation_loss()
        if current < best:
            best, best_epoch = current, epoch
            best_state = [p.detach().clone() for p in parameters]
        elif epoch - best_epoch >= settings.patience:
            break
    with torch.no_grad():
        for parameter, value in zip(parameters, best_state, strict=True):
            parameter.copy_(value)
    return {
        "epochs": epochs,
        "best_epoch": best_epoch,
        "last_train_loss": round(train_loss, 6),
        "validation_loss": round(best, 6),
    }


def fit(
    model: PPO, dataset: Dataset, settings: CloningSettings, hp: PpoHyperparameters
) -> dict[str, Any]:
    """Fit ``model``'s actor, then its critic, to ``dataset`` and set its ``log_std``
    (module docstring); returns the fit's figures. Runs on ``hp.torch_threads`` threads
    (restored afterwards): the network is small, and extra threads only contend."""
    threads = torch.get_num_threads()
    torch.set_num_threads(hp.torch_threads)
    try:
        return _fit_actor_critic(model, dataset, settings, hp)
    finally:
        torch.set_num_threads(threads)


def _fit_actor_critic(
    model: PPO, dataset: Dataset, settings: CloningSettings, hp: PpoHyperparameters
) -> dict[str, Any]:
    if len(dataset) < 2:
        raise ValueError(f"dataset has {len(dataset)} samples: expected at least 2.")
    policy = model.policy
    expected = policy.features_extractor.encoder.size
    if dataset.observations.shape[1] != expected:
        raise ValueError(
            f"demonstrations have {dataset.observations.shape[1]} inputs per sample, the "
            f"student's encoder expects {expected}: collect them with the same env "
            "(lidar, target_speed key) the PPO trains on."
        )
    torch.manual_seed(settings.seed)
    generator = torch.Generator().manual_seed(settings.seed)
    policy.set_training_mode(True)
    train_idx, val_idx = split_by_episode(dataset, settings.validation_fraction, settings.seed)
    observations = torch.from_numpy(dataset.observations)
    actions = torch.from_numpy(dataset.actions)
    returns = torch.from_numpy(dataset.returns).reshape(-1, 1)

    actor_parameters = [
        *policy.features_extractor.parameters(),
        *policy.mlp_extractor.policy_net.parameters(),
        *policy.action_net.parameters(),
    ]
    actor = _fit(
        [{"params": actor_parameters}],
        lambda x, y: torch.mean((action_mean(policy, x) - y) ** 2),
        observations,
        actions,
        train_idx,
        val_idx,
        settings,
        generator,
    )
    with torch.no_grad():
        features = policy.extract_features(observations)
        residual = action_mean(policy, observations[torch.from_numpy(val_idx)])
        residual = residual - actions[torch.from_numpy(val_idx)]
        rms = torch.sqrt(torch.mean(residual**2, dim=0)).numpy()
    # The value head starts at the returns' mean and scale, and its step size is scaled
    # alike: Adam moves each parameter by about the learning rate per step, so a head sized
    # for unit targets would take thousands of steps just to reach returns of tens.
    scale = float(max(np.std(dataset.returns[train_idx]), 1e-3))
    with torch.no_grad():
        policy.value_net.weight.mul_(scale)
        policy.value_net.bias.fill_(float(np.mean(dataset.returns[train_idx])))
    critic = _fit(
        [
            {"params": list(policy.mlp_extractor.value_net.parameters())},
            {
                "params": list(policy.value_net.parameters()),
                "lr": settings.learning_rate * scale,
            },
        ],
        lambda f, g: torch.mean(
            (policy.value_net(policy.mlp_extractor.forward_critic(f)) - g) ** 2
        ),
        features,
        returns,
        train_idx,
        val_idx,
        settings,
        generator,
    )
    if settings.log_std is not None:
        log_std = np.full(4, settings.log_std)
    else:
        log_std = np.clip(np.log(np.maximum(rms, 1e-12)), settings.min_log_std, hp.log_std_init)
    with torch.no_grad():
        policy.log_std.copy_(torch.as_tensor(log_std, dtype=policy.log_std.dtype))
    policy.set_training_mode(False)
    return {
        "samples": len(dataset),
        "train_samples": len(train_idx),
        "validation_samples": len(val_idx),
        "actor": actor,
        "actor_validation_rms": [round(float(v), 4) for v in rms],
        "critic": critic,
        "returns_std": round(float(np.std(dataset.returns)), 3),
        "log_std": [round(float(v), 4) for v in log_std],
    }


def load_warm_start(model: PPO, path: str | Path) -> None:
    """Copy the policy parameters (actor, critic, ``log_std``) of the model saved at
    ``path`` into ``model`` (bit for bit); the optimiser and the step count stay fresh.

    Raises:
        FileNotFoundError: no file at ``path``.
        ValueError: the file is not an SB3 model, or its observation space or network
            does not match ``model``'s (another hyperparameter preset or env).
    """
    from stable_baselines3.common.save_util import load_from_zip_file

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


def _evaluation_job(job: tuple[str, float, float, int]) -> dict[str, Any]:
    from evaluation.cells import Cell
    from evaluation.plan import policy_seed
    from planners.ppo.policy import PpoPolicy
    from uav_nav_gym.env import UAVForestEnv
    from uav_nav_gym.rollout import run_episode

    model, speed, density, seed = job
    env = UAVForestEnv(config=Cell("default", target_speed=speed, density=density).config())
    try:
        pilot = PpoPolicy(env.vehicle_spec, model=model)
        record = run_episode(env, pilot, seed=seed, policy_seed=policy_seed(seed))
    finally:
        env.close()
    return {
        "speed": speed,
        "density": density,
        "seed": seed,
        "success": bool(record.metrics.success),
        "speed_mean": float(record.metrics.speed_mean),
    }


def evaluate_cells(
    model_path: str | Path,
    episodes: int,
    workers: int = 2,
    speeds: Iterable[float] = EVAL_SPEEDS,
    densities: Iterable[float] = EVAL_DENSITIES,
) -> list[dict[str, Any]]:
    """Success and mean flown speed of the saved model per (speed, density) cell on the
    validation seeds ``EVAL_SEED_OFFSET + k``, ``k < episodes``."""
    cells = [(float(v), float(d)) for d in densities for v in speeds]
    jobs = [
        (str(model_path), v, d, EVAL_SEED_OFFSET + k) for v, d in cells for k in range(episodes)
    ]
    results = list(parallel_map(_evaluation_job, jobs, workers))
    table = []
    for speed, density in cells:
        rows = [r for r in results if r["speed"] == speed and r["density"] == density]
        wins = [r for r in rows if r["success"]]
        interval = stats.binomtest(len(wins), len(rows)).proportion_ci(0.95)
        mean_speed = float(np.mean([r["speed_mean"] for r in wins])) if wins else None
        table.append(
            {
                "target_speed": speed,
                "density": density,
                "episodes": len(rows),
                "success_rate": round(len(wins) / len(rows), 4),
                "success_ci95": [round(interval.low, 4), round(interval.high, 4)],
                "mean_speed_successes": None if mean_speed is None else round(mean_speed, 3),
                "speed_error_successes": None
                if mean_speed is None
                else round(abs(mean_speed - speed) / speed, 4),
            }
        )
    return table


def clone(
    demos: Sequence[Path],
    out_dir: Path,
    hp: PpoHyperparameters,
    settings: CloningSettings,
    dagger_rounds: int = 0,
    dagger_episodes: int = 40,
    demonstrator: str = "oracle",
    eval_episodes: int = 20,
    workers: int = 2,
    progress: bool = True,
) -> dict[str, Any]:
    """Clone, run ``dagger_rounds`` DAgger rounds, evaluate after each; writes
    ``bc_round{r}.zip``, ``bc_model.zip`` (the last round) and ``summary.json`` to
    ``out_dir`` and returns the summary."""
    if dagger_rounds < 0 or dagger_episodes < 1 or eval_episodes < 0:
        raise ValueError(
            f"dagger_rounds={dagger_rounds}, dagger_episodes={dagger_episodes}, "
            f"eval_episodes={eval_episodes}: expected rounds >= 0, episodes >= 1, eval >= 0."
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(hp.torch_threads)
    episodes = load_shards(demos)
    model = new_student(hp)
    rounds = []
    for round_index in range(dagger_rounds + 1):
        started = time.perf_counter()
        entry: dict[str, Any] = {"round": round_index}
        if round_index > 0:
            dagger_dir = out_dir / f"dagger_{round_index}"
            offset = DAGGER_SEED_OFFSET + DAGGER_ROUND_STRIDE * round_index
            seeds = list(range(offset, offset + dagger_episodes))
            rows = collect(
                dagger_dir,
                seeds,
                hp,
                DemoSettings(demonstrator=demonstrator),  # type: ignore[arg-type]
                workers=workers,
                student=out_dir / f"bc_round{round_index - 1}.zip",
                progress=progress,
            )
            episodes = episodes + load_shards([dagger_dir])
            entry["dagger_episodes"] = dagger_episodes
            entry["dagger_student_success"] = (
                round(float(np.mean([r["success"] for r in rows])), 4) if rows else None
            )
            entry["dagger_time_s"] = round(time.perf_counter() - started, 1)
        fit_started = time.perf_counter()
        dataset = build_dataset(episodes, hp.gamma, settings.include_failures)
        if settings.mirror:
            dataset = with_mirror(dataset, model.policy.features_extractor.azimuth_bins)
        entry["episodes"] = len(np.unique(dataset.episodes))
        entry["fit"] = fit(model, dataset, settings, hp)
        entry["fit_time_s"] = round(time.perf_counter() - fit_started, 1)
        path = out_dir / f"bc_round{round_index}.zip"
        model.save(path)
        if eval_episodes:
            eval_started = time.perf_counter()
            entry["validation"] = evaluate_cells(path, eval_episodes, workers)
            entry["validation_time_s"] = round(time.perf_counter() - eval_started, 1)
        rounds.append(entry)
        with (out_dir / "rounds.jsonl").open("a") as log:  # kept if a later round is cut
            log.write(json.dumps(entry) + "\n")
        LOGGER.info("round %d: %s", round_index, json.dumps(entry))
    model.save(out_dir / "bc_model.zip")
    collection_s = demo_collection_time(demos)
    cloning_s = sum(r["fit_time_s"] + r.get("dagger_time_s", 0.0) for r in rounds)
    return {
        # What the warm start cost before PPO's first step (train.learning_curves --prior):
        # every env step flown for it (demonstrations, failures included, and DAgger) and
        # the wall time of collecting and cloning; the validation flights are not counted,
        # as PPO's curve does not count its evaluations.
        "env_steps": int(sum(len(e["rewards"]) for e in episodes)),
        "wall_time_s": round(collection_s + cloning_s, 1),
        "demo_collection_time_s": round(collection_s, 1),
        "cloning_and_dagger_time_s": round(cloning_s, 1),
        "validation_time_s": round(sum(r.get("validation_time_s", 0.0) for r in rounds), 1),
        "demos": [str(d) for d in demos],
        "settings": asdict(settings),
        "hyperparameters_preset_fields": {"gamma": hp.gamma, "log_std_init": hp.log_std_init},
        "dagger_rounds": dagger_rounds,
        "rounds": rounds,
    }


def demo_collection_time(demos: Sequence[Path]) -> float:
    """Seconds spent collecting the demonstrations in ``demos`` (their ``summary.json``)."""
    total = 0.0
    for directory in demos:
        path = Path(directory) / "summary.json"
        if not path.is_file():
            raise FileNotFoundError(
                f"{path} does not exist: the demonstrations' collection time is part of the "
                "warm start's cost; collect with `python -m train.demonstrations`, which "
                "writes it."
            )
        total += float(json.loads(path.read_text())["wall_time_s"])
    return total


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m train.imitation",
        description="Behaviour cloning (+ DAgger) of demonstrations onto the PPO policy.",
    )
    parser.add_argument("--demos", type=Path, nargs="+", required=True, help="shard folders")
    parser.add_argument("--out", type=Path, default=Path("runs/bc"), help="output directory")
    parser.add_argument(
        "--preset", choices=PRESET_NAMES, default="full", help="PPO preset (architecture)"
    )
    parser.add_argument("--dagger-rounds", type=int, default=0, help="DAgger rounds (0)")
    parser.add_argument("--dagger-episodes", type=int, default=40, help="episodes per round")
    parser.add_argument(
        "--demonstrator", choices=DEMONSTRATORS, default="oracle", help="DAgger's labeller"
    )
    parser.add_argument("--eval-episodes", type=int, default=20, help="per validation cell")
    parser.add_argument("--workers", type=int, default=2, help="worker processes")
    parser.add_argument("--max-epochs", type=int, default=CloningSettings.max_epochs)
    parser.add_argument("--patience", type=int, default=CloningSettings.patience)
    parser.add_argument("--learning-rate", type=float, default=CloningSettings.learning_rate)
    parser.add_argument("--batch-size", type=int, default=CloningSettings.batch_size)
    parser.add_argument("--log-std", type=float, help="fixed log std (default: residual rule)")
    parser.add_argument(
        "--include-failures", action="store_true", help="keep failed demonstrations"
    )
    parser.add_argument(
        "--no-mirror", action="store_true", help="no mirrored copies of the samples"
    )
    parser.add_argument("--seed", type=int, default=0, help="torch and split seed")
    parser.add_argument("--no-progress-bar", action="store_true", help="hide progress bars")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    try:
        hp = preset(args.preset)
        settings = CloningSettings(
            max_epochs=args.max_epochs,
            batch_size=args.batch_size,
            learning_rate=args.learning_rate,
            patience=args.patience,
            log_std=args.log_std,
            include_failures=args.include_failures,
            mirror=not args.no_mirror,
            seed=args.seed,
        )
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    started = time.perf_counter()
    summary = clone(
        args.demos,
        args.out,
        hp,
        settings,
        dagger_rounds=args.dagger_rounds,
        dagger_episodes=args.dagger_episodes,
        demonstrator=args.demonstrator,
        eval_episodes=args.eval_episodes,
        workers=args.workers,
        progress=not args.no_progress_bar,
    )
    summary = {
        "command": "python -m train.imitation "
        + shlex.join(sys.argv[1:] if argv is None else list(argv)),
        "preset": args.preset,
        "imitation_run_time_s": round(time.perf_counter() - started, 1),
        **summary,
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
