"""The optimal path ``d_star`` in a 3D forest, and its difficulty (measurement side).

This module reads **ground truth** (the true shapes of a
:class:`uav_nav_gym.world3d.Forest3D`): it belongs to the measurement side and no pilot
may import it.

The problem: the shortest path of the vehicle's centre from ``start`` into the goal
region (the sphere of ``goal_radius`` around ``goal``) that keeps ``r`` (the vehicle's
inflated radius) from every capsule, sphere and the terrain, and stays ``r`` inside the
flight volume's x and y sides and below its ceiling (the floor is the terrain).

The method (there is no exact tangent graph for capsules and a heightfield in 3D):

1. **Voxels**: :func:`uav_nav_gym.world3d.free_voxels` at ``resolution`` h: a voxel is
   free when its centre keeps ``r + h / 2`` from every surface (exact clearance).
2. **Any-angle search**: Lazy Theta* (Nash, Koenig and Tovey 2010) over the free voxels,
   26 neighbours, with the Euclidean heuristic. Every parent link it keeps is checked by
   a **line-of-sight test on the true shapes** (:func:`segment_clear`), never on the
   voxels, so the path it returns is a flight, not an approximation of one. The start
   and the goal are nodes at their own coordinates.
3. **Shortening**: the search's corners are pulled taut on the true shapes: a waypoint
   is dropped when its neighbours see each other, moved towards the chord of its
   neighbours, or split in two to cut its corner, each only if the new segments pass the
   same test and the path gets shorter, until a sweep gains less than ``1e-7`` of the
   length. The last leg runs to the goal's centre and ``d_star`` stops where it enters the
   goal region (``goal_radius`` before it), as the 2D ``d_star`` does.

**What the figure guarantees.** The line-of-sight test walks a segment by sphere tracing
on the exact clearance (1-Lipschitz): from a point at clearance ``c >= r`` it steps
``max(c - r, tolerance)``, so every point of an accepted segment keeps at least
``r - tolerance`` (``tolerance`` 1e-6 m by default). ``d_star`` is therefore the length of
a real path at radius ``r - tolerance``: an upper bound on the exact shortest length at
that radius. How far above it lies is measured, not proven: on trunk-only forests (vertical
trunks above the ceiling, flat ground, start and goal at one altitude), where the exact
2D tangent-graph ``d_star`` of :mod:`evaluation.measurement.optimal_path` is the true
optimum, ``benchmarks/bench_optimal_path3d.py`` gives the excess (see its docstring for
the figures). A gap narrower than ``2 r + h`` at the voxel centres may be missed by the
search (step 1 is a sufficient test): then ``d_star`` is that of the best route the grid
holds, or ``inf`` if it holds none.

Figures of the path (:class:`OptimalPath3D`): ``straight``, ``tortuosity``,
``min_clearance`` (the least exact clearance along the path), ``narrowest_gap`` (the
shortest free chord between two facing surfaces through the path,
:mod:`evaluation.measurement.gap3d`) and a 3D AvoidBench ``traversability``
(:func:`traversability3d`).
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from evaluation.measurement.gap3d import narrowest_gap3d
from evaluation.measurement.optimal_path import check_point_layout
from uav_nav_gym.geometry3d import Scene, cast, clearance
from uav_nav_gym.world3d import VoxelGrid, free_voxels

__all__ = ["OptimalPath3D", "optimal_path3d", "segment_clear", "traversability3d"]

# AvoidBench's check-point spacing [m] and number of horizontal rays per point.
_TRAV_SPACING = 1.0
_TRAV_RAYS = 8
# Clearances are asked up to this far [m]: a sphere-tracing step never exceeds it.
_REACH = 1.0
# Shortening stops when a sweep gains less than this share of the length.
_SHORTEN_GAIN = 1e-7
_SHORTEN_SWEEPS = 200
# A corner is cut only into pieces at least this long [m]: finer chords of the arcs a
# taut path wraps gain less than R theta^3 / 12 each (under 1e-6 m here).
_MIN_PIECE = 0.05
# The least clearance along the path is found within this [m].
_LEAST_TOLERANCE = 1e-4


@dataclass(frozen=True, eq=False)
class OptimalPath3D:
    """The shortest path found to the goal region, and the forest's difficulty.

    Attributes:
        d_star: length from the start to where the path enters the goal region [m]
            (module docstring: an upper bound, at radius ``r - tolerance``); ``inf`` when
            the grid holds no route, 0 when the start is inside the goal region.
        straight: ``max(|goal - start| - goal_radius, 0)`` in 3D [m].
        tortuosity: ``d_star / straight`` (1.0 when ``straight`` is 0, inf without a
            path).
        min_clearance: the least exact distance from the path to any surface [m] (>=
            ``r - tolerance``); NaN without a path.
        narrowest_gap: the narrowest gap the path flies through [m], between true
            surfaces, the vehicle's radius not subtracted (as the 2D figure):
            :func:`evaluation.measurement.gap3d.narrowest_gap3d`; NaN without a path or
            when the start is inside the goal region.
        traversability: :func:`traversability3d` of the flight volume [m].
        waypoints: (K, 3) float64 world frame [m], from the start to the goal's centre
            (the last leg's part inside the goal region is not counted in ``d_star``);
            (0, 3) without a path.
        expanded: voxels the search expanded.
    """

    d_star: float
    straight: float
    tortuosity: float
    min_clearance: float
    narrowest_gap: float
    traversability: float
    waypoints: np.ndarray
    expanded: int


# --------------------------------------------------------------------------------------
# Line of sight on the true shapes
# --------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _point_segment(p0, p1, p2, a, b):
    """Distance from point (p0, p1, p2) to segment a-b (3,) [m]."""
    ux, uy, uz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    wx, wy, wz = p0 - a[0], p1 - a[1], p2 - a[2]
    uu = ux * ux + uy * uy + uz * uz
    t = 0.0 if uu <= 0.0 else min(max((wx * ux + wy * uy + wz * uz) / uu, 0.0), 1.0)
    dx, dy, dz = wx - t * ux, wy - t * uy, wz - t * uz
    return math.sqrt(dx * dx + dy * dy + dz * dz)


class _Bins(NamedTuple):
    """The scene's shapes binned by their x, y extent grown by ``_REACH``: bin (u, v)
    covers ``low + [u, u + 1) * size`` (and likewise in y) and lists, in ``items[start[b]
    : start[b + 1]]`` with ``b = u * ny + v``, every shape (capsules first, then spheres,
    as rows of ``Scene.bounds``) that may lie within ``_REACH`` of a point of it."""

    low: np.ndarray
    size: float
    nx: int
    ny: int
    start: np.ndarray
    items: np.ndarray


def _bins(scene: Scene, bounds: np.ndarray, size: float = 1.0) -> _Bins:
    caps, sphs = scene.capsules, scene.spheres
    lo = np.concatenate(
        [np.minimum(caps[:, 0:2], caps[:, 3:5]) - caps[:, 6:7], sphs[:, 0:2] - sphs[:, 3:4]]
    )
    hi = np.concatenate(
        [np.maximum(caps[:, 0:2], caps[:, 3:5]) + caps[:, 6:7], sphs[:, 0:2] + sphs[:, 3:4]]
    )
    lo, hi = lo - _REACH, hi + _REACH
    low = np.minimum(bounds[0, :2], lo.min(axis=0) if len(lo) else bounds[0, :2])
    high = np.maximum(bounds[1, :2], hi.max(axis=0) if len(hi) else bounds[1, :2])
    nx, ny = (int(n) for n in np.maximum(np.ceil((high - low) / size), 1))
    u0 = np.clip(np.floor((lo - low) / size).astype(np.int64), 0, [nx - 1, ny - 1])
    u1 = np.clip(np.floor((hi - low) / size).astype(np.int64), 0, [nx - 1, ny - 1])
    members: list[list[int]] = [[] for _ in range(nx * ny)]
    for shape in range(len(lo)):
        for u in range(u0[shape, 0], u1[shape, 0] + 1):
            for v in range(u0[shape, 1], u1[shape, 1] + 1):
                members[u * ny + v].append(shape)
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    start[1:] = np.cumsum([len(m) for m in members])
    items = np.array([s for m in members for s in m], dtype=np.int64)
    return _Bins(low.astype(np.float64), float(size), nx, ny, start, items)


@numba.njit(cache=True)
def _clearance_of(p, scene, bins, terrain):
    """Exact clearance of point p (3,) [m] against the shapes of its bin and the terrain
    scene (anything beyond ``_REACH`` may read as ``_REACH``)."""
    best = _REACH
    n_caps = scene.capsules.shape[0]
    u = min(max(math.floor((p[0] - bins.low[0]) / bins.size), 0), bins.nx - 1)
    v = min(max(math.floor((p[1] - bins.low[1]) / bins.size), 0), bins.ny - 1)
    b = u * bins.ny + v
    for q in range(bins.start[b], bins.start[b + 1]):
        s = bins.items[q]
        if s < n_caps:
            cap = scene.capsules[s]
            d = _point_segment(p[0], p[1], p[2], cap[0:3], cap[3:6]) - cap[6]
        else:
            sph = scene.spheres[s - n_caps]
            dx, dy, dz = p[0] - sph[0], p[1] - sph[1], p[2] - sph[2]
            d = math.sqrt(dx * dx + dy * dy + dz * dz) - sph[3]
        best = min(best, d)
    if terrain.cell_top.shape[0] > 0 and p[2] - terrain.terrain_span[1] < best:
        best = min(best, clearance(p, best, terrain))
    return best


@numba.njit(cache=True)
def _walk(a, b, radius, tolerance, least_mode, scene, terrain, bins):
    """Sphere tracing along segment a-b on the exact clearance c (1-Lipschitz), returning
    (clear, least clearance met [m]).

    Test mode (``least_mode`` False): stop at the first point with ``c < radius``; step
    ``max(c - radius, tolerance)``, so an accepted segment keeps ``radius - tolerance``.
    Least mode: walk it all, stepping ``max(c - m, tolerance)`` with m the running
    minimum, so no point below ``m - tolerance`` is stepped over."""
    length = math.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2 + (b[2] - a[2]) ** 2)
    p = np.empty(3)
    s = 0.0
    least = math.inf
    while True:
        f = 1.0 if length <= 0.0 else min(s / length, 1.0)
        for axis in range(3):
            p[axis] = a[axis] + f * (b[axis] - a[axis])
        c = _clearance_of(p, scene, bins, terrain)
        least = min(least, c)
        if not least_mode and c < radius:
            return False, least
        if f >= 1.0:
            return True, least
        s += max(c - (least if least_mode else radius), tolerance)


@numba.njit(cache=True)
def _segment_clear(a, b, radius, tolerance, scene, terrain, bins):
    """(clear, least clearance seen [m]) of segment a-b (module docstring)."""
    return _walk(a, b, radius, tolerance, False, scene, terrain, bins)


@numba.njit(cache=True)
def _least_clearance(a, b, scene, terrain, bins):
    """The least clearance along segment a-b [m], within ``_LEAST_TOLERANCE``."""
    _, least = _walk(a, b, 0.0, _LEAST_TOLERANCE, True, scene, terrain, bins)
    return least


def _terrain_only(scene: Scene) -> Scene:
    return scene._replace(
        capsules=np.zeros((0, 7)), spheres=np.zeros((0, 4)), bounds=np.zeros((0, 4))
    )


def segment_clear(scene: Scene, a, b, radius: float, tolerance: float = 1e-6) -> tuple[bool, float]:
    """Whether the segment ``a``-``b`` (3,) world [m] keeps ``radius`` [m] from every
    surface of ``scene`` (up to ``tolerance`` [m]: an accepted segment keeps at least
    ``radius - tolerance`` everywhere), and the least clearance met at the points the
    walk visited [m] (distances beyond 1 m read as 1 m)."""
    a = _point(a, "a")
    b = _point(b, "b")
    sight = _Sight(scene, np.array([np.minimum(a, b), np.maximum(a, b) + 1e-9]), radius, tolerance)
    clear, least = _segment_clear(
        a, b, float(radius), float(tolerance), scene, sight.terrain, sight.bins
    )
    return bool(clear), float(least)


# --------------------------------------------------------------------------------------
# Lazy Theta*
# --------------------------------------------------------------------------------------


class _Nodes(NamedTuple):
    """The search's nodes: the voxels of ``free`` (nx, ny, nz) bool, centred at ``low +
    (index + 0.5) h``, but for node ``s_node``, at ``start`` (3,), and ``g_node``, at
    ``goal`` (3,) [m]; node ``(i * ny + j) * nz + k`` is voxel (i, j, k)."""

    free: np.ndarray
    low: np.ndarray
    h: float
    start: np.ndarray
    goal: np.ndarray
    s_node: int
    g_node: int


class _Shapes(NamedTuple):
    """What a line-of-sight test reads: the radius r and tolerance [m], the scene, its
    terrain alone and the binned shapes."""

    radius: float
    tolerance: float
    scene: Scene
    terrain: Scene
    bins: _Bins


@numba.njit(cache=True)
def _position(v, nodes, out):
    """Fill ``out`` (3,) with node ``v``'s position [m]."""
    if v == nodes.s_node:
        out[:] = nodes.start
    elif v == nodes.g_node:
        out[:] = nodes.goal
    else:
        _, ny, nz = nodes.free.shape
        k = v % nz
        j = (v // nz) % ny
        i = v // (ny * nz)
        out[0] = nodes.low[0] + (i + 0.5) * nodes.h
        out[1] = nodes.low[1] + (j + 0.5) * nodes.h
        out[2] = nodes.low[2] + (k + 0.5) * nodes.h


@numba.njit(cache=True)
def _sees(a, b, shapes):
    clear, _ = _segment_clear(
        a, b, shapes.radius, shapes.tolerance, shapes.scene, shapes.terrain, shapes.bins
    )
    return clear


@numba.njit(cache=True)
def _distance(a, b):
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


@numba.njit(cache=True)
def _neighbours(v, nx, ny, nz, out):
    """Fill ``out`` (26,) with the grid neighbours of voxel index ``v`` (flat, C order over
    (nx, ny, nz)) that lie inside the grid, in a fixed order; return their count."""
    k0 = v % nz
    j0 = (v // nz) % ny
    i0 = v // (ny * nz)
    count = 0
    for di in range(-1, 2):
        for dj in range(-1, 2):
            for dk in range(-1, 2):
                a, b, c = i0 + di, j0 + dj, k0 + dk
                if a < 0 or b < 0 or c < 0 or a >= nx or b >= ny or c >= nz:
                    continue
                n = (a * ny + b) * nz + c
                if n != v:
                    out[count] = n
                    count += 1
    return count


@numba.njit(cache=True)
def _lazy_theta(nodes, shapes):
    """Lazy Theta* from ``nodes.s_node`` to ``nodes.g_node`` over the free voxels; returns
    (parent (nx*ny*nz,) int64, -1 where unreached, expanded count, found)."""
    free, goal = nodes.free, nodes.goal
    s_node, g_node = nodes.s_node, nodes.g_node
    nx, ny, nz = free.shape
    size = nx * ny * nz
    g = np.full(size, np.inf)
    parent = np.full(size, -1, dtype=np.int64)
    closed = np.zeros(size, dtype=np.bool_)
    ps = np.empty(3)
    pn = np.empty(3)
    pq = np.empty(3)
    around = np.empty(26, dtype=np.int64)
    g[s_node] = 0.0
    parent[s_node] = s_node
    _position(s_node, nodes, ps)
    heap = [(_distance(ps, goal), 0.0, s_node)]
    expanded = 0
    while len(heap) > 0:
        _, _, s = heapq.heappop(heap)
        if closed[s]:
            continue
        _position(s, nodes, ps)
        p = parent[s]
        if p != s:
            _position(p, nodes, pq)
            ok = _sees(pq, ps, shapes)
            if not ok:
                # The lazy assumption failed: the best closed neighbour in sight.
                best, best_g = -1, np.inf
                for m in range(_neighbours(s, nx, ny, nz, around)):
                    q = around[m]
                    if not closed[q]:
                        continue
                    _position(q, nodes, pq)
                    cand = g[q] + _distance(pq, ps)
                    if cand >= best_g:
                        continue
                    ok = _sees(pq, ps, shapes)
                    if ok:
                        best, best_g = q, cand
                if best < 0:
                    # No closed neighbour sees s: it waits for a later relaxation.
                    g[s] = np.inf
                    parent[s] = -1
                    continue
                parent[s] = best
                g[s] = best_g
        closed[s] = True
        expanded += 1
        if s == g_node:
            return parent, expanded, True
        p = parent[s]
        _position(p, nodes, pq)
        for m in range(_neighbours(s, nx, ny, nz, around)):
            n = around[m]
            if closed[n] or not (free[n // (ny * nz), (n // nz) % ny, n % nz] or n == g_node):
                continue
            _position(n, nodes, pn)
            cand = g[p] + _distance(pq, pn)
            if cand < g[n]:
                g[n] = cand
                parent[n] = p
                heapq.heappush(heap, (cand + _distance(pn, goal), -cand, n))
    return parent, expanded, False


# --------------------------------------------------------------------------------------
# Shortening
# --------------------------------------------------------------------------------------


class _Sight:
    """Line-of-sight tests on one scene at one radius, with their scratch."""

    def __init__(self, scene: Scene, bounds: np.ndarray, radius: float, tolerance: float):
        self.scene = scene
        self.terrain = _terrain_only(scene)
        self.bins = _bins(scene, bounds)
        self.radius = radius
        self.tolerance = tolerance

    def clear(self, a: np.ndarray, b: np.ndarray) -> bool:
        ok, _ = _segment_clear(
            a, b, self.radius, self.tolerance, self.scene, self.terrain, self.bins
        )
        return bool(ok)

    def least(self, a: np.ndarray, b: np.ndarray) -> float:
        return float(_least_clearance(a, b, self.scene, self.terrain, self.bins))


def _length(points: list[np.ndarray]) -> float:
    return float(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(points)))


def _shorten(points: list[np.ndarray], sight: _Sight) -> list[np.ndarray]:
    """Pull the polyline taut (module docstring, step 3); the ends stay put."""
    path = [p.copy() for p in points]
    length = _length(path)
    for _ in range(_SHORTEN_SWEEPS):
        before = length
        i = 1
        while i < len(path) - 1:
            a, w, c = path[i - 1], path[i], path[i + 1]
            if sight.clear(a, c):
                del path[i]
                continue
            chord = c - a
            t = float(np.clip(np.dot(w - a, chord) / max(np.dot(chord, chord), 1e-300), 0, 1))
            target = a + t * chord
            step = 1.0
            while step > 1e-4:
                moved = w + step * (target - w)
                if sight.clear(a, moved) and sight.clear(moved, c):
                    path[i] = moved
                    break
                step *= 0.5
            w = path[i]
            shorter = min(np.linalg.norm(a - w), np.linalg.norm(c - w))
            cut = 0.5
            while cut * shorter >= _MIN_PIECE:
                w1 = w + cut * (a - w)
                w2 = w + cut * (c - w)
                gain = np.linalg.norm(w1 - w) + np.linalg.norm(w2 - w) - np.linalg.norm(w2 - w1)
                if gain < _SHORTEN_GAIN:
                    break
                if sight.clear(a, w1) and sight.clear(w1, w2) and sight.clear(w2, c):
                    path[i : i + 1] = [w1, w2]
                    break
                cut *= 0.5
            i += 1
        length = _length(path)
        if before - length < _SHORTEN_GAIN * max(length, 1.0):
            break
    return path


# --------------------------------------------------------------------------------------
# Public functions
# --------------------------------------------------------------------------------------


def _point(value, name: str) -> np.ndarray:
    p = np.asarray(value, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise ValueError(f"{name}={value!r} is invalid: expected a finite (3,) point [m].")
    return p


def _node_of(grid: VoxelGrid, point: np.ndarray, name: str) -> int:
    index = grid.index_of(point)
    if index is None:
        raise ValueError(
            f"{name}={point.tolist()} lies outside the flight volume's voxels: expected a "
            "point inside the bounds."
        )
    ny, nz = grid.free.shape[1:]
    return (index[0] * ny + index[1]) * nz + index[2]


def optimal_path3d(
    scene: Scene,
    start,
    goal,
    bounds,
    *,
    goal_radius: float,
    inflated_radius: float,
    resolution: float = 0.1,
    tolerance: float = 1e-6,
) -> OptimalPath3D:
    """The shortest path found from ``start`` into the goal region (module docstring).

    Args:
        scene: the forest's shapes and terrain (``Forest3D.scene``).
        start, goal: (3,) world frame [m]; ``goal`` is the goal region's centre.
        bounds: (2, 3) the flight volume's low and high corners [m] (``Forest3D.bounds``).
        goal_radius: the env's ``goal_radius`` [m] (> 0).
        inflated_radius: r, the clearance the path keeps [m] (>= 0).
        resolution: h, the search's voxel size [m] (> 0).
        tolerance: the line-of-sight test's tolerance [m] (> 0).

    Returns:
        An :class:`OptimalPath3D`.
    """
    s = _point(start, "start")
    g = _point(goal, "goal")
    box = np.asarray(bounds, dtype=np.float64)
    if box.shape != (2, 3) or not np.all(box[1] > box[0]):
        raise ValueError(
            f"bounds has shape {box.shape}: expected (2, 3) low and high corners [m] with "
            "high > low (Forest3D.bounds)."
        )
    for name, value, low_ok in (
        ("goal_radius", goal_radius, False),
        ("inflated_radius", inflated_radius, True),
        ("resolution", resolution, False),
        ("tolerance", tolerance, False),
    ):
        if not (math.isfinite(value) and (value >= 0 if low_ok else value > 0)):
            bound = ">= 0" if low_ok else "> 0"
            raise ValueError(f"{name}={value!r} is invalid: expected a finite value {bound} m.")
    trav = traversability3d(scene, box)
    straight = max(float(np.linalg.norm(g - s)) - goal_radius, 0.0)
    none = OptimalPath3D(
        math.inf, straight, math.inf, math.nan, math.nan, trav, np.zeros((0, 3)), 0
    )
    if straight == 0.0:
        return OptimalPath3D(0.0, 0.0, 1.0, math.nan, math.nan, trav, s[None].copy(), 0)
    sight = _Sight(scene, box, float(inflated_radius), float(tolerance))
    if min(sight.least(s, s), sight.least(g, g)) < inflated_radius:
        return none
    grid = free_voxels(scene, box, float(inflated_radius), float(resolution))
    s_node, g_node = _node_of(grid, s, "start"), _node_of(grid, g, "goal")
    nodes = _Nodes(grid.free, grid.low, grid.resolution, s, g, s_node, g_node)
    shapes = _Shapes(float(inflated_radius), float(tolerance), scene, sight.terrain, sight.bins)
    parent, expanded, found = _lazy_theta(nodes, shapes)
    if not found:
        return OptimalPath3D(
            math.inf, straight, math.inf, math.nan, math.nan, trav, np.zeros((0, 3)), expanded
        )
    chain = [g_node]
    while chain[-1] != s_node:
        chain.append(int(parent[chain[-1]]))
    points = []
    for v in reversed(chain):
        out = np.empty(3)
        _position(v, nodes, out)
        points.append(out)
    path = _shorten(points, sight)
    length = _length(path) - goal_radius
    least = min(sight.least(a, b) for a, b in itertools.pairwise(path))
    gap = narrowest_gap3d(scene, np.array(path), box, g, goal_radius)
    return OptimalPath3D(
        d_star=length,
        straight=straight,
        tortuosity=length / straight,
        min_clearance=least,
        narrowest_gap=gap.width,
        traversability=trav,
        waypoints=np.array(path),
        expanded=int(expanded),
    )


@numba.njit(cache=True)
def _traversability_kernel(scene, low, high, spacing, rays):
    """Mean over AvoidBench's check points of the mean free ray length [m]."""
    counts, bias = check_point_layout(low, high, spacing)
    directions = np.zeros((rays, 3))
    for q in range(rays):  # AvoidBench's ray q at angle q 2 pi / rays: ray 0 along +y
        directions[q, 0] = math.sin(q * 2.0 * math.pi / rays)
        directions[q, 1] = math.cos(q * 2.0 * math.pi / rays)
    point = np.empty(3)
    reach = math.sqrt((high[0] - low[0]) ** 2 + (high[1] - low[1]) ** 2)
    total = 0.0
    for k in range(counts[2]):
        point[2] = low[2] + bias[2] + k * spacing
        for i in range(counts[0]):
            point[0] = low[0] + bias[0] + i * spacing
            for j in range(counts[1]):
                point[1] = low[1] + bias[1] + j * spacing
                if clearance(point, 1.0, scene) <= 0.0:
                    continue  # a point inside a shape or under the terrain scores 0
                ranges = cast(point, directions, reach, scene)
                mean = 0.0
                for q in range(rays):
                    side = np.inf  # to the volume's side
                    for axis in range(2):
                        u = directions[q, axis]
                        if u > 1e-12:
                            side = min(side, (high[axis] - point[axis]) / u)
                        elif u < -1e-12:
                            side = min(side, (low[axis] - point[axis]) / u)
                    mean += min(ranges[q], side)
                total += mean / rays
    return total / (counts[0] * counts[1] * counts[2])


def traversability3d(scene: Scene, bounds) -> float:
    """AvoidBench's traversability of a 3D forest [m]: the mean free distance around a
    point, as :func:`evaluation.measurement.optimal_path.traversability` (the same check
    points, 1 m apart, and 8 horizontal rays each) with every ray cast exactly against
    the scene's capsules, spheres and terrain (:func:`uav_nav_gym.geometry3d.cast`); a
    point inside a shape or under the terrain scores 0.

    Args:
        scene: the shapes and terrain.
        bounds: (2, 3) the flight volume's low and high corners [m].
    """
    box = np.asarray(bounds, dtype=np.float64)
    if box.shape != (2, 3) or not np.all(box[1] > box[0]):
        raise ValueError(
            f"bounds has shape {box.shape}: expected (2, 3) low and high corners [m] with "
            "high > low."
        )
    return float(_traversability_kernel(scene, box[0], box[1], _TRAV_SPACING, _TRAV_RAYS))
