"""The privileged reference pilot ``oracle``: the MPC with a perfect map (measurement side).

**Privileged**: it reads the true forest, so it is not a pilot a user could submit; it
is an upper bound that separates what perception costs from what control costs. The
gap between it and the MPC is what the MPC's lidar map costs; the gap between it and
100% is what the MPC's own optimisation and controller cost. Tables and figures label
it privileged (:attr:`OraclePilot.privileged`). It lives in ``evaluation/`` because it
reads ground truth; ``planners/`` never imports it.

It is :class:`planners.mpc.policy.MpcPolicy` unchanged (same options, optimisation,
controller and commanded speed from ``obs["target_speed"]``, whatever the MPC does with
them), except for one hook, ``_map_points`` (:class:`PrivilegedMapPilot`): the MPC maps
the lidar returns of each step; the oracle, on its first step, maps the surface of every
true trunk instead (the ring of voxels a lidar looking from every side would fill, in the
MPC's own grid: same resolution, altitude band and inflation margin) and then ignores the
lidar. So its Jump
Point Search path is a global path on the true forest with the MPC's own margin, and
its collision cost sees the true trunks near it. It has no unknown space, so the MPC's
safe speed (which slows where the lidar map has not seen) does not apply to it: the gap
to the MPC also holds what not seeing far enough costs in speed.

Use: after ``reset(seed)``, call ``set_forest(trees, start, goal)`` with the episode's
true forest (``env.unwrapped.forest``) before the first ``act``; acting without it
raises ``RuntimeError``.

The hook is :class:`PrivilegedMapPilot`, which the 3D world's oracle shares
(:class:`evaluation.measurement.oracle3d.OraclePilot3D`: the MPC's 3D mode on the voxels
the true capsules, spheres and terrain touch); each oracle only says which points of the
truth fill the map (:meth:`PrivilegedMapPilot._truth_points`) and how it is handed over.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from planners.base import Observation
from planners.mpc.policy import MpcPolicy
from uav_nav_gym.spec import VehicleSpec

__all__ = ["OraclePilot", "PrivilegedMapPilot", "check_start_goal", "trunk_surface_points"]


class PrivilegedMapPilot(MpcPolicy):
    """The MPC whose map is filled once from ground truth instead of its lidar (privileged).

    The hook shared by the oracles of both worlds: after ``reset``, the evaluation hands
    the episode's true world to the subclass's setter, which stores it with
    :meth:`_give_truth`; on the first ``act`` :meth:`_map_points` returns
    :meth:`_truth_points` (points on the true shapes, in the MPC's own grid) and nothing
    afterwards, so the lidar is ignored. Acting before the world was given raises
    ``RuntimeError`` naming the setter (:attr:`_setter_hint`).
    """

    privileged = True
    _setter_hint = "call the oracle's setter with the episode's true world after reset"

    def __init__(self, spec: VehicleSpec, **options: Any) -> None:
        super().__init__(spec, **options)
        self._truth: Any = None
        self._mapped = False

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        # The world belongs to one episode: the next one must be given its own.
        self._truth = None
        self._mapped = False

    def _give_truth(self, truth: Any) -> None:
        """Keep the episode's (validated) true world for the first step's map."""
        self._truth = truth
        self._mapped = False

    def act(self, obs: Observation) -> np.ndarray:
        if self._truth is None:
            raise RuntimeError(
                f"{type(self).__name__}.act before the true world was given: the oracle "
                f"flies on the true map; {self._setter_hint}."
            )
        return super().act(obs)

    def _map_points(self, obs: Observation, position: np.ndarray) -> np.ndarray:
        """The true shapes' points on the first step, nothing (no lidar) afterwards."""
        if self._mapped:
            return np.zeros((0, 3))
        self._mapped = True
        assert self._map is not None and self._truth is not None
        return self._truth_points(self._truth)

    def _truth_points(self, truth: Any) -> np.ndarray:
        """(K, 3) world-frame points [m] whose voxels of ``self._map`` are occupied."""
        raise NotImplementedError


class OraclePilot(PrivilegedMapPilot):
    """The MPC flying on the true forest's map instead of its lidar map (privileged)."""

    name = "oracle"
    _setter_hint = (
        "after policy.reset(seed), call policy.set_forest(forest.trees, forest.start, "
        "forest.goal) with env.unwrapped.forest"
    )

    def set_forest(self, trees, start, goal) -> None:
        """Give the episode's true forest (call after ``reset``, before the first ``act``).

        Args:
            trees: (N, 4) ``[x, y, radius, height]`` world frame [m] (``Forest.trees``).
            start, goal: (3,) world frame [m] (``Forest.start``, ``Forest.goal``); checked
                for shape only: the MPC takes its goal from ``obs["goal"]``.
        """
        arr = np.asarray(trees, dtype=np.float64)
        if arr.size == 0:
            arr = np.zeros((0, 4))
        if arr.ndim != 2 or arr.shape[1] != 4 or not np.all(np.isfinite(arr)):
            raise ValueError(
                f"trees has shape {arr.shape}: expected finite (N, 4) rows [x, y, radius, "
                "height] in metres (env.unwrapped.forest.trees)."
            )
        check_start_goal(start, goal)
        self._give_truth(arr.copy())

    def _truth_points(self, truth: np.ndarray) -> np.ndarray:
        assert self._map is not None
        return trunk_surface_points(truth, self._map.low, self._map.upper, self._map.resolution)


def check_start_goal(start, goal) -> None:
    """Raise ``ValueError`` unless ``start`` and ``goal`` are 3 finite numbers [m] each."""
    for name, value in (("start", start), ("goal", goal)):
        p = np.asarray(value, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"{name}={value!r} is invalid: expected 3 finite numbers [m].")


def trunk_surface_points(
    trees: np.ndarray, low: np.ndarray, high: np.ndarray, resolution: float
) -> np.ndarray:
    """(K, 3) points on the trunks' surfaces, one in every voxel the surface crosses.

    For each trunk, points around its circle at most ``resolution / 4`` apart, at the
    centre height of every voxel layer of ``[low[2], high[2])`` that the trunk reaches
    (the top layer at the trunk's height if it ends inside it). Trunks entirely outside
    the grid's layers give no point; points outside the grid horizontally are left to
    the map to ignore.

    Args:
        trees: (N, 4) ``[x, y, radius, height]`` world frame [m].
        low, high: (3,) the grid's corners [m] (``VoxelMap.low``, ``VoxelMap.upper``).
        resolution: the grid's cell edge [m].
    """
    layers = round(float(high[2] - low[2]) / resolution)
    bottoms = low[2] + np.arange(layers) * resolution
    chunks = []
    for x, y, radius, height in trees:
        reached = bottoms < height
        if not reached.any():
            continue
        z = np.minimum(bottoms[reached] + resolution / 2, height)
        count = max(8, math.ceil(2 * math.pi * radius / (resolution / 4)))
        angle = 2 * math.pi * np.arange(count) / count
        ring = np.column_stack([x + radius * np.cos(angle), y + radius * np.sin(angle)])
        chunks.append(np.column_stack([np.repeat(ring, len(z), axis=0), np.tile(z, count)]))
    return np.concatenate(chunks) if chunks else np.zeros((0, 3))
