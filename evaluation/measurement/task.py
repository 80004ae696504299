"""The task's measures of one episode, from the true forest (measurement side only).

For each episode: the optimal path's length ``d_star`` from the start to the goal region
and the forest's difficulty figures (:mod:`evaluation.measurement.optimal_path`, or in the
3D world :mod:`evaluation.measurement.optimal_path3d`), and the scores of the flight
against them (:mod:`evaluation.measurement.scores`). Nothing here is ever shown to a
pilot.

In the 3D world ``narrowest_gap`` is the shortest free chord between two facing true
surfaces through the 3D optimal path [m] (:mod:`evaluation.measurement.gap3d`; on
trunk-only worlds the 2D figure) and ``traversability`` is the 3D AvoidBench figure
(:func:`~evaluation.measurement.optimal_path3d.traversability3d`).
The 3D optimal path costs seconds per forest and every pilot flies the same forest, so it
is memoised per process on the forest's content (:func:`_optimal_path3d`).
"""

from __future__ import annotations

import functools
import hashlib
from typing import Any

import numpy as np

from evaluation.measurement.optimal_path import optimal_path
from evaluation.measurement.scores import slow_share, speed_error, spl, time_score
from uav_nav_gym.config import EnvConfig

# Forests whose 3D optimal path is kept: the pilots of one seed fly one after another.
_PATHS_KEPT = 4


def task_measures(
    forest: Any, config: EnvConfig, record: Any, target_speed: float
) -> dict[str, float]:
    """The :data:`evaluation.store.TASK_COLUMNS` of one flown episode.

    Args:
        forest: the episode's ``world.Forest`` (true trunks, start, goal).
        config: the config flown (vehicle radius, goal radius, flight volume).
        record: the ``rollout.EpisodeRecord`` (true trajectory and metrics).
        target_speed: the commanded cruise speed [m/s].
    """
    low, high = config.flight_volume
    path = optimal_path(
        np.asarray(forest.trees, dtype=np.float64),
        np.asarray(forest.start, dtype=np.float64),
        np.asarray(forest.goal, dtype=np.float64),
        goal_radius=config.goal_radius,
        vehicle_radius=config.vehicle.radius,
        y_bounds=(low[1], high[1]),
        flight_volume=config.flight_volume,
    )
    return _path_figures(path) | _scores(float(path.d_star), record, target_speed)


def task_measures3d(
    forest: Any, config: EnvConfig, record: Any, target_speed: float
) -> dict[str, float]:
    """The :data:`evaluation.store.TASK_COLUMNS` of one episode of the 3D world.

    Args:
        forest: the episode's ``world3d.Forest3D`` (true shapes, start, goal, bounds).
        config: the config flown (vehicle radius, goal radius).
        record, target_speed: as :func:`task_measures`.
    """
    path = _optimal_path3d(_ByContent(forest), float(config.goal_radius), config.vehicle.radius)
    return _path_figures(path) | _scores(float(path.d_star), record, target_speed)


def _path_figures(path: Any) -> dict[str, float]:
    """The task columns of an optimal path, 2D (``OptimalPath``) or 3D (``OptimalPath3D``):
    d* and the straight distance [m], tortuosity, narrowest gap [m], traversability."""
    return {
        "d_star": float(path.d_star),
        "straight_distance": float(path.straight),
        "tortuosity": float(path.tortuosity),
        "narrowest_gap": float(path.narrowest_gap),
        "traversability": float(path.traversability),
    }


def _scores(d_star: float, record: Any, target_speed: float) -> dict[str, float]:
    """The flight's scores against ``d_star`` [m] and the commanded speed [m/s]."""
    metrics = record.metrics
    success = bool(metrics.success)
    speeds = np.linalg.norm(np.asarray(record.velocities, dtype=np.float64)[1:], axis=1)
    return {
        "spl": float(spl(success, d_star, metrics.path_length)),
        "time_score": float(time_score(success, d_star, target_speed, metrics.motion_time)),
        "speed_error": float(speed_error(speeds, target_speed)),
        "slow_share": float(slow_share(speeds, target_speed)),
    }


class _ByContent:
    """A 3D forest hashed and compared by its shapes, start, goal and bounds (the same
    forest drawn again in another env is the same key)."""

    def __init__(self, forest: Any) -> None:
        self.forest = forest
        digest = hashlib.sha256()
        scene = forest.scene
        for array in (scene.capsules, scene.spheres, scene.heights, scene.origin):
            digest.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
        for array in (forest.start, forest.goal, forest.bounds):
            digest.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
        digest.update(repr(float(scene.cell)).encode())
        self.digest = digest.digest()

    def __hash__(self) -> int:
        return hash(self.digest)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _ByContent) and other.digest == self.digest


@functools.lru_cache(maxsize=_PATHS_KEPT)
def _optimal_path3d(forest: _ByContent, goal_radius: float, vehicle_radius: float):
    # Imported here: the 3D optimal path compiles its kernels on first use, which a run of
    # the 2D world never needs.
    from evaluation.measurement.optimal_path3d import optimal_path3d

    world = forest.forest
    return optimal_path3d(
        world.scene,
        world.start,
        world.goal,
        world.bounds,
        goal_radius=goal_radius,
        inflated_radius=vehicle_radius,
    )
