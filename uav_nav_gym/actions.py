"""The one map between the normalised action and the physical attitude/thrust command.

Action: ``Box(-1, 1, (4,), float32)`` = [collective thrust, roll, pitch, yaw rate].

- thrust: ``T = m g + a0 * (max_thrust - m g)`` [N], so 0 is hover, linear and symmetric;
- roll, pitch: ``a1 * max_tilt``, ``a2 * max_tilt`` [rad], Euler ZYX angles (roll about
  body x, pitch about body y; positive pitch tilts the nose down and accelerates +x);
- yaw rate: ``a3 * max_yaw_rate`` [rad/s] about world z.

Out-of-range actions are clipped to [-1, 1] before the map is applied.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from uav_nav_gym.config import VehicleConfig

ACTION_DIM = 4
ACTION_NAMES: tuple[str, ...] = ("thrust", "roll", "pitch", "yaw_rate")


class AttitudeCommand(NamedTuple):
    """A physical command: thrust [N], roll [rad], pitch [rad], yaw rate [rad/s]."""

    thrust: float
    roll: float
    pitch: float
    yaw_rate: float


def validate_action(action: object) -> np.ndarray:
    """``action`` as a (4,) float64 array, clipped to [-1, 1].

    Raises:
        ValueError: wrong shape, or a NaN/inf entry (the message names the indices).
    """
    array = np.asarray(action, dtype=np.float64)
    if array.shape == (ACTION_DIM,):
        values = array.tolist()
        # NaN fails both comparisons, so only finite values take this fast path.
        if all(-1.0 <= v <= 1.0 for v in values):
            return array
        if all(math.isfinite(v) for v in values):
            return np.array([min(max(v, -1.0), 1.0) for v in values])
    if array.shape != (ACTION_DIM,):
        raise ValueError(
            f"action has shape {array.shape}, expected ({ACTION_DIM},) = "
            f"[{', '.join(ACTION_NAMES)}] in [-1, 1]; reshape or index your policy output."
        )
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        names = [f"{i} ({ACTION_NAMES[i]})" for i in bad]
        raise ValueError(
            f"action has non-finite entries at indices {', '.join(names)}: {array.tolist()}; "
            "the env state was left unchanged."
        )
    return np.clip(array, -1.0, 1.0)


def action_to_command(action: np.ndarray, vehicle: VehicleConfig) -> AttitudeCommand:
    """Physical command of a (4,) normalised action (clipped to [-1, 1] first)."""
    thrust, roll, pitch, yaw_rate = (min(max(v, -1.0), 1.0) for v in np.asarray(action).tolist())
    hover = vehicle.mass * vehicle.gravity
    return AttitudeCommand(
        thrust=hover + thrust * (vehicle.max_thrust - hover),
        roll=roll * vehicle.max_tilt,
        pitch=pitch * vehicle.max_tilt,
        yaw_rate=yaw_rate * vehicle.max_yaw_rate,
    )


def actions_to_commands(actions: np.ndarray, vehicle: VehicleConfig) -> np.ndarray:
    """(B, 4) [thrust N, roll rad, pitch rad, yaw rate rad/s] of (B, 4) finite actions.

    :func:`action_to_command` for a batch, with the same operations in the same order, so
    row b equals ``action_to_command(actions[b], vehicle)`` exactly. Clips to [-1, 1].
    """
    clipped = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
    hover = vehicle.mass * vehicle.gravity
    commands = np.empty_like(clipped)
    commands[:, 0] = hover + clipped[:, 0] * (vehicle.max_thrust - hover)
    commands[:, 1] = clipped[:, 1] * vehicle.max_tilt
    commands[:, 2] = clipped[:, 2] * vehicle.max_tilt
    commands[:, 3] = clipped[:, 3] * vehicle.max_yaw_rate
    return commands


def command_to_action(command: AttitudeCommand, vehicle: VehicleConfig) -> np.ndarray:
    """(4,) float32 normalised action of a physical command, saturated to [-1, 1]."""
    hover = vehicle.hover_thrust
    raw = np.array(
        [
            (command.thrust - hover) / (vehicle.max_thrust - hover),
            command.roll / vehicle.max_tilt,
            command.pitch / vehicle.max_tilt,
            command.yaw_rate / vehicle.max_yaw_rate,
        ],
        dtype=np.float64,
    )
    return np.clip(raw, -1.0, 1.0).astype(np.float32)
