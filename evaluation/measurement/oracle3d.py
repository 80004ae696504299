"""The privileged reference pilot of ``UAVForest3D-v0``: the 3D MPC with a perfect map.

**Privileged**, like the 2D :class:`~evaluation.measurement.oracle.OraclePilot`: it reads
the true 3D forest, so it is an upper bound, not a contender, and lives on the
measurement side (``planners/`` never imports it). Tables and figures label it
privileged.

It is :class:`planners.mpc.policy.MpcPolicy` in its 3D planning mode (``planning="3d"``,
the ``mpc`` pilot of the ``forest3d`` suite), unchanged except for the oracles' shared
hook (:class:`~evaluation.measurement.oracle.PrivilegedMapPilot`): on its first step its
map is filled with every voxel the true shapes touch (capsules, spheres and the terrain,
:func:`~evaluation.measurement.shape_voxels.touched_voxels`) in the MPC's own grid (same
resolution, band from ``ground_margin`` above the floor to the ceiling, and inflation),
and the lidar is ignored afterwards. Its Jump Point Search path is therefore a global
path on the true forest with the MPC's own margin, and its collision cost sees the true
shapes. Without unknown space the safe speed does not slow it (as in 2D).

Use: after ``reset(seed)``, call ``set_forest3d(forest.scene, forest.start, forest.goal)``
with ``env.unwrapped.forest3d`` before the first ``act``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from evaluation.measurement.oracle import PrivilegedMapPilot, check_start_goal
from evaluation.measurement.shape_voxels import touched_voxels, voxel_centres
from uav_nav_gym.geometry3d import Scene
from uav_nav_gym.spec import VehicleSpec

__all__ = ["OraclePilot3D"]


class OraclePilot3D(PrivilegedMapPilot):
    """The 3D MPC flying on the true 3D forest's voxels instead of its lidar map."""

    name = "oracle"
    _setter_hint = (
        "after policy.reset(seed), call policy.set_forest3d(forest.scene, forest.start, "
        "forest.goal) with env.unwrapped.forest3d"
    )

    def __init__(self, spec: VehicleSpec, **options: Any) -> None:
        planning = options.setdefault("planning", "3d")
        if planning != "3d":
            raise ValueError(
                f"planning={planning!r} is invalid for the 3D oracle: it is the MPC's 3D "
                "mode with the true map; leave planning out (or pass '3d')."
            )
        super().__init__(spec, **options)

    def set_forest3d(self, scene: Scene, start, goal) -> None:
        """Give the episode's true 3D forest (after ``reset``, before the first ``act``).

        Args:
            scene: the true shapes and terrain (``Forest3D.scene``).
            start, goal: (3,) world frame [m] (``Forest3D.start``, ``.goal``); checked for
                shape only: the MPC takes its goal from ``obs["goal"]``.
        """
        if not isinstance(scene, Scene):
            raise ValueError(
                f"scene is a {type(scene).__name__}: expected the geometry3d.Scene of "
                "env.unwrapped.forest3d.scene."
            )
        check_start_goal(start, goal)
        self._give_truth(scene)

    def _truth_points(self, truth: Scene) -> np.ndarray:
        """The centre of every voxel of the MPC's grid that a true shape touches."""
        assert self._map is not None
        grid = self._map
        mask = touched_voxels(truth, grid.low, grid.shape, grid.resolution)
        return voxel_centres(mask, grid.low, grid.resolution)
