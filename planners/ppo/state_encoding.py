"""The state part of the PPO's observation encoding, shared by the 2D and 3D encodings
(:mod:`planners.ppo.features`, :mod:`planners.ppo.features3d`), and the batch driver both
encoders run their compiled kernel through.

The state part (``position``, ``velocity``, ``goal`` world frame; ``attitude`` (w, x, y, z)
world-from-body): the goal direction and clipped distance and the velocity, rotated into
the yaw frame (world rotated by the vehicle's yaw, so "ahead" matches lidar azimuth 0),
plus ``up_B`` (world up in body components: roll and pitch), the position within the
flight volume (the geofence) and the heading's cosine and sine: :data:`STATE_INPUTS`
numbers, plus the commanded speed in ``VELOCITY_SCALE`` units when the observation space
has ``target_speed``, plus the pilot's memory (:mod:`planners.ppo.memory`, 7 numbers) when
it has ``previous_action`` and ``velocity_change``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numba import njit

STATE_INPUTS = 15
# Where the yaw-frame velocity sits in the state part (after goal direction and distance).
VELOCITY_ENTRIES = slice(4, 7)
# Where the heading's cosine sits in the state part (its sine next).
YAW_COSINE_ENTRY = 13
GOAL_DISTANCE_SCALE = 10.0  # m; distances beyond this all read as "far"
VELOCITY_SCALE = 3.0  # m/s; about twice the cruise speed of the classical planners
VELOCITY_CLIP = 3.0  # in VELOCITY_SCALE units
VOLUME_CLIP = 1.5  # in half-extents of the flight volume


@njit(cache=True, inline="always")
def up_in_body(attitude: np.ndarray, b: int) -> tuple[float, float, float]:
    """World up in body components, ``up_B`` (3 floats), of sample ``b``'s ``attitude``
    (B, 4) (w, x, y, z) world-from-body: the third row of its rotation matrix."""
    w, x, y, z = attitude[b, 0], attitude[b, 1], attitude[b, 2], attitude[b, 3]
    return 2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)


@njit(cache=True)
def encode_state(
    b: int,
    position: np.ndarray,
    velocity: np.ndarray,
    attitude: np.ndarray,
    goal: np.ndarray,
    target_speed: np.ndarray,
    settings: Any,
    row: np.ndarray,
) -> None:
    """The state part of sample ``b`` (the module docstring: 15 numbers, 16 with the speed)
    written into ``row``; shared by the 2D and 3D encodings
    (:mod:`planners.ppo.features3d`). ``settings`` has the fields ``speed_input``,
    ``volume_centre`` and ``volume_half`` of :class:`planners.ppo.features.EncoderSettings`."""
    speed_input = settings.speed_input
    volume_centre, volume_half = settings.volume_centre, settings.volume_half
    w, x, y, z = attitude[b, 0], attitude[b, 1], attitude[b, 2], attitude[b, 3]
    up0, up1, up2 = up_in_body(attitude, b)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    cos, sin = math.cos(yaw), math.sin(yaw)
    ox = goal[b, 0] - position[b, 0]
    oy = goal[b, 1] - position[b, 1]
    oz = goal[b, 2] - position[b, 2]
    fx, fy = cos * ox + sin * oy, -sin * ox + cos * oy
    distance = math.sqrt(fx * fx + fy * fy + oz * oz)
    inverse = 1.0 / max(distance, 1e-6)
    vx, vy, vz = velocity[b, 0], velocity[b, 1], velocity[b, 2]
    row[0], row[1], row[2] = fx * inverse, fy * inverse, oz * inverse
    row[3] = min(distance / GOAL_DISTANCE_SCALE, 1.0)
    row[4] = cos * vx + sin * vy
    row[5] = -sin * vx + cos * vy
    row[6] = vz
    for j in range(4, 7):
        row[j] = min(max(row[j] / VELOCITY_SCALE, -VELOCITY_CLIP), VELOCITY_CLIP)
    row[7], row[8], row[9] = up0, up1, up2
    for j in range(3):
        scaled = (position[b, j] - volume_centre[j]) / volume_half[j]
        row[10 + j] = min(max(scaled, -VOLUME_CLIP), VOLUME_CLIP)
    row[13], row[14] = cos, sin
    if speed_input:
        row[15] = target_speed[b, 0] / VELOCITY_SCALE


def encode_batch(
    kernel: Any, observations: Mapping[str, np.ndarray], settings: Any, size: int
) -> np.ndarray:
    """(B, size) float32: ``kernel`` (the 2D or the 3D encoding's kernel) run on the
    batch's arrays as float32, the commanded speed zeros when ``settings.speed_input`` is
    off (the kernel then does not read it)."""
    arrays = [
        np.ascontiguousarray(observations[key], dtype=np.float32)
        for key in ("points", "hits", "position", "velocity", "attitude", "goal")
    ]
    batch = arrays[1].shape[0]
    if settings.speed_input:
        speed = np.ascontiguousarray(observations["target_speed"], dtype=np.float32)
    else:
        speed = np.zeros((batch, 1), dtype=np.float32)
    out = np.empty((batch, size), dtype=np.float32)
    kernel(*arrays, speed.reshape(batch, 1), settings, out)
    return out
