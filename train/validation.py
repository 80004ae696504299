"""The one validation path of training: a model's policy on the validation cells and seeds,
recorded, scored and summarised as the evaluation engine does it.

- **Cells**: :class:`evaluation.cells.Cell` (:data:`VALIDATION_CELLS`: the ``default``
  preset at tree densities 0.1 and 0.2 trees/m^2 x commanded speeds 1, 2, 3 m/s, the
  region of the ``speed`` suite that issue 13 sets targets on), each flown on the same
  seeds.
- **Seeds**: :data:`uav_nav_gym.seeding.VALIDATION` (never trained on; they pick
  ``best_model.zip``, the selected checkpoint and the cloning rounds' figures), or for the
  held-out test of a shipped model :data:`uav_nav_gym.seeding.DEVELOPMENT_TEST`
  (:mod:`train.evaluate_ppo`).
- **Flight**: the model's deterministic policy, ``parallel`` envs in lockstep with one
  batched forward pass per step (a third of the time of one ``act`` per env and step,
  which matters for a callback that runs every ``eval_freq`` steps of training); each
  episode is recorded by the evaluation's own recorder,
  :class:`uav_nav_gym.rollout.EpisodeRecorder`, from ``info``. The policy has no state and
  takes no seed: only the env hears the episode seed. A non-finite action is counted and
  replaced by hover so that the episode (and the count) go on.
- **Scores**: :func:`evaluation.measurement.scores.speed_error`, the mean absolute
  difference between the flown and the commanded speed over the flight's steps [m/s].
- **Statistics**: rates over all episodes, the success rate with its Wilson 95% interval
  (:func:`evaluation.reporting.statistics.wilson_interval`); the speed error's mean over
  every episode; flight metrics' means over the successful episodes (as ``summary.json``).

Used by :class:`train.callbacks.HeldOutEvalCallback` (training's periodic validation),
:mod:`train.select_checkpoint`, the cloning rounds of :mod:`train.imitation` and
:mod:`train.evaluate_ppo`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from evaluation.cells import Cell
from evaluation.measurement.scores import speed_error
from evaluation.reporting.statistics import Interval, wilson_interval
from planners.ppo.memory import PilotMemory, has_memory
from uav_nav_gym.config import EnvConfig
from uav_nav_gym.env import UAVForestEnv
from uav_nav_gym.metrics import EpisodeMetrics
from uav_nav_gym.rollout import EpisodeRecorder
from uav_nav_gym.seeding import VALIDATION

VALIDATION_CELLS: tuple[Cell, ...] = tuple(
    Cell("default", target_speed=speed, density=density, named_axes=True)
    for density in (0.1, 0.2)
    for speed in (1.0, 2.0, 3.0)
)
"""The validation grid: tree density [trees/m^2] x commanded speed [m/s], density-major."""
VALIDATION_CELLS_3D: tuple[Cell, ...] = tuple(
    Cell("forest3d", target_speed=speed, density=density, named_axes=True)
    for density in (0.06, 0.11)
    for speed in (1.0, 2.0)
)
"""The 3D world's validation grid (``forest3d`` preset, its clutter 0.9): trunks per m^2
(half the preset's, and the preset's 0.11) x commanded speed [m/s], density-major."""


def validation_cells(world: str) -> tuple[Cell, ...]:
    """The validation grid of a training ``world`` (``"2d"`` or ``"3d"``)."""
    return VALIDATION_CELLS_3D if world == "3d" else VALIDATION_CELLS


PARALLEL = 12
"""Envs flown in lockstep."""


def validation_seeds(episodes: int) -> list[int]:
    """The first ``episodes`` validation seeds (:data:`uav_nav_gym.seeding.VALIDATION`)."""
    return VALIDATION.seeds(episodes)


@dataclass(frozen=True)
class ValidationEpisode:
    """One validation episode.

    Attributes:
        cell: where it was flown.
        seed: ``env.reset(seed=...)``.
        metrics: the evaluation's per-episode metrics (outcome, steps, time, length...).
        speed_error: :func:`evaluation.measurement.scores.speed_error` of the flight [m/s].
        non_finite_actions: actions with a NaN or inf entry (each flown as hover).
    """

    cell: Cell
    seed: int
    metrics: EpisodeMetrics
    speed_error: float
    non_finite_actions: int = 0

    @property
    def success(self) -> bool:
        """Whether the episode reached the goal region."""
        return bool(self.metrics.success)


@dataclass(frozen=True)
class ValidationResult:
    """The episodes of one cell (or several pooled), with the engine's statistics."""

    episodes: tuple[ValidationEpisode, ...]

    @property
    def success_rate(self) -> float:
        """Fraction of episodes that reached the goal (0 without episodes)."""
        return float(np.mean([e.success for e in self.episodes])) if self.episodes else 0.0

    @property
    def success_interval(self) -> Interval | None:
        """The success rate's Wilson 95% interval (None without episodes)."""
        if not self.episodes:
            return None
        return wilson_interval(sum(e.success for e in self.episodes), len(self.episodes))

    def rate(self, outcome: str) -> float:
        """Fraction of episodes whose ``outcome`` (collision, out_of_bounds, timeout) is set."""
        if not self.episodes:
            return 0.0
        return float(np.mean([bool(getattr(e.metrics, outcome)) for e in self.episodes]))

    @property
    def speed_error(self) -> float:
        """Mean speed error over the episodes [m/s] (NaN without episodes)."""
        errors = [e.speed_error for e in self.episodes if math.isfinite(e.speed_error)]
        return float(np.mean(errors)) if errors else math.nan

    @property
    def mean_steps(self) -> float:
        """Mean episode length [control steps]."""
        return float(np.mean([e.metrics.steps for e in self.episodes])) if self.episodes else 0.0

    @property
    def non_finite_actions(self) -> int:
        """Total actions with a NaN or inf entry."""
        return sum(e.non_finite_actions for e in self.episodes)

    def mean_over_successes(self, metric: str) -> float | None:
        """Mean of an :class:`~uav_nav_gym.metrics.EpisodeMetrics` field over the
        successful episodes (None without one)."""
        values = [float(getattr(e.metrics, metric)) for e in self.episodes if e.success]
        return float(np.mean(values)) if values else None

    def as_row(self) -> dict[str, Any]:
        """The figures as JSON-ready numbers."""
        interval = self.success_interval
        return {
            "episodes": len(self.episodes),
            "success_rate": self.success_rate,
            "success_interval": None if interval is None else [interval.low, interval.high],
            "collision_rate": self.rate("collision"),
            "out_of_bounds_rate": self.rate("out_of_bounds"),
            "timeout_rate": self.rate("timeout"),
            "speed_error": self.speed_error,
            "mean_steps": self.mean_steps,
            "non_finite_actions": self.non_finite_actions,
        }


@dataclass(frozen=True)
class Validation:
    """Every cell's result, and all of them pooled.

    Attributes:
        cells: per cell, in the order flown.
        seconds: the wall time of the flights [s].
    """

    cells: dict[Cell, ValidationResult]
    seconds: float = math.nan

    @property
    def pooled(self) -> ValidationResult:
        """All cells' episodes as one result."""
        return ValidationResult(tuple(e for r in self.cells.values() for e in r.episodes))

    @property
    def worst_cell(self) -> Cell:
        """The cell with the lowest success rate (the first of a tie)."""
        return min(self.cells, key=lambda cell: self.cells[cell].success_rate)


def validate(
    model: Any,
    seeds: Sequence[int],
    cells: Sequence[Cell] = VALIDATION_CELLS,
    base: EnvConfig | None = None,
    parallel: int = PARALLEL,
    on_episode: Callable[[ValidationEpisode], None] | None = None,
) -> Validation:
    """Fly ``model``'s deterministic policy in every cell on every seed.

    Args:
        model: anything with SB3's ``predict(observations, deterministic=True)`` on a
            batch of the env's ``Dict`` observations (a PPO, in memory or loaded).
        seeds: episode seeds, the same in every cell (:func:`validation_seeds`).
        cells: where to fly (:data:`VALIDATION_CELLS`).
        base: the env config flown in the cells' preset's place (training validates on
            the env it trains on); None: the preset's.
        parallel: envs in lockstep.
        on_episode: called with each episode as it ends (progress display).
    """
    started = time.perf_counter()
    jobs = [(cell, cell.config(base), int(seed)) for cell in cells for seed in seeds]
    episodes = fly(model, jobs, parallel, on_episode)
    per_cell = len(seeds)
    results = {
        cell: ValidationResult(tuple(episodes[i * per_cell : (i + 1) * per_cell]))
        for i, cell in enumerate(cells)
    }
    return Validation(results, seconds=time.perf_counter() - started)


@dataclass
class _Slot:
    index: int
    seed: int
    recorder: EpisodeRecorder
    non_finite: int = 0
    memory: PilotMemory | None = None


def fly(
    model: Any,
    jobs: Sequence[tuple[Cell, EnvConfig, int]],
    parallel: int = PARALLEL,
    on_episode: Callable[[ValidationEpisode], None] | None = None,
) -> list[ValidationEpisode]:
    """Fly ``model`` once per ``(cell, config, seed)`` job, ``parallel`` envs in lockstep;
    the episodes in the order of ``jobs`` (``on_episode`` is called as each ends)."""
    if not jobs:
        return []
    if parallel < 1:
        raise ValueError(f"parallel={parallel} is invalid: expected at least 1 env.")
    envs = [UAVForestEnv(config=jobs[0][1]) for _ in range(min(parallel, len(jobs)))]
    # A model trained with the pilot's memory gets it here as PpoPolicy gives it in flight.
    remembers = has_memory(getattr(model, "observation_space", None))
    pending = list(reversed(range(len(jobs))))
    slots: list[_Slot | None] = []
    observations: list[dict[str, np.ndarray] | None] = []

    def start(env: UAVForestEnv) -> tuple[dict[str, np.ndarray], _Slot]:
        index = pending.pop()
        _, config, seed = jobs[index]
        # Spaces do not depend on density or commanded speed, so one env flies every cell.
        env.config = config
        obs, info = env.reset(seed=seed)
        slot = _Slot(
            index, seed, EpisodeRecorder(info), memory=PilotMemory() if remembers else None
        )
        if slot.memory is not None:
            obs = slot.memory.augment(obs)
        return obs, slot

    for env in envs:
        obs, slot = start(env)
        slots.append(slot)
        observations.append(obs)
    done: dict[int, ValidationEpisode] = {}
    try:
        while any(slot is not None for slot in slots):
            active = [i for i, slot in enumerate(slots) if slot is not None]
            batch = {
                key: np.stack([observations[i][key] for i in active])  # type: ignore[index]
                for key in observations[active[0]]  # type: ignore[union-attr]
            }
            thinking = time.perf_counter()
            actions, _ = model.predict(batch, deterministic=True)
            share = (time.perf_counter() - thinking) / len(active)
            for row, i in enumerate(active):
                slot = slots[i]
                assert slot is not None
                action = np.asarray(actions[row], dtype=np.float32)
                if not np.all(np.isfinite(action)):
                    slot.non_finite += 1
                    action = np.zeros(4, dtype=np.float32)
                obs, _, terminated, truncated, info = envs[i].step(action)
                slot.recorder.step(action, info, share)
                if slot.memory is not None:
                    slot.memory.record(action)
                    obs = slot.memory.augment(obs)
                observations[i] = obs
                if not (terminated or truncated):
                    continue
                env = envs[i]
                record = slot.recorder.finish(
                    info,
                    terminated,
                    truncated,
                    env.config.control_period,
                    slot.seed,
                    max_tilt=env.config.vehicle.max_tilt,
                )
                speeds = np.linalg.norm(np.asarray(record.velocities, dtype=np.float64)[1:], axis=1)
                episode = ValidationEpisode(
                    cell=jobs[slot.index][0],
                    seed=slot.seed,
                    metrics=record.metrics,
                    speed_error=speed_error(speeds, env.target_speed),
                    non_finite_actions=slot.non_finite,
                )
                done[slot.index] = episode
                if on_episode is not None:
                    on_episode(episode)
                if pending:
                    observations[i], slots[i] = start(env)
                else:
                    slots[i] = None
                    observations[i] = None
    finally:
        for env in envs:
            env.close()
    return [done[k] for k in range(len(jobs))]
