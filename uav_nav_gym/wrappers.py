"""Observation wrappers for learners: the compact lidar view of ``UAVForest-v0``.

:class:`CompactObservation` turns the env's public ``Dict`` observation (a 1,440-point
cloud + hit flags, 23 KB) into what a learner wants (5.8 KB): the scan as a range image
and the vehicle state in the *yaw frame* (the world frame rotated about z by the
vehicle's yaw, so "ahead" is lidar azimuth 0 and the goal's direction does not depend on
where the course points).

Why a wrapper and not an ``EnvConfig`` option: it reads only the public observation and
the lidar geometry of the public :class:`~uav_nav_gym.spec.VehicleSpec`, so whatever the
env does to its observation (lidar noise, dropout, later sensor faults or wind) reaches
the compact view unchanged, the env card keeps one observation that every pilot shares,
and SB3 and rl-zoo3 take it as an ordinary ``env_wrapper``. Keys the wrapper does not
know (added by a later env version) are passed through unchanged.

Compact observation (a ``Dict`` of float32 ``Box``es with finite bounds):

| key | shape | frame, unit |
|---|---|---|
| ``lidar`` | (C * B,) or (C, B) | range per beam [m], no return = ``max_range`` (below) |
| ``goal`` | (3,) | goal minus position, yaw frame [m] |
| ``velocity`` | (3,) | velocity, yaw frame [m/s] |
| ``up`` | (3,) | world up in body components (roll and pitch; (0, 0, 1) when level) |
| ``heading`` | (2,) | (cos yaw, sin yaw) of body x in the world frame |
| ``position`` | (3,) | world [m], as in the env (the flight volume is the geofence) |
| ``target_speed`` | (1,) | commanded cruise speed [m/s], as in the env |

``C`` = lidar channels, ``B`` = azimuth bins (16 x 90 by default); beam ``(c, b)`` is
ring ``c`` (elevation, lowest first) at azimuth ``360 b / B`` deg counter-clockwise from
body x, the env's beam ``i = c * B + b``. The ``lidar`` layout
is flat by default (row-major, so ``lidar.reshape(C, B)`` is the image), because
stable-baselines3's env checker warns about every 2-D ``Box``; ``lidar_layout="image"``
gives the (C, B) array (Gymnasium's checker passes; SB3's prints its "unconventional
shape" note, as it does for the raw env's ``points``).

:func:`compact_observation_batch` computes the view of a vector env's whole batch at once
(for :class:`uav_nav_gym.zoo.batched.BatchedSteps`); the state includes the task's
commanded speed ``target_speed``, passed through from the env's observation.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from uav_nav_gym.config import LidarConfig

__all__ = [
    "CompactObservation",
    "compact_observation",
    "compact_observation_batch",
    "observation_bytes",
    "range_image",
    "yaw_frame_state",
]

LidarLayout = Literal["flat", "image"]
# Keys of the env's observation that the compact view replaces (all others pass through).
_CONSUMED = ("points", "hits", "position", "velocity", "attitude", "goal")


def range_image(points: np.ndarray, hits: np.ndarray, lidar: LidarConfig) -> np.ndarray:
    """The scan as a (channels, azimuth_bins) float32 range image [m].

    Args:
        points: (N, 3) lidar returns, body frame [m] (``obs["points"]``).
        hits: (N,) 1.0 for a return (``obs["hits"]``); beam ``i = channel * bins + bin``.
        lidar: the lidar geometry (``env.unwrapped.vehicle_spec.lidar``).

    Returns:
        (channels, azimuth_bins) float32 in [0, max_range]; a beam without a return reads
        ``max_range``, so "nothing seen" and "far" are the same number.
    """
    ranges = np.sqrt(np.einsum("ij,ij->i", points, points, dtype=np.float32))
    ranges = np.where(hits > 0.5, np.minimum(ranges, lidar.max_range), lidar.max_range)
    return ranges.astype(np.float32, copy=False).reshape(lidar.channels, lidar.azimuth_bins)


def yaw_frame_state(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Goal offset and velocity in the yaw frame, world up in the body frame, heading.

    Args:
        obs: the env's observation (``position``, ``velocity``, ``goal`` world frame,
            ``attitude`` quaternion (w, x, y, z) world from body).

    Returns:
        ``goal`` (3,) [m], ``velocity`` (3,) [m/s], ``up`` (3,), ``heading`` (2,),
        float64 (the wrapper rounds to float32 after clipping to its bounds).
    """
    w, x, y, z = (float(v) for v in obs["attitude"])
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    cos, sin = math.cos(yaw), math.sin(yaw)
    offset = obs["goal"].astype(np.float64) - obs["position"]
    velocity = obs["velocity"].astype(np.float64)
    # The third row of the rotation matrix: world z expressed in body axes.
    up = np.array([2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)])
    return {
        "goal": np.array(
            [cos * offset[0] + sin * offset[1], -sin * offset[0] + cos * offset[1], offset[2]]
        ),
        "velocity": np.array(
            [
                cos * velocity[0] + sin * velocity[1],
                -sin * velocity[0] + cos * velocity[1],
                velocity[2],
            ]
        ),
        "up": up,
        "heading": np.array([cos, sin]),
    }


def compact_observation(
    obs: dict[str, np.ndarray], lidar: LidarConfig, lidar_layout: LidarLayout = "flat"
) -> dict[str, np.ndarray]:
    """The compact view of one env observation, without an env (for a pilot's ``act``).

    Args:
        obs: the env's observation (a pilot's ``obs``).
        lidar: the lidar geometry (``spec.lidar`` of the pilot's ``VehicleSpec``).
        lidar_layout: ``"flat"`` or ``"image"`` (:class:`CompactObservation`).

    Returns:
        The keys of the module docstring, float32, plus any key of ``obs`` it does not
        consume, unchanged. Unlike the wrapper it does not clip to the space's bounds
        (a vehicle inside the flight volume is always inside them).
    """
    image = range_image(obs["points"], obs["hits"], lidar)
    out = {"lidar": image.reshape(-1) if lidar_layout == "flat" else image}
    for key, value in yaw_frame_state(obs).items():
        out[key] = value.astype(np.float32)
    out["position"] = obs["position"]
    for key, value in obs.items():
        if key not in _CONSUMED:
            out[key] = value
    return out


def compact_observation_batch(
    obs: dict[str, np.ndarray], space: spaces.Dict, lidar: LidarConfig
) -> dict[str, np.ndarray]:
    """The compact view of ``B`` env observations at once (a vector env's batch).

    Args:
        obs: the env's keys with a leading batch axis (``points`` (B, N, 3), ``hits``
            (B, N), ``attitude`` (B, 4), ...), as SB3's ``VecEnv`` returns them.
        space: the compact observation space (``CompactObservation.observation_space``);
            its ``lidar`` shape gives the layout, its bounds the clipping.
        lidar: the lidar geometry.

    Returns:
        What :class:`CompactObservation` returns for each row, with the batch axis first
        (the same float32 values up to the last bit of the trigonometry).
    """
    points = obs["points"]
    batch = points.shape[0]
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    ranges = np.sqrt(x * x + y * y + z * z)  # float32, as range_image's einsum
    ranges = np.where(obs["hits"] > 0.5, np.minimum(ranges, lidar.max_range), lidar.max_range)
    out = {"lidar": ranges.astype(np.float32, copy=False).reshape(batch, *space["lidar"].shape)}
    q = obs["attitude"].astype(np.float64)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    cos, sin = np.cos(yaw), np.sin(yaw)
    offset = obs["goal"].astype(np.float64) - obs["position"]
    velocity = obs["velocity"].astype(np.float64)
    state = {
        "goal": np.stack(
            [
                cos * offset[:, 0] + sin * offset[:, 1],
                -sin * offset[:, 0] + cos * offset[:, 1],
                offset[:, 2],
            ],
            axis=1,
        ),
        "velocity": np.stack(
            [
                cos * velocity[:, 0] + sin * velocity[:, 1],
                -sin * velocity[:, 0] + cos * velocity[:, 1],
                velocity[:, 2],
            ],
            axis=1,
        ),
        "up": np.stack(
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)], axis=1
        ),
        "heading": np.stack([cos, sin], axis=1),
    }
    for key, value in state.items():
        box = space[key]
        out[key] = np.minimum(np.maximum(value.astype(np.float32), box.low), box.high)
    for key, value in obs.items():
        if key not in _CONSUMED or key == "position":
            out[key] = value
    return out


def observation_bytes(space: spaces.Dict) -> int:
    """Bytes one observation of ``space`` (a ``Dict`` of ``Box``es) occupies in memory."""
    return int(sum(np.prod(box.shape) * np.dtype(box.dtype).itemsize for box in space.values()))


class CompactObservation(
    gym.ObservationWrapper[dict[str, np.ndarray], np.ndarray, Any],
    gym.utils.RecordConstructorArgs,
):
    """The compact view of the module docstring, from the env's public observation.

    Args:
        env: ``UAVForest-v0`` (possibly wrapped); its ``unwrapped.vehicle_spec.lidar``
            gives the beam geometry.
        lidar_layout: ``"flat"`` (C * B,) (both env checkers pass without warnings) or
            ``"image"`` (C, B).

    Raises:
        ValueError: for an unknown layout, or an env without the observation keys or the
            vehicle spec of ``UAVForest-v0``.
    """

    def __init__(self, env: gym.Env, lidar_layout: LidarLayout = "flat") -> None:
        # Recorded so that env.spec (and Gymnasium's checker) can rebuild the wrapped env.
        gym.utils.RecordConstructorArgs.__init__(self, lidar_layout=lidar_layout)
        gym.ObservationWrapper.__init__(self, env)
        if lidar_layout not in ("flat", "image"):
            raise ValueError(
                f"lidar_layout={lidar_layout!r} is not valid: use 'flat' (C * B,) or "
                "'image' (C, B)."
            )
        source = env.observation_space
        missing = [
            k for k in _CONSUMED if not isinstance(source, spaces.Dict) or k not in source.spaces
        ]
        spec = getattr(env.unwrapped, "vehicle_spec", None)
        if missing or spec is None:
            raise ValueError(
                f"CompactObservation wraps UAVForest-v0: the env lacks observation keys "
                f"{missing} or unwrapped.vehicle_spec; wrap gym.make('UAVForest-v0') (before "
                "any wrapper that changes its observation)."
            )
        self.lidar: LidarConfig = spec.lidar
        self.lidar_layout = lidar_layout
        self._passthrough = [k for k in source.spaces if k not in _CONSUMED]
        channels, bins = self.lidar.channels, self.lidar.azimuth_bins
        shape = (channels * bins,) if lidar_layout == "flat" else (channels, bins)
        position = source["position"]
        goal = source["goal"]
        # Any goal minus any position; a rotation about z mixes x and y, so both
        # horizontal components share the horizontal reach.
        reach = np.maximum(np.abs(goal.high - position.low), np.abs(goal.low - position.high))
        horizontal = float(np.hypot(reach[0], reach[1]))
        goal_bound = np.array([horizontal, horizontal, reach[2]], dtype=np.float32)
        speed = np.abs(source["velocity"].high).astype(np.float64)
        speed_h = float(np.hypot(speed[0], speed[1]))
        velocity_bound = np.array([speed_h, speed_h, speed[2]], dtype=np.float32)
        compact: dict[str, spaces.Space] = {
            "lidar": spaces.Box(0.0, self.lidar.max_range, shape=shape, dtype=np.float32),
            "goal": spaces.Box(-goal_bound, goal_bound, dtype=np.float32),
            "velocity": spaces.Box(-velocity_bound, velocity_bound, dtype=np.float32),
            "up": spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32),
            "heading": spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32),
            "position": position,
        }
        for key in self._passthrough:
            compact[key] = source[key]
        self.observation_space = spaces.Dict(compact)

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The compact view of one env observation (keys of the module docstring)."""
        out = compact_observation(observation, self.lidar, self.lidar_layout)
        for key in ("goal", "velocity", "up", "heading"):
            # Rounding (up, heading) or an extreme state could step just outside the Box;
            # minimum/maximum: np.clip's overhead is larger on 3-vectors.
            box = self.observation_space[key]
            out[key] = np.minimum(np.maximum(out[key], box.low), box.high)
        return out
