"""The optimal path ``d_star`` and the difficulty of a forest (measurement side).

This module reads **ground truth** (the true forest): it belongs to the measurement side
and no pilot may import it.

The problem, in the horizontal plane at the flight altitude ``z_f = start[2]``:

- **Obstacles**: every trunk whose top reaches the vehicle at flight level,
  ``height > z_f - vehicle_radius`` (a lower trunk can be flown over without touching
  it), as the disc of ``radius + vehicle_radius`` around its axis (the configuration
  space of a vehicle sphere of ``vehicle_radius``).
- **Walls**: the vehicle's centre stays in ``y_bounds[0] + vehicle_radius <= y <=
  y_bounds[1] - vehicle_radius`` (the lateral walls of the flight volume, inset by the
  radius like the trunks). The x ends of the flight volume are not walls: a shortest
  path never runs behind the start or past the goal.
- **Target**: the path ends when the centre enters the goal region, the disc of
  ``goal_radius`` around the goal (the env's success sphere cut at flight level), so
  ``d_star`` compares with the flown ``path_length``, which stops there too.

``d_star`` is the exact shortest length, by the tangent visibility graph for disc
obstacles: nodes are the start, the tangent points of the lines from the start and from
the goal to every disc, the bitangent points between every pair of discs (outer and
inner tangents), and the points where the goal circle crosses an inflated disc (for
hand-built scenes whose goal region touches a trunk). Edges are the tangent segments
that cross no disc and stay in the walls, the arcs between neighbouring nodes of a disc
that no other disc or wall cuts (overlapping inflated discs are handled: a tangent
point inside another disc is dropped with its segments, an arc through another disc is
not an edge), and the last leg to the goal region, along the line to the goal centre
(a shortest path to a disc region meets it along the normal, i.e. towards the centre,
unless it ends at one of the crossing points). :func:`scipy.sparse.csgraph.dijkstra`
solves the graph. No path (the start inside an inflated trunk or outside the walls, or
the goal cut off): ``d_star = inf``.

Figures of the path (:class:`OptimalPath`): ``straight``, ``tortuosity``,
``narrowest_gap`` (see the class) and AvoidBench's ``traversability`` (see
:func:`traversability`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

__all__ = ["OptimalPath", "check_point_layout", "optimal_path", "traversability"]

TWO_PI = 2.0 * math.pi

# A segment or node counts as touching (not entering) a disc within this distance [m]:
# tangent segments graze their own discs exactly, up to rounding.
_EPS = 1e-7

# Arcs of the returned polyline are sampled at most this far apart [rad].
_ARC_STEP = math.radians(2.0)

# AvoidBench's check-point spacing [m] and number of horizontal rays per point.
_TRAV_SPACING = 1.0
_TRAV_RAYS = 8


@dataclass(frozen=True, eq=False)
class OptimalPath:
    """The shortest collision-free path to the goal region and the forest's difficulty.

    Attributes:
        d_star: length of the shortest path from the start to the goal region [m];
            ``inf`` when there is none, 0 when the start is already inside it.
        straight: ``max(|goal - start| - goal_radius, 0)`` in the plane [m]: the length
            of the path with no trees.
        tortuosity: ``d_star / straight`` (>= 1); 1.0 when ``straight`` is 0, ``inf``
            when there is no path.
        narrowest_gap: the narrowest gap the optimal path flies through [m]: the
            smallest free width between two obstacles on opposite sides of the path,
            i.e. the smallest surface-to-surface distance over the pairs whose
            connecting segment the path crosses (two true trunks at flight level: the
            segment between their axes, the gap ``|c_i - c_j| - r_i - r_j``; a trunk and
            a lateral wall: the perpendicular from its axis to the wall, the gap from
            its surface to the wall; the two walls: the flight volume's width, always
            crossed). True surfaces, not inflated: the vehicle (diameter
            ``2 vehicle_radius``) fits through any gap it flies. NaN when there is no
            path or the path has no length.
        traversability: AvoidBench's traversability of the flight volume [m] (see
            :func:`traversability`).
        waypoints: (K, 2) float64 world-frame x, y [m] of the optimal path from the
            start to where it enters the goal region, arcs sampled every 2 degrees;
            (0, 2) when there is no path.
        flight_altitude: ``z_f = start[2]`` [m], the plane of the problem.
        num_obstacles: number of trunks that block the flight level (the rest are
            lower than ``z_f - vehicle_radius``).
    """

    d_star: float
    straight: float
    tortuosity: float
    narrowest_gap: float
    traversability: float
    waypoints: np.ndarray
    flight_altitude: float
    num_obstacles: int

    def __post_init__(self) -> None:
        if not (self.d_star >= 0):
            raise ValueError(f"d_star={self.d_star!r} is invalid: expected a length >= 0 m.")
        wp = np.asarray(self.waypoints)
        if wp.ndim != 2 or wp.shape[1] != 2:
            raise ValueError(f"waypoints has shape {wp.shape}: expected (K, 2) [m].")


# --------------------------------------------------------------------------------------
# Geometry kernels
# --------------------------------------------------------------------------------------


@numba.njit(cache=True, error_model="numpy")
def _segment_free(ax, ay, bx, by, centres, radii, ylo, yhi):
    """Whether segment a-b stays in the walls and enters no disc (touching allowed)."""
    if ay < ylo - _EPS or ay > yhi + _EPS or by < ylo - _EPS or by > yhi + _EPS:
        return False
    dx = bx - ax
    dy = by - ay
    l2 = dx * dx + dy * dy
    xmin = min(ax, bx)
    xmax = max(ax, bx)
    ymin = min(ay, by)
    ymax = max(ay, by)
    for k in range(centres.shape[0]):
        cx = centres[k, 0]
        cy = centres[k, 1]
        r = radii[k] - _EPS
        if cx + r < xmin or cx - r > xmax or cy + r < ymin or cy - r > ymax:
            continue
        t = 0.0
        if l2 > 0.0:
            t = ((cx - ax) * dx + (cy - ay) * dy) / l2
            t = min(max(t, 0.0), 1.0)
        px = ax + t * dx - cx
        py = ay + t * dy - cy
        if px * px + py * py < r * r:
            return False
    return True


class _Neighbours(NamedTuple):
    """The discs with, for each, the others nearest first (built in :func:`_bitangents`).

    Attributes:
        centres: (M, 2) [m]; radii: (M,) [m].
        near: (M, M - 1) int, row i: the other discs by surface distance from disc i.
        reach: (M, M - 1), row i: those surface distances [m].
    """

    centres: np.ndarray
    radii: np.ndarray
    near: np.ndarray
    reach: np.ndarray


@numba.njit(cache=True, error_model="numpy")
def _segment_free_near(ax, ay, bx, by, owner, length, discs, ylo, yhi):
    """:func:`_segment_free` for a segment leaving disc ``owner``: the other discs are
    tried nearest first (``discs.near[owner]``, by surface distance
    ``discs.reach[owner]``), so a blocked segment is rejected early, and only discs that
    can reach a point of the segment (within ``radii[owner] + length`` of the owner's
    centre) are tried. ``discs`` is a :class:`_Neighbours`."""
    centres, radii, near, reach = discs.centres, discs.radii, discs.near, discs.reach
    if ay < ylo - _EPS or ay > yhi + _EPS or by < ylo - _EPS or by > yhi + _EPS:
        return False
    dx = bx - ax
    dy = by - ay
    l2 = dx * dx + dy * dy
    limit = radii[owner] + length
    for n in range(near.shape[1]):
        if reach[owner, n] >= limit:
            break
        k = near[owner, n]
        cx = centres[k, 0]
        cy = centres[k, 1]
        r = radii[k] - _EPS
        t = 0.0
        if l2 > 0.0:
            t = ((cx - ax) * dx + (cy - ay) * dy) / l2
            t = min(max(t, 0.0), 1.0)
        px = ax + t * dx - cx
        py = ay + t * dy - cy
        if px * px + py * py < r * r:
            return False
    return True


@numba.njit(cache=True, error_model="numpy")
def _bitangents(centres, radii, near, reach, ylo, yhi):
    """Free bitangent segments between every pair of discs.

    Returns (K, 5) rows ``[i, angle_i, j, angle_j, length]``: the segment from the point
    of disc i at polar angle ``angle_i`` to the point of disc j at ``angle_j`` [rad].
    """
    m = centres.shape[0]
    discs = _Neighbours(centres, radii, near, reach)
    out = np.empty((max(4 * m * (m - 1) // 2, 1), 5))
    n = 0
    for i in range(m):
        for j in range(i + 1, m):
            dx = centres[j, 0] - centres[i, 0]
            dy = centres[j, 1] - centres[i, 1]
            d = math.sqrt(dx * dx + dy * dy)
            phi = math.atan2(dy, dx)
            for kind in range(2):
                if kind == 0:  # outer: same normal on both discs
                    if d <= abs(radii[i] - radii[j]):
                        continue
                    beta = math.acos((radii[i] - radii[j]) / d)
                    offset_j = 0.0
                else:  # inner: opposite normals
                    if d <= radii[i] + radii[j]:
                        continue
                    beta = math.acos((radii[i] + radii[j]) / d)
                    offset_j = math.pi
                for sign in (-1.0, 1.0):
                    ai = phi + sign * beta
                    aj = ai + offset_j
                    px = centres[i, 0] + radii[i] * math.cos(ai)
                    py = centres[i, 1] + radii[i] * math.sin(ai)
                    qx = centres[j, 0] + radii[j] * math.cos(aj)
                    qy = centres[j, 1] + radii[j] * math.sin(aj)
                    length = math.sqrt((qx - px) ** 2 + (qy - py) ** 2)
                    if _segment_free_near(px, py, qx, qy, i, length, discs, ylo, yhi):
                        out[n, 0] = i
                        out[n, 1] = ai
                        out[n, 2] = j
                        out[n, 3] = aj
                        out[n, 4] = length
                        n += 1
    return out[:n]


@numba.njit(cache=True, error_model="numpy")
def _point_tangents(px, py, skip, centres, radii, ylo, yhi, goal_radius):
    """Free tangent segments from point p to every disc (disc ``skip`` excluded).

    With ``goal_radius < 0``: segments p -> tangent point, rows ``[disc, angle, length]``.
    With ``goal_radius >= 0`` (p is the goal centre): the last leg from the tangent point
    t towards p, cut where it enters the goal circle; rows ``[disc, angle, cost]`` with
    ``cost = max(|t - p| - goal_radius, 0)``.
    """
    m = centres.shape[0]
    out = np.empty((max(2 * m, 1), 3))
    n = 0
    for i in range(m):
        if i == skip:
            continue
        dx = px - centres[i, 0]
        dy = py - centres[i, 1]
        d = math.sqrt(dx * dx + dy * dy)
        if d <= radii[i]:
            continue
        theta = math.atan2(dy, dx)
        alpha = math.acos(radii[i] / d)
        length = math.sqrt(d * d - radii[i] * radii[i])
        for sign in (-1.0, 1.0):
            a = theta + sign * alpha
            tx = centres[i, 0] + radii[i] * math.cos(a)
            ty = centres[i, 1] + radii[i] * math.sin(a)
            if goal_radius < 0.0:
                ok = _segment_free(px, py, tx, ty, centres, radii, ylo, yhi)
                cost = length
            else:
                cost = max(length - goal_radius, 0.0)
                f = cost / length if length > 0.0 else 0.0
                ex = tx + (px - tx) * f
                ey = ty + (py - ty) * f
                ok = _segment_free(tx, ty, ex, ey, centres, radii, ylo, yhi)
            if ok:
                out[n, 0] = i
                out[n, 1] = a
                out[n, 2] = cost
                n += 1
    return out[:n]


@numba.njit(cache=True, error_model="numpy")
def check_point_layout(low, high, spacing):
    """AvoidBench's check points of the box ``low``-``high`` (3,) [m]: per axis, (3,) int64
    counts and (3,) offsets [m] of the first point from ``low`` (``calNeighborPoints``:
    for an extent e with ``n = floor(e / spacing) > 1``, ``n - 1`` points from ``(e - n
    spacing + spacing) / 2`` on, else one point at ``e / 2``), ``spacing`` apart."""
    counts = np.empty(3, np.int64)
    bias = np.empty(3)
    for a in range(3):
        extent = high[a] - low[a]
        layers = math.floor(extent / spacing)
        if layers > 1:
            bias[a] = (extent - layers * spacing + spacing) / 2.0
            counts[a] = layers - 1
        else:
            bias[a] = extent / 2.0
            counts[a] = 1
    return counts, bias


@numba.njit(cache=True, error_model="numpy")
def _traversability_kernel(trees, low, high, spacing, rays):
    """Mean over AvoidBench's check points of the mean free ray length [m]."""
    counts, bias = check_point_layout(low, high, spacing)
    # AvoidBench's ray direction (sin, cos) of angle q * 2 pi / rays: ray 0 along +y.
    ux = np.empty(rays)
    uy = np.empty(rays)
    for q in range(rays):
        ux[q] = math.sin(q * 2.0 * math.pi / rays)
        uy[q] = math.cos(q * 2.0 * math.pi / rays)
    best = np.empty(rays)
    total = 0.0
    for k in range(counts[2]):
        z = low[2] + bias[2] + k * spacing
        layer = trees[trees[:, 3] >= z]  # a point above a trunk's top does not see it
        for i in range(counts[0]):
            x = low[0] + bias[0] + i * spacing
            for j in range(counts[1]):
                y = low[1] + bias[1] + j * spacing
                for q in range(rays):  # to the volume's side
                    s = np.inf
                    if ux[q] > 1e-12:
                        s = min(s, (high[0] - x) / ux[q])
                    elif ux[q] < -1e-12:
                        s = min(s, (low[0] - x) / ux[q])
                    if uy[q] > 1e-12:
                        s = min(s, (high[1] - y) / uy[q])
                    elif uy[q] < -1e-12:
                        s = min(s, (low[1] - y) / uy[q])
                    best[q] = s
                inside = False
                for t in range(layer.shape[0]):
                    dx = layer[t, 0] - x
                    dy = layer[t, 1] - y
                    r = layer[t, 2]
                    if dx * dx + dy * dy <= r * r:
                        inside = True
                        break
                    for q in range(rays):
                        along = dx * ux[q] + dy * uy[q]  # centre's distance along the ray
                        if along <= 0.0 or along - r >= best[q]:
                            continue
                        across = dx * uy[q] - dy * ux[q]
                        if abs(across) >= r:
                            continue
                        best[q] = along - math.sqrt(r * r - across * across)
                if not inside:  # a point inside a trunk scores 0
                    total += best.sum() / rays
    return total / (counts[0] * counts[1] * counts[2])


# --------------------------------------------------------------------------------------
# Public functions
# --------------------------------------------------------------------------------------


def traversability(trees: np.ndarray, flight_volume) -> float:
    """AvoidBench's traversability of a forest [m]: the mean free distance around a point.

    After tudelft/AvoidBench, ``avoidmetrics/src/environment.cpp``
    (``Environment::getTraversability`` and ``calNeighborPoints``; Yu et al. 2023): check
    points on a grid of 1 m spacing fill the bounding volume (per axis of extent e with
    ``n = floor(e / 1 m) > 1``: ``n - 1`` points from ``(e - n + 1) / 2`` on, else one
    point at ``e / 2``); a point inside an obstacle scores 0, any other the mean length of
    8 horizontal rays (45 degrees apart, the first along +y) to the first obstacle or the
    volume's side; traversability is the mean over the points. Larger is easier.

    Here the volume is the flight volume and the obstacles the true trunks (solid
    cylinders from the ground to their height; a point above a trunk's top does not see
    it), intersected exactly instead of AvoidBench's ray marching on a point cloud at
    the map resolution. The vehicle radius plays no part, as in AvoidBench.

    Args:
        trees: (N, 4) ``[x, y, radius, height]`` world frame [m].
        flight_volume: ``((x_low, y_low, z_low), (x_high, y_high, z_high))`` [m], e.g.
            ``EnvConfig.flight_volume``.

    Returns:
        The traversability [m].
    """
    trees_arr = _trees(trees)
    low, high = (np.asarray(c, dtype=np.float64) for c in flight_volume)
    if low.shape != (3,) or high.shape != (3,) or not np.all(high > low):
        raise ValueError(
            f"flight_volume={flight_volume!r} is invalid: expected ((x_low, y_low, z_low), "
            "(x_high, y_high, z_high)) with high > low on every axis [m], e.g. "
            "EnvConfig.flight_volume."
        )
    return float(_traversability_kernel(trees_arr, low, high, _TRAV_SPACING, _TRAV_RAYS))


def optimal_path(
    trees: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    *,
    goal_radius: float,
    vehicle_radius: float,
    y_bounds: tuple[float, float],
    flight_volume=None,
) -> OptimalPath:
    """The shortest collision-free path from ``start`` to the goal region (module docstring).

    Args:
        trees: (N, 4) ``[x, y, radius, height]`` world frame [m] (``Forest.trees``).
        start: (3,) world frame [m]; its z is the flight altitude.
        goal: (3,) world frame [m], the centre of the goal region (its z is not used: the
            problem is planar; generated forests fly start and goal at one altitude).
        goal_radius: the env's ``goal_radius`` [m] (> 0).
        vehicle_radius: the vehicle's collision radius [m] (>= 0).
        y_bounds: (y_low, y_high) of the flight volume's lateral walls [m] (the y range
            of ``EnvConfig.flight_volume``).
        flight_volume: ``EnvConfig.flight_volume``, the volume over which
            :attr:`OptimalPath.traversability` is computed (AvoidBench's definition, over
            the whole volume). None: over the flight level only (one layer of check
            points at ``z_f``) of the rectangle between start and goal x and ``y_bounds``.

    Returns:
        An :class:`OptimalPath`.
    """
    trees_arr = _trees(trees)
    s = _point(start, "start")
    g = _point(goal, "goal")
    if not (math.isfinite(goal_radius) and goal_radius > 0):
        raise ValueError(
            f"goal_radius={goal_radius!r} is invalid: expected a finite radius > 0 m "
            "(EnvConfig.goal_radius)."
        )
    if not (math.isfinite(vehicle_radius) and vehicle_radius >= 0):
        raise ValueError(
            f"vehicle_radius={vehicle_radius!r} is invalid: expected a finite radius >= 0 m "
            "(EnvConfig.vehicle.radius)."
        )
    y_low, y_high = (float(v) for v in y_bounds)
    if not (math.isfinite(y_low) and math.isfinite(y_high) and y_low < y_high):
        raise ValueError(
            f"y_bounds={y_bounds!r} is invalid: expected finite (y_low, y_high) with "
            "y_low < y_high [m], the y range of EnvConfig.flight_volume."
        )
    if flight_volume is None:
        flight_volume = (
            (min(s[0], g[0]), y_low, s[2] - _TRAV_SPACING / 2),
            (max(s[0], g[0]), y_high, s[2] + _TRAV_SPACING / 2),
        )
    trav = traversability(trees_arr, flight_volume)
    z_f = float(s[2])
    blocking = trees_arr[trees_arr[:, 3] > z_f - vehicle_radius]
    centres = np.ascontiguousarray(blocking[:, :2])
    radii = np.ascontiguousarray(blocking[:, 2] + vehicle_radius)
    ylo = y_low + vehicle_radius
    yhi = y_high - vehicle_radius
    straight = max(float(np.hypot(*(g[:2] - s[:2]))) - goal_radius, 0.0)

    length, waypoints = _solve_pruned(s[:2], g[:2], goal_radius, centres, radii, ylo, yhi)
    if math.isinf(length):
        tortuosity = math.inf
        gap = math.nan
    else:
        tortuosity = length / straight if straight > 0 else 1.0
        gap = _narrowest_gap(waypoints, blocking, y_low, y_high)
    return OptimalPath(
        d_star=length,
        straight=straight,
        tortuosity=tortuosity,
        narrowest_gap=gap,
        traversability=trav,
        waypoints=waypoints,
        flight_altitude=z_f,
        num_obstacles=int(blocking.shape[0]),
    )


# --------------------------------------------------------------------------------------
# The graph
# --------------------------------------------------------------------------------------


def _solve_pruned(s, g, goal_radius, centres, radii, ylo, yhi):
    """:func:`_solve` on the discs that can matter, exactly.

    Every point p of a path of length L from s into the goal region satisfies
    ``|s - p| + |p - g| - goal_radius <= L`` (the path from s to p is at least |s - p|,
    from p into the region at least |p - g| - goal_radius). So for a bound U, the discs
    entirely outside that ellipse, ``|s - c| + |c - g| - 2 R > U + goal_radius``, can
    neither block nor carry a path of length <= U: if the problem without them has a
    solution of length <= U, that solution is feasible with them and optimal. U starts
    just above the straight line (the generated forests bend it by 0.5-1%) and grows until the
    pruned solution fits under it; the last round keeps every disc.
    """
    straight = max(float(np.hypot(*(g - s))) - goal_radius, 0.0)
    reach = np.hypot(*(centres - s).T) + np.hypot(*(centres - g).T) - 2 * radii - goal_radius
    for factor, slack in ((1.01, 0.2), (1.05, 0.5), (1.3, 2.0)):
        bound = factor * straight + slack
        keep = reach <= bound
        if keep.all():
            break
        length, waypoints = _solve(s, g, goal_radius, centres[keep], radii[keep], ylo, yhi)
        if length <= bound:
            return length, waypoints
    return _solve(s, g, goal_radius, centres, radii, ylo, yhi)


def _solve(s, g, goal_radius, centres, radii, ylo, yhi):
    """(d_star, (K, 2) waypoints) of the planar problem; (inf, (0, 2)) without a path."""
    none = (math.inf, np.zeros((0, 2)))
    to_goal = float(np.hypot(*(g - s)))
    if to_goal <= goal_radius:
        return 0.0, s[None, :].copy()
    if not _segment_free(s[0], s[1], s[0], s[1], centres, radii, ylo, yhi):
        return none  # the start is inside an inflated trunk or beyond a wall

    # Nodes: 0 the start, 1 the goal region (terminal), then points on discs.
    node_disc = [np.array([-1, -1])]
    node_angle = [np.array([np.nan, np.nan])]
    edges_u, edges_v, edges_w, edges_arc = [], [], [], []
    goal_entry = {}  # terminal-edge source node -> where it enters the goal region
    count = 2

    def new_nodes(discs, angles):
        nonlocal count
        ids = np.arange(count, count + len(discs))
        count += len(discs)
        node_disc.append(np.asarray(discs, dtype=np.int64))
        node_angle.append(np.asarray(angles, dtype=np.float64))
        return ids

    def add_edges(u, v, w, arc_from=None):
        """Edges u-v of length w; for arcs, arc_from is the node the arc leaves ccw."""
        u = np.asarray(u, dtype=np.int64).reshape(-1)
        edges_u.append(u)
        edges_v.append(np.asarray(v, dtype=np.int64).reshape(-1))
        edges_w.append(np.broadcast_to(np.asarray(w, dtype=np.float64), u.shape).copy())
        edges_arc.append(np.full(u.shape, -1) if arc_from is None else arc_from)

    # Straight to the goal region.
    f = (to_goal - goal_radius) / to_goal
    entry = s + (g - s) * f
    if _segment_free(s[0], s[1], entry[0], entry[1], centres, radii, ylo, yhi):
        add_edges(0, 1, to_goal - goal_radius)
        goal_entry[0] = entry

    if centres.shape[0] > 0:
        # For each disc, the others nearest first by surface distance (_segment_free_near).
        gaps = np.hypot(*(centres[:, None, :] - centres[None, :, :]).transpose(2, 0, 1)) - radii
        near = np.argsort(gaps, axis=1)
        reach = np.take_along_axis(gaps, near, axis=1)
        bit = _bitangents(centres, radii, near, reach, ylo, yhi)
        if len(bit):
            a = new_nodes(bit[:, 0], bit[:, 1])
            b = new_nodes(bit[:, 2], bit[:, 3])
            add_edges(a, b, bit[:, 4])
        st = _point_tangents(s[0], s[1], -1, centres, radii, ylo, yhi, -1.0)
        if len(st):
            ids = new_nodes(st[:, 0], st[:, 1])
            add_edges(np.zeros(len(ids)), ids, st[:, 2])
        gt = _point_tangents(g[0], g[1], -1, centres, radii, ylo, yhi, goal_radius)
        if len(gt):
            ids = new_nodes(gt[:, 0], gt[:, 1])
            add_edges(ids, np.ones(len(ids)), gt[:, 2])
        # Where the goal circle crosses an inflated disc: terminal nodes on that disc.
        for i, angle in _goal_crossings(g, goal_radius, centres, radii, ylo, yhi):
            q = centres[i] + radii[i] * np.array([math.cos(angle), math.sin(angle)])
            (qid,) = new_nodes([i], [angle])
            add_edges(qid, 1, 0.0)
            goal_entry[int(qid)] = q
            if _segment_free(s[0], s[1], q[0], q[1], centres, radii, ylo, yhi):
                add_edges(0, qid, float(np.hypot(*(q - s))))
            qt = _point_tangents(q[0], q[1], i, centres, radii, ylo, yhi, -1.0)
            if len(qt):
                ids = new_nodes(qt[:, 0], qt[:, 1])
                add_edges(np.full(len(ids), qid), ids, qt[:, 2])

    disc_of = np.concatenate(node_disc)
    angle_of = np.mod(np.concatenate(node_angle), TWO_PI)
    arcs = _arcs(disc_of, angle_of, centres, radii, ylo, yhi)
    if arcs is not None:
        add_edges(arcs[0], arcs[1], arcs[2], arc_from=arcs[0])
    if not edges_u:
        return none
    u = np.concatenate(edges_u)
    v = np.concatenate(edges_v)
    w = np.concatenate(edges_w)
    arc_from = np.concatenate(edges_arc)
    # One edge per pair (the shortest): csr_matrix would sum duplicates.
    lo, hi = np.minimum(u, v), np.maximum(u, v)
    order = np.lexsort((w, hi, lo))
    lo, hi, w, arc_from = lo[order], hi[order], w[order], arc_from[order]
    first = np.ones(len(lo), dtype=bool)
    first[1:] = (lo[1:] != lo[:-1]) | (hi[1:] != hi[:-1])
    lo, hi, w, arc_from = lo[first], hi[first], w[first], arc_from[first]
    keys = lo * count + hi  # sorted: lexsort ordered by (lo, hi)
    # Zero-length edges (coincident nodes) must stay edges, not empty entries.
    graph = csr_matrix((np.maximum(w, 1e-12), (lo, hi)), shape=(count, count))
    dist, pred = dijkstra(graph, directed=False, indices=0, return_predecessors=True)
    if not math.isfinite(dist[1]):
        return none
    chain = [1]
    while chain[-1] != 0:
        chain.append(int(pred[chain[-1]]))
    chain.reverse()
    p_nodes = np.array(chain[:-1])
    q_nodes = np.array(chain[1:])
    at = np.searchsorted(keys, np.minimum(p_nodes, q_nodes) * count + np.maximum(p_nodes, q_nodes))
    points = [s]
    for p, q, k in zip(p_nodes, q_nodes, at, strict=True):
        if q == 1:
            if p in goal_entry:
                points.append(goal_entry[p])
            else:
                points.append(_entry(_xy(p, disc_of, angle_of, s, centres, radii), g, goal_radius))
        elif arc_from[k] >= 0:
            points.extend(
                _arc_points(p, q, arc_from[k] == p, disc_of, angle_of, centres, radii)[1:]
            )
        else:
            points.append(_xy(q, disc_of, angle_of, s, centres, radii))
    # The length from the edges themselves (Dijkstra's sum carries the zero-length floor).
    return float(w[at].sum()), np.array(points)


def _goal_crossings(g, goal_radius, centres, radii, ylo, yhi):
    """(disc, angle) of the points where the goal circle crosses an inflated disc's
    circle, kept when they lie in no other disc and inside the walls."""
    out = []
    d = np.hypot(centres[:, 0] - g[0], centres[:, 1] - g[1])
    for i in np.nonzero((d < radii + goal_radius) & (d > np.abs(radii - goal_radius)))[0]:
        phi = math.atan2(g[1] - centres[i, 1], g[0] - centres[i, 0])
        cos_b = (d[i] ** 2 + radii[i] ** 2 - goal_radius**2) / (2 * d[i] * radii[i])
        beta = math.acos(min(max(cos_b, -1.0), 1.0))
        for angle in (phi - beta, phi + beta):
            q = centres[i] + radii[i] * np.array([math.cos(angle), math.sin(angle)])
            others = np.hypot(centres[:, 0] - q[0], centres[:, 1] - q[1]) < radii - _EPS
            others[i] = False
            if not others.any() and ylo - _EPS <= q[1] <= yhi + _EPS:
                out.append((int(i), angle))
    return out


def _arcs(disc_of, angle_of, centres, radii, ylo, yhi):
    """Arc edges (u, v, length) between neighbouring nodes of each disc that no other
    disc or wall cuts; None when no disc holds two nodes."""
    on_disc = np.nonzero(disc_of >= 0)[0]
    if len(on_disc) < 2:
        return None
    order = on_disc[np.lexsort((angle_of[on_disc], disc_of[on_disc]))]
    d = disc_of[order]
    a = angle_of[order]
    # Next node on the same disc (cyclically): within a disc group the next index, the
    # last of a group wraps to the group's first.
    starts = np.r_[0, np.nonzero(d[1:] != d[:-1])[0] + 1]
    ends = np.r_[starts[1:], len(d)]
    nxt = np.arange(1, len(d) + 1)
    nxt[ends - 1] = starts
    sweep = np.mod(a[nxt] - a, TWO_PI)
    sizes = (ends - starts)[np.repeat(np.arange(len(starts)), ends - starts)]
    keep = sizes >= 2  # a lone node has no arc; two nodes have both arcs (dedup picks)
    blocked = np.zeros(len(d), dtype=bool)
    group_disc = d[starts]
    for disc, centre in _blocked_centres(centres, radii, ylo, yhi):
        g = np.searchsorted(group_disc, disc)
        if g < len(group_disc) and group_disc[g] == disc:
            lo, hi = starts[g], ends[g]
            blocked[lo:hi] |= np.mod(centre - a[lo:hi], TWO_PI) < sweep[lo:hi]
    keep &= ~blocked
    u = order[keep]
    v = order[nxt[keep]]
    return u, v, radii[d[keep]] * sweep[keep]


def _blocked_centres(centres, radii, ylo, yhi):
    """(disc, angle) of the middle of every arc of a disc's circle that lies inside
    another disc or beyond a wall (no node lies inside such an arc, so an edge between
    neighbouring nodes is cut exactly when it contains the middle of one)."""
    diff = centres[None, :, :] - centres[:, None, :]
    dist = np.hypot(diff[..., 0], diff[..., 1])
    crossing = (dist < radii[:, None] + radii[None, :]) & (
        dist > np.abs(radii[:, None] - radii[None, :])
    )
    i, k = np.nonzero(crossing)
    discs = [
        i,
        np.nonzero(centres[:, 1] + radii > yhi)[0],
        np.nonzero(centres[:, 1] - radii < ylo)[0],
    ]
    angles = [
        np.arctan2(diff[i, k, 1], diff[i, k, 0]),
        np.full(len(discs[1]), math.pi / 2),
        np.full(len(discs[2]), -math.pi / 2),
    ]
    return list(zip(np.concatenate(discs).tolist(), np.concatenate(angles).tolist(), strict=True))


def _xy(node, disc_of, angle_of, s, centres, radii):
    if node == 0:
        return s
    i = disc_of[node]
    return centres[i] + radii[i] * np.array([math.cos(angle_of[node]), math.sin(angle_of[node])])


def _entry(p, g, goal_radius):
    """Where the segment from p towards the goal centre g enters the goal circle."""
    d = float(np.hypot(*(g - p)))
    if d <= goal_radius:
        return p
    return p + (g - p) * ((d - goal_radius) / d)


def _arc_points(p, q, counterclockwise, disc_of, angle_of, centres, radii):
    """Points along the arc edge from node p to node q on their disc, counterclockwise
    from p or (``counterclockwise`` False) clockwise."""
    i = disc_of[p]
    a0, a1 = angle_of[p], angle_of[q]
    sweep = np.mod(a1 - a0, TWO_PI) if counterclockwise else -np.mod(a0 - a1, TWO_PI)
    n = max(2, math.ceil(abs(sweep) / _ARC_STEP) + 1)
    angles = a0 + np.linspace(0.0, sweep, n)
    return centres[i] + radii[i] * np.stack([np.cos(angles), np.sin(angles)], axis=1)


def _narrowest_gap(waypoints, trunks, y_low, y_high):
    """See :attr:`OptimalPath.narrowest_gap`.

    Where the path crosses the segment between trunks i and j (at a point outside both),
    ``|c_i - x| <= gap + r_i``: both trunks lie within ``gap + r`` of the path. So the
    pairs of the trunks near the path give a bound G, and only trunks within ``G + r``
    of the path can hold a narrower crossed pair (a second round if that set is larger).
    """
    width = y_high - y_low
    if len(waypoints) < 2:
        return math.nan
    m = trunks.shape[0]
    if m == 0:
        return width
    c = trunks[:, :2]
    r = trunks[:, 2]
    p0 = waypoints[:-1]
    p1 = waypoints[1:]
    to_path = _point_polyline_distance(c, p0, p1)
    # Trunk to wall: the perpendicular from the axis to each wall.
    a = np.concatenate([c, c])
    b = np.concatenate([np.c_[c[:, 0], np.full(m, y_high)], np.c_[c[:, 0], np.full(m, y_low)]])
    walls = _narrowest_crossed(a, b, np.r_[y_high - c[:, 1] - r, c[:, 1] - r - y_low], p0, p1)
    best = min(width, walls)
    near = to_path <= 1.5 + r
    done = np.zeros(m, dtype=bool)
    while True:
        pick = np.nonzero(near)[0]
        if len(pick) >= 2:
            i, j = np.triu_indices(len(pick), 1)
            i, j = pick[i], pick[j]
            fresh = ~(done[i] & done[j])  # pairs not searched in an earlier round
            i, j = i[fresh], j[fresh]
            gap = np.hypot(*(c[i] - c[j]).T) - r[i] - r[j]
            best = min(best, _narrowest_crossed(c[i], c[j], gap, p0, p1))
        done |= near
        near = to_path <= best + r
        if not (near & ~done).any():
            return float(best)


def _narrowest_crossed(a, b, gap, p0, p1):
    """The smallest gap whose segment a-b the path p0-p1 crosses; inf if none."""
    keep = np.isfinite(gap)
    a, b, gap = a[keep], b[keep], gap[keep]
    # Narrowest first, in chunks: the first chunk with a crossed pair holds the answer.
    order = np.argsort(gap)
    for chunk in np.array_split(order, max(1, len(order) // 64)):
        if len(chunk) == 0:
            continue
        hit = _crosses(a[chunk], b[chunk], p0, p1).any(axis=1)
        if hit.any():
            return float(gap[chunk[hit]].min())
    return math.inf


def _point_polyline_distance(points, p0, p1):
    """(N,) distance from each point to the polyline of segments p0_s-p1_s [m]."""
    d = p1 - p0
    l2 = np.maximum((d**2).sum(axis=1), 1e-300)
    rel = points[:, None, :] - p0[None, :, :]
    t = np.clip((rel * d[None]).sum(axis=2) / l2[None], 0.0, 1.0)
    off = rel - t[..., None] * d[None]
    return np.sqrt((off**2).sum(axis=2)).min(axis=1)


def _crosses(a, b, p0, p1):
    """(G, S) whether segment a_g-b_g crosses segment p0_s-p1_s (touching counts: the
    path may pass exactly through a sample point on the segment; collinear does not)."""

    def orient(o, x, y):
        return (x[..., 0] - o[..., 0]) * (y[..., 1] - o[..., 1]) - (x[..., 1] - o[..., 1]) * (
            y[..., 0] - o[..., 0]
        )

    A, B = a[:, None, :], b[:, None, :]
    P, Q = p0[None, :, :], p1[None, :, :]
    d1 = orient(A, B, P)
    d2 = orient(A, B, Q)
    d3 = orient(P, Q, A)
    d4 = orient(P, Q, B)
    return (d1 * d2 <= 0) & (d3 * d4 <= 0) & ((d1 != 0) | (d2 != 0))


def _trees(trees) -> np.ndarray:
    arr = np.asarray(trees, dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, 4))
    if arr.ndim != 2 or arr.shape[1] != 4 or not np.all(np.isfinite(arr)):
        raise ValueError(
            f"trees has shape {arr.shape}: expected finite (N, 4) rows [x, y, radius, height] "
            "in metres (Forest.trees; np.empty((0, 4)) for none)."
        )
    return np.ascontiguousarray(arr)


def _point(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}={value!r} is invalid: expected 3 finite numbers (x, y, z) [m].")
    return arr
