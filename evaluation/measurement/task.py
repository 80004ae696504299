"""The task's measures of one episode, from the true forest (measurement side only).

For each episode: the optimal path's length ``d_star`` from the start to the goal region
and the forest's difficulty figures (:mod:`evaluation.measurement.optimal_path`), and the
scores of the flight against them (:mod:`evaluation.measurement.scores`). Nothing here is
ever shown to a pilot.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from evaluation.measurement.optimal_path import optimal_path
from evaluation.measurement.scores import slow_share, speed_error, spl, time_score
from uav_nav_gym.config import EnvConfig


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
    metrics = record.metrics
    success = bool(metrics.success)
    speeds = np.linalg.norm(np.asarray(record.velocities, dtype=np.float64)[1:], axis=1)
    return {
        "d_star": float(path.d_star),
        "straight_distance": float(path.straight),
        "tortuosity": float(path.tortuosity),
        "narrowest_gap": float(path.narrowest_gap),
        "traversability": float(path.traversability),
        "spl": float(spl(success, path.d_star, metrics.path_length)),
        "time_score": float(time_score(success, path.d_star, target_speed, metrics.motion_time)),
        "speed_error": float(speed_error(speeds, target_speed)),
        "slow_share": float(slow_share(speeds, target_speed)),
    }
