"""uav_nav_gym: a Gymnasium drone-navigation benchmark with lidar, ``UAVForest-v0``.

``import uav_nav_gym`` registers ``UAVForest-v0`` and ``UAVForest3D-v0`` (the same env
class in the 3D world, :func:`uav_nav_gym.env.make_forest3d`; string entry points, so
``gym.make("uav_nav_gym:UAVForest-v0")`` works too).
"""

from __future__ import annotations

from importlib import metadata as _metadata

from gymnasium.envs.registration import register, registry

from uav_nav_gym.config import (
    EnvConfig,
    Forest3DConfig,
    ForestConfig,
    LidarConfig,
    RewardConfig,
    VehicleConfig,
    preset,
)
from uav_nav_gym.spec import VehicleSpec

ENV_ID = "UAVForest-v0"
ENV_ID_3D = "UAVForest3D-v0"

# The env enforces its own time limit (config.time_limit) and reports it as truncation.
if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="uav_nav_gym.env:UAVForestEnv")
if ENV_ID_3D not in registry:
    register(id=ENV_ID_3D, entry_point="uav_nav_gym.env:make_forest3d")

__all__ = [
    "ENV_ID",
    "ENV_ID_3D",
    "EnvConfig",
    "Forest3DConfig",
    "ForestConfig",
    "LidarConfig",
    "RewardConfig",
    "VehicleConfig",
    "VehicleSpec",
    "preset",
]
try:
    # One source for the version: pyproject.toml, as installed (editable or from the wheel).
    __version__ = _metadata.version("uav-nav-gym")
except _metadata.PackageNotFoundError:  # run from a source tree that was never installed
    __version__ = "unknown"
