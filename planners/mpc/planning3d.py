"""The MPC's 3D planning mode (``make_policy("mpc", spec, planning="3d")``).

In the default column mode (:mod:`planners.mpc.policy`) an occupied voxel blocks its whole
(X, Y) column and the path is planned at one altitude: right for the 2.5D forest of
``UAVForest-v0`` (vertical trunks above the flight band), whose lidar sees only a band of
each trunk. In a forest that needs three dimensions (``UAVForest3D-v0``: leaning trunks,
branches, canopy, bushes, logs and terrain) the column mode blocks every column a branch
overhangs and every one the terrain rises into. The 3D mode plans on the voxels
themselves:

- the map spans the whole flight band (from ``ground_margin`` above the floor to the
  ceiling), and the terrain's returns are obstacles like any other;
- Jump Point Search runs on the inflated 3D grid (:attr:`VoxelMap.inflated`, with the
  layers within the inflated radius of the flight volume's floor and ceiling blocked:
  :func:`floor_and_ceiling_blocked`), from the nearest free voxel to the vehicle to the
  nearest free voxel to the goal, and keeps each waypoint's altitude;
- the path check, the safe speed's free distance and its look along the velocity sample
  the path and the velocity line in 3D (:func:`sample_polyline3d`, :func:`sample_ray3d`)
  and read voxel states (:meth:`VoxelMap.voxel_states`) instead of column states;
- the collision cost measures 3D distances to the observed voxels
  (``obstacle_shape="point"``, the paper's).

Unknown space is crossed by the search (as in the column mode); the safe speed keeps the
vehicle able to stop before the first voxel along its path that the map has never seen.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.ndimage import distance_transform_edt

__all__ = [
    "PLANNING_MODES",
    "clear_along_velocity",
    "floor_and_ceiling_blocked",
    "nearest_free_cell",
    "obstacle_ahead",
    "sample_polyline3d",
    "sample_ray3d",
]

PLANNING_MODES: tuple[str, ...] = ("columns", "3d")
"""The MPC's planning modes: on occupied (X, Y) columns at one altitude, or in 3D."""


def floor_and_ceiling_blocked(
    voxels, spec, clearance: float, ground_margin: float = 0.0
) -> np.ndarray:
    """(X, Y, Z) bool: the map's inflated voxels, and every layer whose centres lie less
    than ``clearance`` [m] above ``ground_margin`` over the flight volume's floor, or less
    than ``clearance`` below its ceiling (``spec.flight_volume_low/high``). The map leaves
    out the returns below ``ground_margin`` (the ground), so terrain lower than that is
    not in it: the search keeps the inflated radius above that height."""
    grid = np.array(voxels.inflated)
    centres = voxels.low[2] + (np.arange(voxels.shape[2]) + 0.5) * voxels.resolution
    near = (centres < spec.flight_volume_low[2] + ground_margin + clearance) | (
        centres > spec.flight_volume_high[2] - clearance
    )
    grid[:, :, near] = True
    return grid


def nearest_free_cell(blocked: np.ndarray, cell) -> tuple[int, int, int] | None:
    """``cell`` (i, j, k) if it is free in ``blocked`` (X, Y, Z) bool, else the nearest
    free cell in 3D (Euclidean, scipy's exact distance transform); None if none is."""
    i, j, k = (int(v) for v in cell)
    if not blocked[i, j, k]:
        return i, j, k
    if blocked.all():
        return None
    _, nearest = distance_transform_edt(blocked, return_indices=True)
    return int(nearest[0][i, j, k]), int(nearest[1][i, j, k]), int(nearest[2][i, j, k])


@njit(cache=True)
def sample_polyline3d(path, cumulative, start, end, step):
    """(K,) offsets ``0, step, 2 step, ...`` below ``end - start`` [m] and the (K, 3)
    points of the polyline ``path`` (M, 3) at arc lengths ``start + offsets``
    (``cumulative`` (M,) its increasing 3D arc length at each vertex)."""
    span = max(end - start, 0.0)
    count = max(math.ceil(span / step), 0)
    offsets = np.empty(count)
    samples = np.empty((count, 3))
    segment = 0
    last = path.shape[0] - 1
    for n in range(count):
        offsets[n] = n * step
        at = start + offsets[n]
        while segment < last - 1 and cumulative[segment + 1] < at:
            segment += 1
        a, b = cumulative[segment], cumulative[segment + 1]
        f = 0.0 if b <= a else min(max((at - a) / (b - a), 0.0), 1.0)
        for axis in range(3):
            samples[n, axis] = path[segment, axis] + f * (
                path[segment + 1, axis] - path[segment, axis]
            )
    return offsets, samples


@njit(cache=True)
def sample_ray3d(origin, direction, length, step):
    """(K,) offsets below ``length`` [m] every ``step`` and the (K, 3) points
    ``origin + offset * direction`` [m] (``direction`` a (3,) unit vector)."""
    count = max(math.ceil(length / step), 0)
    offsets = np.empty(count)
    samples = np.empty((count, 3))
    for n in range(count):
        offsets[n] = n * step
        for axis in range(3):
            samples[n, axis] = origin[axis] + offsets[n] * direction[axis]
    return offsets, samples


def clear_along_velocity(
    position: np.ndarray, velocity: np.ndarray, obstacles: np.ndarray, reach: float
) -> float:
    """Distance [m] the vehicle can move straight along its velocity before a sphere of
    ``reach`` [m] around it touches one of the observed voxel centres ``obstacles`` (M, 3)
    [m]; inf if none does or the vehicle is all but still (below 0.1 m/s)."""
    speed = float(np.linalg.norm(velocity))
    if speed < 0.1 or len(obstacles) == 0:
        return math.inf
    heading = np.asarray(velocity, dtype=np.float64) / speed
    offset = obstacles - position
    along = offset @ heading
    across2 = np.einsum("ij,ij->i", offset, offset) - along**2
    hit = (along > 0.0) & (across2 < reach**2)
    if not hit.any():
        return math.inf
    return float(np.min(along[hit] - np.sqrt(reach**2 - across2[hit])))


def obstacle_ahead(
    position: np.ndarray, velocity: np.ndarray, obstacles: np.ndarray, max_range: float
) -> bool:
    """Whether an observed voxel lies within ``max_range`` [m] of the vehicle in the
    half-space its velocity points into."""
    if len(obstacles) == 0:
        return False
    offset = obstacles - position
    near = np.einsum("ij,ij->i", offset, offset) < max_range**2
    return bool(np.any(near & (offset @ np.asarray(velocity, dtype=np.float64) >= 0.0)))
