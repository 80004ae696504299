"""Held-out evaluation of a PPO model: many envs in lockstep, one batched forward per step.

Seeds ``EVAL_SEED_OFFSET + k`` are never used in training (see
:mod:`train.hyperparameters`); episode ``k`` is ``reset(seed=EVAL_SEED_OFFSET + k)``, the
same forests every time, so evaluations are comparable across checkpoints.

The speed-conditioned pilot is validated on a grid of cells (:data:`VALIDATION_CELLS`,
tree density x commanded speed, the region of the ``speed`` suite that issue 13 sets
targets on), each flown on the same validation seeds: :func:`evaluate_cells`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm

from train.hyperparameters import EVAL_SEED_OFFSET
from uav_nav_gym.config import EnvConfig, with_forest
from uav_nav_gym.env import UAVForestEnv

VALIDATION_CELLS: tuple[tuple[float, float], ...] = tuple(
    (density, speed) for density in (0.1, 0.2) for speed in (1.0, 2.0, 3.0)
)
"""(tree density [trees/m^2], commanded speed [m/s]) cells of the validation grid."""


@dataclass(frozen=True)
class EpisodeOutcome:
    """One evaluation episode: its seed, how it ended, its length [steps]."""

    seed: int
    success: bool
    collision: bool
    out_of_bounds: bool
    timeout: bool
    steps: int
    non_finite_actions: int
    target_speed: float = math.nan
    speed_error: float = math.nan
    """Mean over the flight's steps of ``| |v| - v_c |`` as a fraction of ``v_c``."""


@dataclass(frozen=True)
class EvaluationResult:
    """Outcomes of all episodes, in the order they were given."""

    episodes: tuple[EpisodeOutcome, ...]

    @property
    def success_rate(self) -> float:
        """Fraction of episodes that reached the goal."""
        return float(np.mean([e.success for e in self.episodes])) if self.episodes else 0.0

    def rate(self, field: str) -> float:
        """Fraction of episodes whose ``field`` (collision, out_of_bounds, timeout) is set."""
        return float(np.mean([getattr(e, field) for e in self.episodes])) if self.episodes else 0.0

    @property
    def non_finite_actions(self) -> int:
        """Total actions with a NaN or inf entry."""
        return sum(e.non_finite_actions for e in self.episodes)

    @property
    def mean_speed_error(self) -> float:
        """Mean relative speed error over the episodes (see :class:`EpisodeOutcome`)."""
        errors = [e.speed_error for e in self.episodes if math.isfinite(e.speed_error)]
        return float(np.mean(errors)) if errors else math.nan

    @property
    def mean_steps(self) -> float:
        """Mean episode length [control steps]."""
        return float(np.mean([e.steps for e in self.episodes])) if self.episodes else 0.0


def held_out_seeds(episodes: int, offset: int = EVAL_SEED_OFFSET) -> list[int]:
    """The first ``episodes`` held-out seeds."""
    return [offset + k for k in range(episodes)]


def evaluate_model(
    model: BaseAlgorithm,
    config: EnvConfig,
    seeds: list[int],
    parallel: int = 10,
    deterministic: bool = True,
) -> EvaluationResult:
    """Fly ``model`` once on each seed of ``config`` (``parallel`` envs in lockstep)."""
    return evaluate_episodes(model, [(config, seed) for seed in seeds], parallel, deterministic)


def cell_config(base: EnvConfig, density: float, speed: float) -> EnvConfig:
    """``base`` with ``density`` trees/m^2 and a fixed commanded ``speed`` [m/s]."""
    return with_forest(dataclasses.replace(base, target_speed=float(speed)), density=density)


def evaluate_cells(
    model: BaseAlgorithm,
    base: EnvConfig,
    seeds: Sequence[int],
    cells: Sequence[tuple[float, float]] = VALIDATION_CELLS,
    parallel: int = 12,
) -> dict[tuple[float, float], EvaluationResult]:
    """Fly ``model`` on every ``(density, speed)`` cell of ``base``, each on ``seeds``."""
    episodes = [
        (cell_config(base, density, speed), seed) for density, speed in cells for seed in seeds
    ]
    result = evaluate_episodes(model, episodes, parallel)
    per_cell = len(seeds)
    return {
        cell: EvaluationResult(result.episodes[i * per_cell : (i + 1) * per_cell])
        for i, cell in enumerate(cells)
    }


def pooled(results: dict[tuple[float, float], EvaluationResult]) -> EvaluationResult:
    """All cells' episodes as one result."""
    return EvaluationResult(tuple(e for r in results.values() for e in r.episodes))


def evaluate_episodes(
    model: BaseAlgorithm,
    episodes: Sequence[tuple[EnvConfig, int]],
    parallel: int = 10,
    deterministic: bool = True,
) -> EvaluationResult:
    """Fly ``model`` once on each ``(config, seed)``; outcomes in the order given."""
    envs = [UAVForestEnv(config=episodes[0][0]) for _ in range(min(parallel, len(episodes)))]
    pending = list(reversed(range(len(episodes))))
    slots: list[dict | None] = []
    observations: list[dict[str, np.ndarray] | None] = []

    def start(env: UAVForestEnv) -> tuple[dict[str, np.ndarray], dict]:
        index = pending.pop()
        config, seed = episodes[index]
        # Spaces do not depend on density or commanded speed, so one env flies every cell.
        env.config = config
        obs, _ = env.reset(seed=seed)
        return obs, {"index": index, "seed": seed, "steps": 0, "bad": 0, "speed_error": 0.0}

    for env in envs:
        obs, slot = start(env)
        slots.append(slot)
        observations.append(obs)
    by_index: dict[int, EpisodeOutcome] = {}
    while any(slot is not None for slot in slots):
        active = [i for i, slot in enumerate(slots) if slot is not None]
        batch = {
            key: np.stack([observations[i][key] for i in active]) for key in observations[active[0]]
        }
        actions, _ = model.predict(batch, deterministic=deterministic)
        for row, i in enumerate(active):
            slot = slots[i]
            action = np.asarray(actions[row], dtype=np.float32)
            if not np.all(np.isfinite(action)):
                # Counted, then replaced by hover so the episode (and the count) continue.
                slot["bad"] += 1
                action = np.zeros(4, dtype=np.float32)
            obs, _, terminated, truncated, info = envs[i].step(action)
            slot["steps"] += 1
            target = envs[i].target_speed
            slot["speed_error"] += abs(float(np.linalg.norm(info["velocity"])) - target) / target
            observations[i] = obs
            if terminated or truncated:
                by_index[slot["index"]] = EpisodeOutcome(
                    seed=slot["seed"],
                    success=bool(info["is_success"]),
                    collision=bool(info["collision"]),
                    out_of_bounds=bool(info["out_of_bounds"]),
                    timeout=bool(truncated and not terminated),
                    steps=slot["steps"],
                    non_finite_actions=slot["bad"],
                    target_speed=target,
                    speed_error=slot["speed_error"] / slot["steps"],
                )
                if pending:
                    observations[i], slots[i] = start(envs[i])
                else:
                    slots[i] = None
                    observations[i] = None
    return EvaluationResult(tuple(by_index[k] for k in range(len(episodes))))
