"""Which voxels of a grid the true 3D shapes touch (measurement side: reads ground truth).

For a :class:`uav_nav_gym.geometry3d.Scene` (capsules, spheres, heightfield terrain) and
an axis-aligned grid of cubic voxels, :func:`touched_voxels` marks every voxel that a
shape's **surface** touches: the closed voxel cube holds a point of the closed shape and
a point outside it (for the terrain: a point on or below the surface and one above it).
That is what a lidar looking from every side would fill, as the 2D oracle maps the ring
of each trunk: a shape's interior (a canopy sphere's 30,000 voxels, the ground under its
surface) is never seen and would only slow the MPC's collision cost. The privileged 3D
oracle (:mod:`evaluation.measurement.oracle3d`) fills the MPC's map with them.

Each test is exact up to floating point, not sampled. A voxel is touched when the
distance from the shape's core (a sphere's centre, a capsule's axis segment) to the
cube is at most ``radius`` and the farthest point of the cube lies beyond ``radius``:

- **sphere**: the squared distance from its centre to the cube (per axis, how far the
  centre lies outside the cube's interval) against ``radius**2``; the farthest point of
  the cube is a corner;
- **capsule**: the distance from its axis segment to the cube. Along the segment,
  ``f(t) = dist(p0 + t (p1 - p0), cube)`` is convex in ``t`` (the distance to a convex
  set, along a line), so a golden-section search finds its minimum; it is needed only
  for the voxels whose centre's distance to the segment lies within half a voxel
  diagonal of ``radius`` (the others are decided by the centre alone, since the distance
  is 1-Lipschitz). The distance to the segment is convex, so its maximum over the cube is
  at a corner;
- **terrain**: a voxel touches the surface when its bottom lies at or below the
  terrain's highest point over its footprint and its top at or above the lowest. The
  terrain is continuous and piecewise planar (:mod:`uav_nav_gym.geometry3d`: each cell
  split along the diagonal from vertex ``(i, j)`` to ``(i + 1, j + 1)``), so both are
  attained at vertices of the footprint cut by the triangles: the footprint's corners,
  the terrain vertices inside it, and where its edges cross grid lines and diagonals. Off
  the terrain's grid there is no ground (a voxel across the grid's edge and below the
  surface touches the edge's wall).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from uav_nav_gym.geometry3d import Scene, terrain_height

__all__ = ["touched_voxels", "voxel_centres"]

# Golden-section iterations of the capsule test: the bracket shrinks by 0.618 each, so 80
# leave 1e-17 of the segment's length (below float resolution for any forest).
_GOLDEN_ITERATIONS = 80
_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0


@numba.njit(cache=True)
def _box_distance2(px, py, pz, lo, hi):
    """Squared distance [m^2] from a point to the closed box ``[lo, hi]``."""
    total = 0.0
    for value, a, b in ((px, lo[0], hi[0]), (py, lo[1], hi[1]), (pz, lo[2], hi[2])):
        if value < a:
            total += (a - value) ** 2
        elif value > b:
            total += (value - b) ** 2
    return total


@numba.njit(cache=True)
def _segment_box_distance2(p0, p1, lo, hi):
    """Squared distance [m^2] from the segment ``p0``-``p1`` to the box (golden section on
    the convex distance along the segment)."""
    a, b = 0.0, 1.0
    d = p1 - p0
    best = min(
        _box_distance2(p0[0], p0[1], p0[2], lo, hi), _box_distance2(p1[0], p1[1], p1[2], lo, hi)
    )
    c = b - _INV_PHI * (b - a)
    e = a + _INV_PHI * (b - a)
    fc = _box_distance2(p0[0] + c * d[0], p0[1] + c * d[1], p0[2] + c * d[2], lo, hi)
    fe = _box_distance2(p0[0] + e * d[0], p0[1] + e * d[1], p0[2] + e * d[2], lo, hi)
    for _ in range(_GOLDEN_ITERATIONS):
        if fc <= fe:
            b, e, fe = e, c, fc
            c = b - _INV_PHI * (b - a)
            fc = _box_distance2(p0[0] + c * d[0], p0[1] + c * d[1], p0[2] + c * d[2], lo, hi)
        else:
            a, c, fc = c, e, fe
            e = a + _INV_PHI * (b - a)
            fe = _box_distance2(p0[0] + e * d[0], p0[1] + e * d[1], p0[2] + e * d[2], lo, hi)
    return min(best, fc, fe)


@numba.njit(cache=True)
def _segment_point_distance(p0, p1, x, y, z):
    d = p1 - p0
    length2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    t = 0.0
    if length2 > 0.0:
        t = ((x - p0[0]) * d[0] + (y - p0[1]) * d[1] + (z - p0[2]) * d[2]) / length2
        t = min(max(t, 0.0), 1.0)
    ex, ey, ez = x - p0[0] - t * d[0], y - p0[1] - t * d[1], z - p0[2] - t * d[2]
    return math.sqrt(ex * ex + ey * ey + ez * ez)


@numba.njit(cache=True)
def _beyond_at_a_corner(p0, p1, cx, cy, cz, half, r):
    """Whether a corner of the cube of centre (cx, cy, cz) and half edge ``half`` lies
    farther than ``r`` from the segment ``p0``-``p1``."""
    for sx in (-1.0, 1.0):
        for sy in (-1.0, 1.0):
            for sz in (-1.0, 1.0):
                x, y, z = cx + sx * half, cy + sy * half, cz + sz * half
                if _segment_point_distance(p0, p1, x, y, z) > r:
                    return True
    return False


@numba.njit(cache=True)
def _index_range(low_value, high_value, origin, h, n):
    """Voxel indices along one axis whose closed interval meets ``[low_value, high_value]``."""
    first = max(math.floor((low_value - origin) / h) - 1, 0)
    last = min(math.floor((high_value - origin) / h) + 1, n - 1)
    return first, last


@numba.njit(cache=True)
def _mark_capsules(out, low, h, capsules):
    nx, ny, nz = out.shape
    half_diagonal = 0.5 * math.sqrt(3.0) * h
    lo = np.empty(3)
    hi = np.empty(3)
    for k in range(capsules.shape[0]):
        p0, p1, r = capsules[k, 0:3], capsules[k, 3:6], capsules[k, 6]
        i0, i1 = _index_range(min(p0[0], p1[0]) - r, max(p0[0], p1[0]) + r, low[0], h, nx)
        j0, j1 = _index_range(min(p0[1], p1[1]) - r, max(p0[1], p1[1]) + r, low[1], h, ny)
        m0, m1 = _index_range(min(p0[2], p1[2]) - r, max(p0[2], p1[2]) + r, low[2], h, nz)
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                for m in range(m0, m1 + 1):
                    if out[i, j, m]:
                        continue
                    cx = low[0] + (i + 0.5) * h
                    cy = low[1] + (j + 0.5) * h
                    cz = low[2] + (m + 0.5) * h
                    centre = _segment_point_distance(p0, p1, cx, cy, cz)
                    if abs(centre - r) > half_diagonal:
                        continue  # wholly outside or wholly inside the capsule
                    if not _beyond_at_a_corner(p0, p1, cx, cy, cz, 0.5 * h, r):
                        continue  # every corner, so all of the cube, inside
                    if centre <= r:
                        out[i, j, m] = True
                        continue
                    lo[0], lo[1], lo[2] = cx - 0.5 * h, cy - 0.5 * h, cz - 0.5 * h
                    hi[0], hi[1], hi[2] = cx + 0.5 * h, cy + 0.5 * h, cz + 0.5 * h
                    if _segment_box_distance2(p0, p1, lo, hi) <= r * r:
                        out[i, j, m] = True


@numba.njit(cache=True)
def _mark_spheres(out, low, h, spheres):
    nx, ny, nz = out.shape
    lo = np.empty(3)
    hi = np.empty(3)
    for k in range(spheres.shape[0]):
        x, y, z, r = spheres[k, 0], spheres[k, 1], spheres[k, 2], spheres[k, 3]
        i0, i1 = _index_range(x - r, x + r, low[0], h, nx)
        j0, j1 = _index_range(y - r, y + r, low[1], h, ny)
        m0, m1 = _index_range(z - r, z + r, low[2], h, nz)
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                for m in range(m0, m1 + 1):
                    lo[0], lo[1], lo[2] = low[0] + i * h, low[1] + j * h, low[2] + m * h
                    hi[0], hi[1], hi[2] = lo[0] + h, lo[1] + h, lo[2] + h
                    if _box_distance2(x, y, z, lo, hi) > r * r:
                        continue
                    # The farthest point of the cube from the centre: per axis, the end of
                    # the cube's interval farther from it.
                    far = 0.0
                    for value, a, b in ((x, lo[0], hi[0]), (y, lo[1], hi[1]), (z, lo[2], hi[2])):
                        far += max(value - a, b - value) ** 2
                    if far > r * r:
                        out[i, j, m] = True


@numba.njit(cache=True)
def _footprint_span(x0, x1, y0, y1, scene):
    """The terrain's lowest and highest point [m] over the rectangle ``[x0, x1] x [y0,
    y1]``; (inf, -inf) where the rectangle misses the terrain's grid, and a lowest point
    of -inf where it leaves the grid (there is no ground off it: the terrain's edge is a
    wall down from its surface)."""
    nx, ny = scene.cell_top.shape
    ox, oy, c = scene.origin[0], scene.origin[1], scene.cell
    inside = x0 >= ox and x1 <= ox + nx * c and y0 >= oy and y1 <= oy + ny * c
    # Clip the rectangle to the grid (off it there is no terrain).
    x0, x1 = max(x0, ox), min(x1, ox + nx * c)
    y0, y1 = max(y0, oy), min(y1, oy + ny * c)
    if x0 > x1 or y0 > y1:
        return math.inf, -math.inf
    # The candidate points (x, y) of the module docstring; the span of h over them.
    xs = [x0, x1, x0, x1]
    ys = [y0, y0, y1, y1]
    ia, ib = math.ceil((x0 - ox) / c), math.floor((x1 - ox) / c)
    ja, jb = math.ceil((y0 - oy) / c), math.floor((y1 - oy) / c)
    for i in range(ia, ib + 1):  # vertical grid lines crossing the bottom and top edges
        xs += [ox + i * c, ox + i * c]
        ys += [y0, y1]
        for j in range(ja, jb + 1):  # terrain vertices inside
            xs.append(ox + i * c)
            ys.append(oy + j * c)
    for j in range(ja, jb + 1):  # horizontal grid lines crossing the left and right edges
        xs += [x0, x1]
        ys += [oy + j * c, oy + j * c]
    # Diagonals u - v = n (u, v in cells from the origin) crossing each edge.
    u0, u1, v0, v1 = (x0 - ox) / c, (x1 - ox) / c, (y0 - oy) / c, (y1 - oy) / c
    for n in range(math.ceil(u0 - v1), math.floor(u1 - v0) + 1):
        for v in (v0, v1):  # bottom and top edges: u = v + n
            if u0 <= v + n <= u1:
                xs.append(ox + (v + n) * c)
                ys.append(oy + v * c)
        for u in (u0, u1):  # left and right edges: v = u - n
            if v0 <= u - n <= v1:
                xs.append(ox + u * c)
                ys.append(oy + (u - n) * c)
    low, high = math.inf, -math.inf
    for k in range(len(xs)):
        value = terrain_height(xs[k], ys[k], scene)
        low, high = min(low, value), max(high, value)
    return (low if inside else -math.inf), high


@numba.njit(cache=True)
def _mark_terrain(out, low, h, scene):
    nx, ny, nz = out.shape
    for i in range(nx):
        x0 = low[0] + i * h
        for j in range(ny):
            y0 = low[1] + j * h
            bottom, top = _footprint_span(x0, x0 + h, y0, y0 + h, scene)
            for m in range(nz):
                z0 = low[2] + m * h
                if z0 > top:
                    break
                if z0 + h >= bottom:
                    out[i, j, m] = True


def touched_voxels(scene: Scene, low, shape, resolution: float) -> np.ndarray:
    """(X, Y, Z) bool: the voxels the scene's shapes' surfaces touch (module docstring).

    Args:
        scene: the true shapes and terrain (``Forest3D.scene``).
        low: (3,) world corner of voxel (0, 0, 0) [m]; voxel ``(i, j, k)`` is the closed
            cube ``low + [i, i + 1] x [j, j + 1] x [k, k + 1] * resolution``.
        shape: (X, Y, Z) the grid's voxel counts (each >= 1).
        resolution: the voxel edge [m] (> 0).

    Raises:
        ValueError: for a bad ``low``, ``shape`` or ``resolution``.
    """
    corner = np.asarray(low, dtype=np.float64)
    if corner.shape != (3,) or not np.all(np.isfinite(corner)):
        raise ValueError(f"low={low!r} is invalid: expected 3 finite coordinates [m].")
    counts = tuple(int(n) for n in shape)
    if len(counts) != 3 or min(counts) < 1:
        raise ValueError(f"shape={shape!r} is invalid: expected 3 voxel counts, each >= 1.")
    if not (math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution={resolution!r} is invalid: expected a voxel edge > 0 m.")
    out = np.zeros(counts, dtype=np.bool_)
    h = float(resolution)
    if scene.capsules.shape[0]:
        _mark_capsules(out, corner, h, scene.capsules)
    if scene.spheres.shape[0]:
        _mark_spheres(out, corner, h, scene.spheres)
    if scene.cell_top.size:
        _mark_terrain(out, corner, h, scene)
    return out


def voxel_centres(mask: np.ndarray, low, resolution: float) -> np.ndarray:
    """(K, 3) world centres [m] of the True voxels of ``mask`` (X, Y, Z) bool."""
    index = np.argwhere(mask)
    return np.asarray(low, dtype=np.float64) + (index + 0.5) * float(resolution)
