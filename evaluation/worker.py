"""Fly one :class:`~evaluation.plan.EpisodeJob`: the function worker processes run.

Each job builds its own env and a fresh policy, so an episode's result cannot depend on
which worker flew it or what that worker flew before (``--workers 2`` reproduces
``--workers 1``). Any exception (building the policy, ``act``, the env) becomes an error
row with the seed and a one-line traceback summary; the run goes on.

The policy's ``reset`` gets :func:`uav_nav_gym.seeding.policy_seed` of the episode seed
under the run's key (derived by :func:`uav_nav_gym.rollout.run_episode`), never the seed
itself. A privileged
pilot (the ``oracle``) is handed the true forest after the reset; every other pilot sees
observations only. The row's task measures (``d_star``, scores) are computed here from
the true forest, after the flight. A cell of the 3D world (``UAVForest3D-v0``) flies the
same way: its pilots are built with their 3D options (:data:`evaluation.plan.PILOTS_3D`),
the oracle is handed ``env.unwrapped.forest3d``, the task measures come from the 3D
optimal path (:func:`evaluation.measurement.task.task_measures3d`) and a kept trajectory
carries the true shapes and terrain for the 3D figure.
"""

from __future__ import annotations

import logging
import os
import sys
import traceback
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import ThreadpoolController

from evaluation.conditions import get_condition
from evaluation.plan import SNAPSHOT_EVERY, EpisodeJob
from evaluation.store import MEASURED_COLUMNS, Row
from uav_nav_gym.rollout import run_episode

logger = logging.getLogger(__name__)

_THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
_ERROR_FRAMES = 3  # innermost frames named in the error column
_ERROR_LENGTH = 600


@dataclass
class JobResult:
    """A finished job: its CSV row and, if the job asked for it, its trajectory payload."""

    job: EpisodeJob
    row: Row
    trajectory: dict[str, np.ndarray] | None = None


def initialize_worker() -> None:
    """Run once in each worker process: one thread per library, because the workers
    already use every core and oversubscribed BLAS/torch threads only slow each other.

    The variables reach the libraries loaded from here on; numpy's OpenBLAS is already
    loaded (this module imports numpy, and a spawned worker imports this module before it
    runs this), so it is set to one thread directly, for the worker's lifetime."""
    for name in _THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    ThreadpoolController().limit(limits=1)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def run_job(job: EpisodeJob) -> JobResult:
    """Fly ``job``; never raises for a failing episode (see the module docstring)."""
    try:
        # Imported by the first job, in the process that flies it: the parent process
        # imports this module for the pool and the error rows but, with worker processes
        # or Ray, never flies, and the env and the optimal path (numba, scipy.sparse.csgraph)
        # would add most of a second to its start-up (and to `python evaluate.py --help`).
        from evaluation.measurement.task import task_measures, task_measures3d
        from uav_nav_gym.env import UAVForestEnv

        config = job.cell.config()
        world3d = config.forest3d is not None
        env = UAVForestEnv(config=config)
        try:
            policy = job.policy.build(env.vehicle_spec, world3d=world3d)
            after_reset = _hand_forest if job.policy.privileged else None
            record = run_episode(
                env,
                policy,
                seed=job.seed,
                policy_key=job.policy_key,
                snapshot_every=SNAPSHOT_EVERY if job.keep_trajectory else 0,
                after_reset=after_reset,
                measured_latency=get_condition(job.cell.condition).measured_latency,
            )
            if world3d:
                task = task_measures3d(env.forest3d, config, record, env.target_speed)
            else:
                task = task_measures(env.forest, config, record, env.target_speed)
        finally:
            env.close()
    except Exception as error:
        return JobResult(job, error_row(job, summarize_exception(error)))
    row = cell_row(job)
    row.update(task)
    row.update(record.metrics.as_row())
    row["error"] = ""
    trajectory = None
    if job.keep_trajectory:
        try:
            trajectory = trajectory_payload(job, env, record)
        except Exception:
            # The episode itself succeeded; losing its figure must not turn it into an error.
            logger.exception("could not keep the trajectory of %s for figures", job.key)
    return JobResult(job, row, trajectory)


def _hand_forest(env: Any, policy: Any) -> None:
    """Give a privileged pilot the episode's true forest (evaluation only)."""
    if env.unwrapped.config.forest3d is not None:
        world = env.unwrapped.forest3d
        policy.set_forest3d(world.scene, world.start, world.goal)
        return
    forest = env.unwrapped.forest
    policy.set_forest(forest.trees, forest.start, forest.goal)


def cell_row(job: EpisodeJob) -> Row:
    """The key and cell columns of ``job``'s row."""
    cell = job.cell
    return {
        "planner": job.policy.name,
        "seed": job.seed,
        "cell": cell.name,
        "preset": cell.preset,
        "condition": cell.condition,
        "density": cell.forest_density,
        "clutter": cell.forest_clutter,
        "target_speed": float(cell.target_speed),
    }


def error_row(job: EpisodeJob, error: str) -> Row:
    """The row of an episode that raised: no metrics, not a success."""
    row = cell_row(job)
    row.update({name: None for name in MEASURED_COLUMNS})
    row.update(success=False, collision=False, out_of_bounds=False, timeout=False, error=error)
    return row


def summarize_exception(error: BaseException) -> str:
    """``Type: message [innermost frame <- caller <- ...]`` on one line."""
    # importlib's own frames ("<frozen importlib._bootstrap>") say nothing about the bug.
    frames = [
        frame
        for frame in traceback.extract_tb(error.__traceback__)
        if not frame.filename.startswith("<")
    ][-_ERROR_FRAMES:]
    where = " <- ".join(
        f"{frame.name} ({_short_path(frame.filename)}:{frame.lineno})" for frame in reversed(frames)
    )
    message = " ".join(f"{type(error).__name__}: {error}".split())
    text = f"{message} [{where}]" if where else message
    return text if len(text) <= _ERROR_LENGTH else text[: _ERROR_LENGTH - 3] + "..."


def _short_path(filename: str) -> str:
    path = Path(filename)
    try:
        return str(path.resolve().relative_to(Path.cwd()))
    except ValueError:
        return "/".join(path.parts[-2:])


def trajectory_payload(job: EpisodeJob, env: Any, record: Any) -> dict[str, np.ndarray]:
    """The arrays :func:`evaluation.store.save_trajectory` writes (no pickled objects).

    Includes the ground-truth forest: evaluation may read it to draw the figures; the
    policy never saw it. In the 3D world ``trees`` is empty and the payload adds the
    true shapes: ``capsules`` (N, 7), ``spheres`` (M, 4), the terrain's ``heights``
    (nx + 1, ny + 1), ``terrain_origin`` (2,) and ``terrain_cell`` [m].
    """
    world3d = env.unwrapped.config.forest3d is not None
    forest = env.unwrapped.forest3d if world3d else env.unwrapped.forest
    payload: dict[str, np.ndarray] = {
        "planner": np.array(job.policy.name),
        "cell": np.array(job.cell.name),
        "preset": np.array(job.preset),
        "seed": np.array(job.seed),
        "control_period": np.array(float(env.unwrapped.config.control_period)),
        "positions": np.asarray(record.positions, dtype=np.float64),
        "velocities": np.asarray(record.velocities, dtype=np.float64),
        "trees": np.zeros((0, 4)) if world3d else np.asarray(forest.trees, dtype=np.float64),
        "start": np.asarray(forest.start, dtype=np.float64),
        "goal": np.asarray(forest.goal, dtype=np.float64),
        "snapshot_steps": np.array([step for step, _ in record.snapshots], dtype=np.int64),
    }
    if world3d:
        scene = forest.scene
        payload.update(
            capsules=np.asarray(scene.capsules, dtype=np.float64),
            spheres=np.asarray(scene.spheres, dtype=np.float64),
            heights=np.asarray(scene.heights, dtype=np.float64),
            terrain_origin=np.asarray(scene.origin, dtype=np.float64),
            terrain_cell=np.array(float(scene.cell)),
        )
    for name, value in record.metrics.as_row().items():
        payload[f"metric__{name}"] = np.array(value)
    for index, (_, diagnostics) in enumerate(record.snapshots):
        for name, value in _plain_arrays(diagnostics).items():
            payload[f"snapshot{index}__{name}"] = value
    return payload


def _plain_arrays(diagnostics: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """The diagnostics that are numbers, strings or numeric arrays; anything else (nested
    dicts, objects, None) is skipped, since a figure can only draw arrays anyway."""
    arrays: dict[str, np.ndarray] = {}
    for name, value in diagnostics.items():
        if value is None or not isinstance(name, str):
            continue
        try:
            array = np.asarray(value)
        except Exception:
            continue
        if array.dtype.kind in "biufU":
            arrays[name] = array
    return arrays
