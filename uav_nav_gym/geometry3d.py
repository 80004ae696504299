"""Exact 3D geometry for a forest of capsules, spheres and a heightfield (compiled).

The shapes of a 3D forest (issue: ``UAVForest3D-v0``), world frame, metres:

- **capsules**: trunks that lean, branches, fallen logs: the points within ``radius`` of
  the segment ``p0``-``p1``; a ``(N, 7)`` float64 array of rows
  ``[x0, y0, z0, x1, y1, z1, radius]``;
- **spheres**: canopy and bushes, ``(M, 4)`` rows ``[x, y, z, radius]``;
- **terrain**: a heightfield, heights ``(nx + 1, ny + 1)`` at the vertices
  ``(x_origin + i * cell, y_origin + j * cell)``, each cell split along its diagonal
  from vertex ``(i, j)`` to ``(i + 1, j + 1)`` into two flat triangles (the surface is
  continuous and piecewise planar, so its ray and distance tests are exact). Outside
  the grid there is no terrain.

Every test is closed form or an exact traversal, with no sampling:

- :func:`cast` ranges a batch of rays: the first hit of each ray on a capsule (the
  first entry into the union of its cylinder body and its two end spheres), a sphere,
  or the terrain (a 2D DDA over the cells the ray's ground track crosses, Amanatides and
  Woo 1987, with the two triangles of each cell by Moller-Trumbore, as MuJoCo's
  ``mj_rayHfield``). Shapes whose bounding sphere lies beyond the range are culled once
  per batch, not per ray.
- :func:`clearance` is the exact distance from a point to the nearest surface
  (segment distance minus radius, centre distance minus radius, and the closest point
  on the terrain's triangles near the point); negative inside a shape or below the
  terrain.

A :class:`Scene` carries the arrays into numba as one NamedTuple (built once per forest
by :func:`make_scene`), so no kernel has more than a handful of parameters.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

__all__ = [
    "Scene",
    "cast",
    "clearance",
    "make_scene",
    "ray_shape",
    "ray_terrain",
    "shape_of",
    "terrain_grid",
    "terrain_height",
]

# A ray starting within this distance of a surface, or inside a shape, ranges 0 [m].
_INSIDE = 0.0


class Scene(NamedTuple):
    """The shapes of one forest, as numba reads them (see the module docstring).

    Attributes:
        capsules: (N, 7) float64 ``[x0, y0, z0, x1, y1, z1, radius]`` [m].
        spheres: (M, 4) float64 ``[x, y, z, radius]`` [m].
        bounds: (N + M, 4) float64 bounding sphere of each capsule, then each sphere.
        heights: (nx + 1, ny + 1) float64 terrain heights at the vertices [m]; (0, 0)
            for no terrain.
        cell_top: (nx, ny) float64 the highest vertex of each cell [m] (a ray above it
            cannot hit the cell).
        terrain_span: (2,) float64 the lowest and highest terrain vertex [m] (a ray
            outside that band cannot meet the terrain; a ray that reaches the lowest
            height has met it).
        origin: (2,) float64 world x, y of vertex (0, 0) [m].
        cell: the terrain's cell size [m] (> 0).
    """

    capsules: np.ndarray
    spheres: np.ndarray
    bounds: np.ndarray
    heights: np.ndarray
    cell_top: np.ndarray
    terrain_span: np.ndarray
    origin: np.ndarray
    cell: float


def make_scene(
    capsules: np.ndarray | None = None,
    spheres: np.ndarray | None = None,
    heights: np.ndarray | None = None,
    origin: tuple[float, float] = (0.0, 0.0),
    cell: float = 1.0,
) -> Scene:
    """A :class:`Scene` from the shapes' arrays (validated; copies as float64).

    Raises:
        ValueError: for arrays of the wrong shape, non-positive radii or cell size, or a
            terrain grid smaller than one cell.
    """
    caps = _rows(capsules, 7, "capsules")
    sphs = _rows(spheres, 4, "spheres")
    if (caps[:, 6] <= 0).any() or (sphs[:, 3] <= 0).any():
        raise ValueError("every capsule and sphere radius must be > 0 [m].")
    if not cell > 0:
        raise ValueError(f"cell={cell!r}: the terrain's cell size must be > 0 [m].")
    if heights is None:
        grid = np.zeros((0, 0))
    else:
        grid = np.array(heights, dtype=np.float64)
        if grid.ndim != 2 or min(grid.shape) < 2:
            raise ValueError(
                f"heights has shape {grid.shape}: expected (nx + 1, ny + 1) vertex heights "
                "with nx, ny >= 1, or None for no terrain."
            )
    top = (
        np.maximum.reduce([grid[:-1, :-1], grid[1:, :-1], grid[:-1, 1:], grid[1:, 1:]])
        if grid.size
        else np.zeros((0, 0))
    )
    centres = 0.5 * (caps[:, :3] + caps[:, 3:6])
    half = 0.5 * np.linalg.norm(caps[:, 3:6] - caps[:, :3], axis=1)
    bounds = np.concatenate([np.c_[centres, half + caps[:, 6]], sphs])
    span = np.array([grid.min(), grid.max()] if grid.size else [0.0, 0.0])
    origin_xy = np.array(origin, dtype=np.float64)
    return Scene(caps, sphs, bounds, grid, top, span, origin_xy, float(cell))


def _rows(array: np.ndarray | None, width: int, name: str) -> np.ndarray:
    if array is None or np.size(array) == 0:
        return np.zeros((0, width))
    rows = np.array(array, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != width:
        raise ValueError(f"{name} has shape {rows.shape}: expected (N, {width}).")
    return rows


@numba.njit(cache=True, inline="always")
def _ray_sphere(ray, cx, cy, cz, r):
    """First t >= 0 at which the ray o + t d (|d| = 1; ``ray`` = (ox, oy, oz, dx, dy, dz))
    enters the ball (c, r); 0 if o is inside it; inf if it never does. Scalars in, so no
    call makes an array view."""
    ox, oy, oz, dx, dy, dz = ray
    px, py, pz = ox - cx, oy - cy, oz - cz
    cc = px * px + py * py + pz * pz - r * r
    if cc <= 0.0:
        return _INSIDE
    b = px * dx + py * dy + pz * dz
    h = b * b - cc
    if b >= 0.0 or h < 0.0:
        return math.inf
    return -b - math.sqrt(h)


@numba.njit(cache=True, inline="always")
def _ray_capsule(ray, capsule):
    """First t >= 0 at which the ray o + t d (|d| = 1) enters ``capsule``, a capsule row
    as a tuple of seven floats.

    The capsule is the union of its two end balls and the finite cylinder between them,
    so its first entry is the earliest first entry of the three parts; an entry into the
    finite cylinder through one of its flat ends lies inside that end's ball, which the
    ray entered first, so only the cylinder's curved side needs a test."""
    ax, ay, az, ex, ey, ez, r = capsule
    ox, oy, oz, dx, dy, dz = ray
    best = min(_ray_sphere(ray, ax, ay, az, r), _ray_sphere(ray, ex, ey, ez, r))
    if best == _INSIDE:
        return best
    bax, bay, baz = ex - ax, ey - ay, ez - az
    oax, oay, oaz = ox - ax, oy - ay, oz - az
    baba = bax * bax + bay * bay + baz * baz
    bard = bax * dx + bay * dy + baz * dz
    baoa = bax * oax + bay * oay + baz * oaz
    rdoa = dx * oax + dy * oay + dz * oaz
    oaoa = oax * oax + oay * oay + oaz * oaz
    a = baba - bard * bard  # baba * |d projected off the axis|^2
    c = baba * oaoa - baoa * baoa - r * r * baba  # baba^2 * (axis distance^2 - r^2)
    if c <= 0.0 and 0.0 <= baoa <= baba:
        return _INSIDE  # within the finite cylinder
    if a <= 1e-12 * baba:
        return best  # parallel to the axis: only the end balls can be entered
    b = baba * rdoa - baoa * bard
    h = b * b - a * c
    if h < 0.0:
        return best
    t = (-b - math.sqrt(h)) / a
    if t >= 0.0:
        y = baoa + t * bard
        if 0.0 <= y <= baba:
            best = min(best, t)
    return best


@numba.njit(cache=True, inline="always")
def _ray_triangle(ray, p, q, s, t_max):
    """Moller-Trumbore: the t in [0, t_max] where the ray hits triangle p, q, s (each an
    (x, y, z) tuple); inf if none (both faces count)."""
    ox, oy, oz, dx, dy, dz = ray
    px, py, pz = p
    qx, qy, qz = q
    sx, sy, sz = s
    e1x, e1y, e1z = qx - px, qy - py, qz - pz
    e2x, e2y, e2z = sx - px, sy - py, sz - pz
    hx = dy * e2z - dz * e2y
    hy = dz * e2x - dx * e2z
    hz = dx * e2y - dy * e2x
    det = e1x * hx + e1y * hy + e1z * hz
    if abs(det) < 1e-14:
        return math.inf
    inv = 1.0 / det
    tx, ty, tz = ox - px, oy - py, oz - pz
    u = (tx * hx + ty * hy + tz * hz) * inv
    if u < 0.0 or u > 1.0:
        return math.inf
    gx = ty * e1z - tz * e1y
    gy = tz * e1x - tx * e1z
    gz = tx * e1y - ty * e1x
    v = (dx * gx + dy * gy + dz * gz) * inv
    if v < 0.0 or u + v > 1.0:
        return math.inf
    t = (e2x * gx + e2y * gy + e2z * gz) * inv
    if t < 0.0 or t > t_max:
        return math.inf
    return t


@numba.njit(cache=True, inline="always")
def _ray_cell(ray, t_max, x0, y0, cell, corners):
    """The first hit in [0, t_max] on the two triangles of the cell whose vertex (i, j)
    lies at (x0, y0), ``corners`` its heights ``(h00, h10, h11, h01)`` at vertices (i, j),
    (i + 1, j), (i + 1, j + 1), (i, j + 1), split along the diagonal from (i, j) to
    (i + 1, j + 1); inf if none. Floats in: an array passed into an inlined function in a
    loop costs reference counts per call."""
    x1, y1 = x0 + cell, y0 + cell
    h00, h10, h11, h01 = corners
    return min(
        _ray_triangle(ray, (x0, y0, h00), (x1, y0, h10), (x1, y1, h11), t_max),
        _ray_triangle(ray, (x0, y0, h00), (x1, y1, h11), (x0, y1, h01), t_max),
    )


@numba.njit(cache=True)
def _cell_triangles(scene, i, j):
    """The two triangles of cell (i, j): (6, 3) rows p, q, s of each."""
    x0 = scene.origin[0] + i * scene.cell
    y0 = scene.origin[1] + j * scene.cell
    x1, y1 = x0 + scene.cell, y0 + scene.cell
    h = scene.heights
    tri = np.empty((6, 3))
    tri[0, 0], tri[0, 1], tri[0, 2] = x0, y0, h[i, j]
    tri[1, 0], tri[1, 1], tri[1, 2] = x1, y0, h[i + 1, j]
    tri[2, 0], tri[2, 1], tri[2, 2] = x1, y1, h[i + 1, j + 1]
    tri[3, 0], tri[3, 1], tri[3, 2] = x0, y0, h[i, j]
    tri[4, 0], tri[4, 1], tri[4, 2] = x1, y1, h[i + 1, j + 1]
    tri[5, 0], tri[5, 1], tri[5, 2] = x0, y1, h[i, j + 1]
    return tri


@numba.njit(cache=True, inline="always")
def ray_terrain(ray, t_max, heights, cell_top, grid):
    """First t in [0, t_max] at which the ray ``(ox, oy, oz, dx, dy, dz)`` (|d| = 1) meets
    the terrain; inf if none. ``heights`` and ``cell_top`` are a :class:`Scene`'s,
    ``grid`` the tuple of floats ``(x_lo, y_lo, cell, low, high)`` (:func:`terrain_grid`:
    its origin, cell and the band of heights a ray must enter). The arrays come as
    arguments, not in a tuple: unpacking a tuple of arrays per ray costs reference counts
    (~30 ns a ray in numba 0.68), more than a ray that misses. Visits the cells under the
    ray's ground track in the order the ray crosses them (2D DDA) and stops at the first
    cell with a hit."""
    ox, oy, oz, dx, dy, dz = ray
    x_lo, y_lo, cell, low, high = grid
    nx, ny = cell_top.shape
    if nx == 0:
        return math.inf
    # Above the highest vertex at both ends of [0, t_max], the ray is above it throughout
    # (its height is linear in t): most beams of a scan are, and this costs a multiply
    # where the slabs below cost four divisions (the margin covers rounding).
    if oz > high + 1e-9 and oz + dz * t_max > high + 1e-9:
        return math.inf
    x_hi, y_hi = x_lo + nx * cell, y_lo + ny * cell
    # The part of the ray whose ground track lies over the grid (slabs in x and y).
    t0, t1 = 0.0, t_max
    if abs(dx) < 1e-15:
        if ox < x_lo or ox > x_hi:
            return math.inf
    else:
        ta, tb = (x_lo - ox) / dx, (x_hi - ox) / dx
        t0 = max(t0, min(ta, tb))
        t1 = min(t1, max(ta, tb))
    if abs(dy) < 1e-15:
        if oy < y_lo or oy > y_hi:
            return math.inf
    else:
        ta, tb = (y_lo - oy) / dy, (y_hi - oy) / dy
        t0 = max(t0, min(ta, tb))
        t1 = min(t1, max(ta, tb))
    # ... and whose height lies within the terrain's band: above its highest vertex the ray
    # is clear, and by its lowest one it has met the surface.
    if dz < 0.0:
        t0 = max(t0, (high - oz) / dz)
        t1 = min(t1, (low - oz) / dz + 1e-9)
    elif dz > 0.0:
        t1 = min(t1, (high - oz) / dz)
    elif oz > high:
        return math.inf
    if t0 > t1:
        return math.inf
    x = ox + t0 * dx
    y = oy + t0 * dy
    i = min(max(math.floor((x - x_lo) / cell), 0), nx - 1)
    j = min(max(math.floor((y - y_lo) / cell), 0), ny - 1)
    step_i = 1 if dx > 0 else -1
    step_j = 1 if dy > 0 else -1
    if abs(dx) > 1e-15:
        edge = x_lo + (i + (1 if step_i > 0 else 0)) * cell
        next_i, delta_i = (edge - ox) / dx, cell / abs(dx)
    else:
        next_i, delta_i = math.inf, math.inf
    if abs(dy) > 1e-15:
        edge = y_lo + (j + (1 if step_j > 0 else 0)) * cell
        next_j, delta_j = (edge - oy) / dy, cell / abs(dy)
    else:
        next_j, delta_j = math.inf, math.inf
    t_enter = t0
    while True:
        t_leave = min(next_i, next_j, t1)
        # The ray's height over this cell spans its heights at t_enter and t_leave.
        z_low = oz + dz * (t_leave if dz < 0.0 else t_enter)
        if z_low <= cell_top[i, j]:
            corners = (
                heights[i, j],
                heights[i + 1, j],
                heights[i + 1, j + 1],
                heights[i, j + 1],
            )
            hit = _ray_cell(ray, t_max, x_lo + i * cell, y_lo + j * cell, cell, corners)
            if hit < math.inf:
                return hit
        if t_leave >= t1:
            return math.inf
        t_enter = t_leave
        if next_i < next_j:
            i += step_i
            next_i += delta_i
            if i < 0 or i >= nx:
                return math.inf
        else:
            j += step_j
            next_j += delta_j
            if j < 0 or j >= ny:
                return math.inf


@numba.njit(cache=True)
def cast(origin, directions, max_range, scene):
    """Ranges of a batch of rays from one origin.

    Args:
        origin: (3,) float64 world frame [m].
        directions: (B, 3) float64 unit vectors, world frame.
        max_range: the longest range reported [m] (> 0).
        scene: the :class:`Scene`.

    Returns:
        (B,) float64 distance to the first surface along each ray [m], ``max_range``
        where none lies within it (no return); 0 from inside a shape.
    """
    bounds, capsules = scene.bounds, scene.capsules
    ox, oy, oz = origin[0], origin[1], origin[2]
    # Cull once per batch: only shapes whose bounding sphere reaches within max_range.
    near = np.empty(bounds.shape[0], dtype=np.int64)
    count = 0
    for k in range(bounds.shape[0]):
        dist = math.sqrt(
            (bounds[k, 0] - ox) ** 2 + (bounds[k, 1] - oy) ** 2 + (bounds[k, 2] - oz) ** 2
        )
        if dist - bounds[k, 3] <= max_range:
            near[count] = k
            count += 1
    out = np.empty(directions.shape[0])
    heights, cell_top, grid = scene.heights, scene.cell_top, terrain_grid(scene)
    for index in range(directions.shape[0]):
        ray = (ox, oy, oz, directions[index, 0], directions[index, 1], directions[index, 2])
        best = ray_terrain(ray, max_range, heights, cell_top, grid)
        for n in range(count):
            ball, capsule, is_capsule = shape_of(bounds, capsules, near[n])
            best = min(best, ray_shape(ray, ball, capsule, is_capsule, best))
        out[index] = min(best, max_range)
    return out


@numba.njit(cache=True, inline="always")
def shape_of(bounds, capsules, k):
    """Shape ``k`` of a scene (a row of its ``bounds``: its capsules, then its spheres) as
    :func:`ray_shape` takes it: ``(ball, capsule, is_capsule)``, its bounding sphere
    ``(x, y, z, radius)`` [m], its capsule row as seven floats (zeros for a sphere) and
    whether it is a capsule. Read once per shape, so the per-beam test takes floats only
    (an array passed into an inlined function in a loop costs reference counts per call)."""
    ball = (bounds[k, 0], bounds[k, 1], bounds[k, 2], bounds[k, 3])
    if k < capsules.shape[0]:
        capsule = (
            capsules[k, 0],
            capsules[k, 1],
            capsules[k, 2],
            capsules[k, 3],
            capsules[k, 4],
            capsules[k, 5],
            capsules[k, 6],
        )
        return ball, capsule, True
    return ball, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), False


@numba.njit(cache=True, inline="always")
def ray_shape(ray, ball, capsule, is_capsule, best):
    """The ray ``(ox, oy, oz, dx, dy, dz)``'s first entry into a shape given as
    :func:`shape_of` gives it (a sphere is its own bounding ``ball``); inf when its
    bounding sphere is missed or met beyond ``best``."""
    ox, oy, oz, dx, dy, dz = ray
    bx, by, bz, r = ball
    cx, cy, cz = bx - ox, by - oy, bz - oz
    along = cx * dx + cy * dy + cz * dz
    off2 = cx * cx + cy * cy + cz * cz - along * along
    if off2 > r * r or along + r < 0.0 or along - r > best:
        return math.inf
    if is_capsule:
        return _ray_capsule(ray, capsule)
    return _ray_sphere(ray, bx, by, bz, r)


@numba.njit(cache=True)
def terrain_grid(scene):
    """The tuple of floats ``(x_lo, y_lo, cell, low, high)`` :func:`ray_terrain` takes:
    ``scene``'s terrain origin [m], cell size [m] and lowest and highest vertex [m]."""
    span = scene.terrain_span
    return scene.origin[0], scene.origin[1], scene.cell, span[0], span[1]


@numba.njit(cache=True)
def _segment_distance(p, a, b):
    """Distance from point p to segment a-b [m]."""
    abx, aby, abz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    apx, apy, apz = p[0] - a[0], p[1] - a[1], p[2] - a[2]
    ll = abx * abx + aby * aby + abz * abz
    t = 0.0 if ll <= 0.0 else min(max((apx * abx + apy * aby + apz * abz) / ll, 0.0), 1.0)
    dx, dy, dz = apx - t * abx, apy - t * aby, apz - t * abz
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@numba.njit(cache=True)
def _triangle_distance(p, a, b, c):
    """Distance from point p to triangle a, b, c [m], each an (x, y, z) tuple (Ericson,
    Real-Time Collision Detection, 5.1.5: the closest point by the Voronoi region of p).
    Scalars in and out, so the call allocates nothing."""
    px, py, pz = p
    ax, ay, az = a
    bx, by, bz = b
    cx, cy, cz = c
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        qx, qy, qz = ax, ay, az
    else:
        bpx, bpy, bpz = px - bx, py - by, pz - bz
        d3 = abx * bpx + aby * bpy + abz * bpz
        d4 = acx * bpx + acy * bpy + acz * bpz
        cpx, cpy, cpz = px - cx, py - cy, pz - cz
        d5 = abx * cpx + aby * cpy + abz * cpz
        d6 = acx * cpx + acy * cpy + acz * cpz
        vc = d1 * d4 - d3 * d2
        vb = d5 * d2 - d1 * d6
        va = d3 * d6 - d5 * d4
        if d3 >= 0.0 and d4 <= d3:
            qx, qy, qz = bx, by, bz
        elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
            w = d1 / (d1 - d3)
            qx, qy, qz = ax + w * abx, ay + w * aby, az + w * abz
        elif d6 >= 0.0 and d5 <= d6:
            qx, qy, qz = cx, cy, cz
        elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
            w = d2 / (d2 - d6)
            qx, qy, qz = ax + w * acx, ay + w * acy, az + w * acz
        elif va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
            w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
            qx, qy, qz = bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz)
        else:
            denom = 1.0 / (va + vb + vc)
            v, w = vb * denom, vc * denom
            qx, qy, qz = ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w
    ex, ey, ez = px - qx, py - qy, pz - qz
    return math.sqrt(ex * ex + ey * ey + ez * ez)


@numba.njit(cache=True)
def terrain_height(x, y, scene):
    """The terrain's height under (x, y) [m] (its triangle's plane); -inf off the grid."""
    nx, ny = scene.cell_top.shape
    if nx == 0:
        return -math.inf
    u = (x - scene.origin[0]) / scene.cell
    v = (y - scene.origin[1]) / scene.cell
    if u < 0.0 or v < 0.0 or u > nx or v > ny:
        return -math.inf
    i = min(math.floor(u), nx - 1)
    j = min(math.floor(v), ny - 1)
    fu, fv = u - i, v - j
    h = scene.heights
    if fu >= fv:  # triangle (i, j), (i + 1, j), (i + 1, j + 1)
        return h[i, j] + fu * (h[i + 1, j] - h[i, j]) + fv * (h[i + 1, j + 1] - h[i + 1, j])
    return h[i, j] + fv * (h[i, j + 1] - h[i, j]) + fu * (h[i + 1, j + 1] - h[i, j + 1])


@numba.njit(cache=True)
def clearance(point, reach, scene):
    """The exact distance from ``point`` (3,) to the nearest surface [m], negative inside
    a shape or below the terrain; shapes farther than ``reach`` [m] may be reported as
    ``reach`` (the collision check only needs to know whether the distance is below the
    vehicle's radius).

    The terrain's cells are searched within the best distance so far of the point, the
    height above the terrain under it included (the terrain is at most that far), and a
    cell is skipped when the box under its highest vertex is already farther."""
    px, py, pz = point[0], point[1], point[2]
    best = reach
    capsules, spheres = scene.capsules, scene.spheres
    for k in range(capsules.shape[0]):
        ax, ay, az = capsules[k, 0], capsules[k, 1], capsules[k, 2]
        bx, by, bz = capsules[k, 3] - ax, capsules[k, 4] - ay, capsules[k, 5] - az
        qx, qy, qz = px - ax, py - ay, pz - az
        ll = bx * bx + by * by + bz * bz
        t = 0.0 if ll <= 0.0 else min(max((qx * bx + qy * by + qz * bz) / ll, 0.0), 1.0)
        dx, dy, dz = qx - t * bx, qy - t * by, qz - t * bz
        best = min(best, math.sqrt(dx * dx + dy * dy + dz * dz) - capsules[k, 6])
    for k in range(spheres.shape[0]):
        dx, dy, dz = px - spheres[k, 0], py - spheres[k, 1], pz - spheres[k, 2]
        best = min(best, math.sqrt(dx * dx + dy * dy + dz * dz) - spheres[k, 3])
    cell_top = scene.cell_top
    nx, ny = cell_top.shape
    if nx > 0:
        under = terrain_height(px, py, scene)
        if pz < under:
            return min(best, pz - under)
        # The terrain is at most the height above it away (inf off the grid).
        best = min(best, pz - under)
        cell = scene.cell
        x_lo, y_lo = scene.origin[0], scene.origin[1]
        h = scene.heights
        # The cells within ``best`` of the point in x and y hold the nearest triangle.
        i0 = max(math.floor((px - best - x_lo) / cell), 0)
        i1 = min(math.floor((px + best - x_lo) / cell), nx - 1)
        j0 = max(math.floor((py - best - y_lo) / cell), 0)
        j1 = min(math.floor((py + best - y_lo) / cell), ny - 1)
        for i in range(i0, i1 + 1):
            x0 = x_lo + i * cell
            x1 = x0 + cell
            gx = max(x0 - px, px - x1, 0.0)
            for j in range(j0, j1 + 1):
                y0 = y_lo + j * cell
                y1 = y0 + cell
                gy = max(y0 - py, py - y1, 0.0)
                gz = max(pz - cell_top[i, j], 0.0)
                if gx * gx + gy * gy + gz * gz >= best * best:
                    continue
                h00, h10, h11, h01 = h[i, j], h[i + 1, j], h[i + 1, j + 1], h[i, j + 1]
                best = min(
                    best,
                    _triangle_distance((px, py, pz), (x0, y0, h00), (x1, y0, h10), (x1, y1, h11)),
                    _triangle_distance((px, py, pz), (x0, y0, h00), (x1, y1, h11), (x0, y1, h01)),
                )
    return best
