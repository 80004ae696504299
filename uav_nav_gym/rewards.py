"""Named reward terms of UAVForest-v0; the reward is exactly their sum.

Each term is a float per step:

- ``progress``: ``w_progress * (d_prev - d_now)``, distance to the goal gained [m];
- ``success``: ``+w_success`` on the step the goal is reached;
- ``collision``: ``-w_collision`` on a collision with a tree or the ground, or on leaving
  the flight volume;
- ``control_effort``: ``-w_effort * |action|^2`` (normalised action);
- ``proximity``: ``-w_proximity * max(0, 1 - clearance / proximity_distance)``, where
  clearance is the distance from the vehicle's surface to the nearest trunk [m];
- ``time``: ``-w_time`` every step;
- ``speed``: ``-w_speed * | |v| - v_c | * tau``, the flown speed ``|v|`` at the end of the
  step [m/s] against the commanded speed ``v_c`` (``obs["target_speed"]``), times the
  control period ``tau`` [s]: metres of speed mismatch, in the progress term's unit. With
  ``w_speed > w_progress`` flying faster than commanded never pays: each extra m/s gains
  ``w_progress * tau`` of progress per step and costs ``w_speed * tau`` (the default 2 also
  covers what the earlier success bonus gains through discounting);
- ``energy``: ``-w_energy * |a|``, with ``a = (T / m) z_B - g z_W`` the step's rotor
  acceleration beyond hovering [m/s^2] (``info["rotor_acceleration"]``): the step's share of
  the paper's energy metric (:mod:`uav_nav_gym.metrics`). Off (0) by default;
- ``action_rate``: ``-w_rate * |a_t - a_(t-1)|^2``, the squared change of the normalised,
  clipped action given at step ``t`` against the one given at step ``t - 1``; at an
  episode's first step ``a_(-1) = 0`` (hover, level, no yaw rate: what the vehicle flies
  before its first command), so the first step costs ``w_rate |a_0|^2``. It penalises the
  pilot's command changes, a proxy for jerk that the policy controls directly (thrust and
  tilt steps are what make the jerk integral of a bang-bang policy). Off (0) by default.
"""

from __future__ import annotations

import numpy as np

from uav_nav_gym.config import RewardConfig

REWARD_TERMS: tuple[str, ...] = (
    "progress",
    "success",
    "collision",
    "control_effort",
    "proximity",
    "time",
    "speed",
    "energy",
    "action_rate",
)


def reward_terms(
    weights: RewardConfig,
    previous_goal_distance: float,
    goal_distance: float,
    reached_goal: bool,
    failed: bool,
    action: np.ndarray,
    surface_clearance: float,
    speed: float,
    target_speed: float,
    control_period: float,
    rotor_acceleration: float,
    previous_action: np.ndarray,
) -> dict[str, float]:
    """The named terms of one step (see the module docstring); ``sum(values)`` is the reward.

    Args:
        previous_goal_distance, goal_distance: distance to the goal before/after [m].
        reached_goal: the goal was reached this step.
        failed: collision or left the flight volume this step.
        action: (4,) normalised, clipped action.
        surface_clearance: distance from the vehicle surface to the nearest trunk [m].
        speed: flown speed ``|v|`` at the end of the step [m/s].
        target_speed: the episode's commanded speed [m/s], > 0.
        control_period: the step's duration [s].
        rotor_acceleration: ``|a|`` of the step [m/s^2] (the energy term's input).
        previous_action: (4,) the action given at the previous step (zeros at the first).
    """
    closeness = max(0.0, 1.0 - max(surface_clearance, 0.0) / weights.proximity_distance)
    rate = 0.0
    if weights.action_rate != 0:  # at weight 0 the term is 0 whatever the actions
        change = (action - previous_action).tolist()
        # Written out (not np.dot) so reward_terms_batch's column form is bit-equal.
        rate = change[0] * change[0] + change[1] * change[1] + change[2] * change[2]
        rate = rate + change[3] * change[3]
    return {
        "progress": weights.progress * (previous_goal_distance - goal_distance),
        "success": weights.success if reached_goal else 0.0,
        "collision": -weights.collision if failed else 0.0,
        "control_effort": -weights.control_effort * float(np.dot(action, action)),
        "proximity": -weights.proximity * closeness,
        "time": -weights.time,
        "speed": -weights.speed * abs(speed - target_speed) * control_period,
        "energy": -weights.energy * rotor_acceleration,
        "action_rate": -weights.action_rate * rate,
    }


def zero_terms() -> dict[str, float]:
    """All terms at 0.0 (the reset-time info, so reset and step share keys)."""
    return dict.fromkeys(REWARD_TERMS, 0.0)


def reward_terms_batch(
    weights: RewardConfig,
    previous_goal_distance: np.ndarray,
    goal_distance: np.ndarray,
    reached_goal: np.ndarray,
    failed: np.ndarray,
    actions: np.ndarray,
    surface_clearance: np.ndarray,
    speed: np.ndarray,
    target_speed: np.ndarray,
    control_period: float,
    rotor_acceleration: np.ndarray,
    previous_actions: np.ndarray,
) -> dict[str, np.ndarray]:
    """:func:`reward_terms` for ``B`` envs at once: each term is a (B,) array.

    Args: as :func:`reward_terms`, each with a leading batch axis (``actions`` and
    ``previous_actions`` (B, 4)); ``control_period`` is shared.
    """
    closeness = np.maximum(
        0.0, 1.0 - np.maximum(surface_clearance, 0.0) / weights.proximity_distance
    )
    effort = np.array([float(np.dot(action, action)) for action in actions])
    change = actions - previous_actions
    rate = change[:, 0] * change[:, 0] + change[:, 1] * change[:, 1] + change[:, 2] * change[:, 2]
    rate = rate + change[:, 3] * change[:, 3]
    batch = goal_distance.shape[0]
    return {
        "progress": weights.progress * (previous_goal_distance - goal_distance),
        "success": np.where(reached_goal, weights.success, 0.0),
        "collision": np.where(failed, -weights.collision, 0.0),
        "control_effort": -weights.control_effort * effort,
        "proximity": -weights.proximity * closeness,
        "time": np.full(batch, -weights.time),
        "speed": -weights.speed * np.abs(speed - target_speed) * control_period,
        "energy": -weights.energy * rotor_acceleration,
        "action_rate": -weights.action_rate * rate,
    }
