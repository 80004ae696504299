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
path on the true forest with the MPC's own margin. Without unknown space the safe speed
does not slow it (as in 2D).

**What its collision cost sees.** The MPC's collision cost and safe speed read the
occupied voxels within ``obstacle_radius`` (2.5 m) of the vehicle, which for the MPC
hold its lidar's returns. For the oracle they are, each step, the voxels of the true map
that an **ideal lidar at the vehicle** would fill (:func:`first_returns`): one exact beam
(on the true shapes) towards each true voxel within that radius, and the voxel that
holds the beam's first surface point. So the cost sees every surface facing the vehicle,
at the density of a map filled by returns, as the MPC's is; the voxels left out lie
behind such a surface along a beam (the far side of a trunk, the back and inner layer of
a canopy sphere's shell, the inner voxels of a thin branch's tube), where no trajectory
arrives without crossing it. Why: given every touched voxel, the cost summed 3-4 times
the points the MPC's does (a median 3,350 against 920 per step on fresh seeds
3,000,600-629), which doubled its solve time and, where a cluster of thin branches holds
the whole tubes of voxels, made staying put cheaper than the reference: the oracle
stood still in front of such a gap until the episode ran out (traced on fresh seed
3,000,608; it also timed out on 3,000,620 and 638, and no longer does on any of them:
``docs/evaluation.md``, the forest3d suite). The map itself, and so the JPS path,
stays the whole truth from the first step.

Use: after ``reset(seed)``, call ``set_forest3d(forest.scene, forest.start, forest.goal)``
with ``env.unwrapped.forest3d`` before the first ``act``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from evaluation.measurement.oracle import PrivilegedMapPilot, check_start_goal
from evaluation.measurement.shape_voxels import touched_voxels, voxel_centres
from uav_nav_gym.geometry3d import Scene, cast
from uav_nav_gym.spec import VehicleSpec

__all__ = ["OraclePilot3D", "first_returns"]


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
        # The episode's true voxels (X, Y, Z) bool, kept from the first step's map.
        self._occupied = np.zeros((0, 0, 0), dtype=bool)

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
        self._occupied = mask
        return voxel_centres(mask, grid.low, grid.resolution)

    def _cost_points(self, position: np.ndarray) -> np.ndarray:
        """The true voxels near the vehicle an ideal lidar there would fill (module
        docstring)."""
        assert self._map is not None and self._truth is not None
        grid = self._map
        points = super()._cost_points(position)
        return first_returns(
            self._truth, position, points, self._occupied, grid.low, grid.resolution
        )


def first_returns(
    scene: Scene,
    position: np.ndarray,
    points: np.ndarray,
    occupied: np.ndarray,
    low: np.ndarray,
    resolution: float,
) -> np.ndarray:
    """(K, 3) the centres of the voxels that hold the first surface point of ``scene``
    along the ray from ``position`` (3,) [m] towards each voxel centre of ``points``
    (M, 3) [m], where that point lies no farther than the centre plus half the voxel
    diagonal: the voxels an ideal lidar at ``position``, one beam towards each of those
    voxels, would fill. Only voxels of ``occupied`` (X, Y, Z) bool (the grid with corner
    ``low`` (3,) [m] and edge ``resolution`` [m]) count, since a hit on a voxel's face may
    round into its free neighbour. Each voxel once, in the order of its first beam; exact
    ray casts (:func:`uav_nav_gym.geometry3d.cast`)."""
    origin = np.asarray(position, dtype=np.float64)
    offset = np.asarray(points, dtype=np.float64).reshape(-1, 3) - origin
    distance = np.linalg.norm(offset, axis=1)
    if len(distance) == 0:
        return np.zeros((0, 3))
    # A beam needs a direction: one towards a centre at the position itself (the vehicle
    # in a voxel the truth fills) starts inside a shape or ends at once, in that voxel.
    u = np.tile([1.0, 0.0, 0.0], (len(distance), 1))
    aimed = distance > 1e-12
    u[aimed] = offset[aimed] / distance[aimed, None]
    h = float(resolution)
    half_diagonal = 0.5 * math.sqrt(3.0) * h
    ranges = cast(origin, u, float(distance.max()) + half_diagonal, scene)
    hit = ranges <= distance + half_diagonal
    corner = np.asarray(low, dtype=np.float64)
    cells = np.floor((origin + ranges[hit, None] * u[hit] - corner) / h).astype(np.int64)
    shape = np.array(occupied.shape)
    inside = np.all((cells >= 0) & (cells < shape), axis=1)
    cells = cells[inside]
    cells = cells[occupied[cells[:, 0], cells[:, 1], cells[:, 2]]]
    flat = np.ravel_multi_index(cells.T, occupied.shape)
    _, first = np.unique(flat, return_index=True)
    return corner + (cells[np.sort(first)] + 0.5) * h
