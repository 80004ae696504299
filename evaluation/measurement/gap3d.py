"""The narrowest gap a 3D optimal path flies through (measurement side: reads ground truth).

The 2D figure (:attr:`evaluation.measurement.optimal_path.OptimalPath.narrowest_gap`) is
the smallest surface-to-surface distance between two obstacles on opposite sides of the
optimal path: over the pairs whose connecting segment the path crosses. In 3D a curve
almost never crosses a given segment, so the figure is stated through the free segments
that pass through the path instead:

**Definition.** A *gap chord* at a point x of the path is a straight segment a-b through
x (x between a and b) that is free (it meets no shape between its ends) and whose ends lie
on two surfaces that face each other across it: each end meets its surface within
:data:`FACING_ANGLE` (30 degrees) of that surface's normal. ``narrowest_gap`` is the
shortest gap chord over every point of the path, from the start to where the path enters
the goal region, and every direction [m]. The surfaces are the **true** ones: capsules,
spheres, the terrain (the floor) and the flight volume's two lateral sides and ceiling
(the 2D figure's walls, plus the ceiling); the x ends of the volume are not walls. The
vehicle's radius is **not** subtracted (as in 2D): a vehicle of diameter ``2 r`` fits
through any gap the path at radius ``r`` flies, so the figure is at least ``2 r``.

Why the facing condition: a chord across the corner where two surfaces meet (the ground
and a trunk standing on it, the ceiling and a wall) is not a gap, since the two surfaces
touch; its ends meet them at incidences that add up to the corner's angle (90 degrees
for a vertical trunk on flat ground), so one of them exceeds 30 degrees. Two surfaces that
open at less than 60 degrees (the ground under a log raised at one end) still form a gap.
A pair of surfaces facing each other across the path is met head on by the shortest
chord between them, so the figure does not depend on the exact angle for the gaps it is
meant for.

**On trunk-only worlds** (vertical trunks above the ceiling, flat ground, the path in a
horizontal plane) the figure equals ``min(2D narrowest_gap, ceiling height)``: where the
path crosses the axis segment of trunks i and j, the horizontal chord along it is exactly
``|c_i - c_j| - r_i - r_j`` and meets both trunks head on; conversely any free chord
through the path between two trunks (or a trunk and a lateral side) projects onto a free
horizontal chord no longer than itself, which a shortest path can cross only where it
also crosses the pair's axis segment (an excursion across a free segment and back could
be cut short along it), so it is no shorter than a gap the 2D figure counts; chords to
the ground or the ceiling from a trunk or a side meet the corner and fail the facing
test, and the one from the ground to the ceiling is the ceiling's height.
``tests/test_gap3d.py`` checks that agreement against the exact 2D figure.

**How it is found.** The path is sampled every :data:`SAMPLE_SPACING`; at each sample,
chords along :data:`DIRECTIONS` directions spread evenly over a hemisphere are ranged
exactly (:func:`uav_nav_gym.geometry3d.ray_shape`, ``ray_terrain`` and the planes of the
sides and ceiling; each end's normal in closed form), only out to the shortest chord so
far plus a margin. The :data:`REFINED` best local candidates are then refined by a
compass search over the position along the path and the chord's direction (steps halved
to 1e-7 m and 1e-7 rad), keeping the facing condition. The result is the length of a real
gap chord, so an upper bound on the exact minimum; on trunk-only worlds it lies within
1e-6 m of it (the tests' tolerance is 1e-4 m).
"""

from __future__ import annotations

import itertools
import math
from typing import NamedTuple

import numba
import numpy as np

from uav_nav_gym.geometry3d import Scene, ray_shape, ray_terrain, shape_of, terrain_grid

__all__ = ["FACING_ANGLE", "NarrowestGap3D", "narrowest_gap3d"]

FACING_ANGLE = math.radians(30.0)
"""A gap chord's ends meet their surfaces within this angle of the normal [rad]."""
SAMPLE_SPACING = 0.1
"""Path samples of the coarse pass at most this far apart [m] (the refinement moves
between them)."""
DIRECTIONS = 400
"""Chord directions per sample of the coarse pass, spread over a hemisphere."""
REFINED = 6
"""Candidates of the coarse pass refined (the best sample of each run of samples)."""
# Coarse chords are kept up to this much longer than the best so far [m]: the coarse
# pass overestimates a chord by its direction's and position's offset from the best.
_MARGIN = 0.1
# Compass search: first and last steps along the path [m] and of the direction [rad].
_FIRST_STEP = (0.05, 0.05)
_LAST_STEP = 1e-7

# What a ray's end lies on.
_NOTHING, _SHAPE, _TERRAIN, _SIDE_LOW, _SIDE_HIGH, _CEILING = range(6)


class NarrowestGap3D(NamedTuple):
    """The narrowest gap chord of a path (module docstring).

    Attributes:
        width: its length [m]; inf when no point of the path has a gap chord, NaN without
            a path.
        ends: (2, 3) float64 world frame [m], its two ends on the surfaces (NaN without).
        at: (3,) float64 world frame [m], the path point it passes through (NaN without).
    """

    width: float
    ends: np.ndarray
    at: np.ndarray


@numba.njit(cache=True)
def _near_shapes(x, reach, bounds):
    """Indices (rows of ``Scene.bounds``) of the shapes whose bounding sphere comes within
    ``reach`` [m] of x (3,)."""
    near = np.empty(bounds.shape[0], dtype=np.int64)
    count = 0
    for k in range(bounds.shape[0]):
        d = math.sqrt(
            (bounds[k, 0] - x[0]) ** 2 + (bounds[k, 1] - x[1]) ** 2 + (bounds[k, 2] - x[2]) ** 2
        )
        if d - bounds[k, 3] <= reach:
            near[count] = k
            count += 1
    return near[:count]


@numba.njit(cache=True)
def _first_hit(x, u, limit, scene, near, walls):
    """(distance [m], what, shape index) of the first surface along the ray x + t u,
    t in [0, limit]; (inf, _NOTHING, -1) when none. ``walls`` (3,): the lateral sides'
    y and the ceiling's z [m]."""
    ray = (x[0], x[1], x[2], u[0], u[1], u[2])
    best, what, index = math.inf, _NOTHING, -1
    if scene.cell_top.shape[0] > 0:
        t = ray_terrain(ray, limit, scene.heights, scene.cell_top, terrain_grid(scene))
        if t <= limit:
            best, what = t, _TERRAIN
    for n in range(near.shape[0]):
        ball, capsule, is_capsule = shape_of(scene.bounds, scene.capsules, near[n])
        t = ray_shape(ray, ball, capsule, is_capsule, min(best, limit))
        if t < best and t <= limit:
            best, what, index = t, _SHAPE, near[n]
    if u[1] < -1e-12:
        t = (walls[0] - x[1]) / u[1]
        if t < best and t <= limit:
            best, what = t, _SIDE_LOW
    elif u[1] > 1e-12:
        t = (walls[1] - x[1]) / u[1]
        if t < best and t <= limit:
            best, what = t, _SIDE_HIGH
    if u[2] > 1e-12:
        t = (walls[2] - x[2]) / u[2]
        if t < best and t <= limit:
            best, what = t, _CEILING
    return best, what, index


@numba.njit(cache=True)
def _facing(p, u, what, index, scene, cos_facing):
    """Whether the ray along u (3,) that ends at p (3,) on ``what`` meets it within the
    facing angle of its outward normal."""
    nx, ny, nz = 0.0, 0.0, 0.0
    if what == _SIDE_LOW:
        ny = 1.0
    elif what == _SIDE_HIGH:
        ny = -1.0
    elif what == _CEILING:
        nz = -1.0
    elif what == _TERRAIN:
        # The hit triangle's plane (the cell split of geometry3d.terrain_height).
        cells_x, cells_y = scene.cell_top.shape
        s = (p[0] - scene.origin[0]) / scene.cell
        t = (p[1] - scene.origin[1]) / scene.cell
        i = min(max(math.floor(s), 0), cells_x - 1)
        j = min(max(math.floor(t), 0), cells_y - 1)
        h = scene.heights
        if s - i >= t - j:
            gx, gy = h[i + 1, j] - h[i, j], h[i + 1, j + 1] - h[i + 1, j]
        else:
            gx, gy = h[i + 1, j + 1] - h[i, j + 1], h[i, j + 1] - h[i, j]
        nx, ny, nz = -gx / scene.cell, -gy / scene.cell, 1.0
    elif what == _SHAPE:
        n_caps = scene.capsules.shape[0]
        if index < n_caps:
            cap = scene.capsules[index]
            dx, dy, dz = cap[3] - cap[0], cap[4] - cap[1], cap[5] - cap[2]
            ll = dx * dx + dy * dy + dz * dz
            f = 0.0
            if ll > 0.0:
                f = ((p[0] - cap[0]) * dx + (p[1] - cap[1]) * dy + (p[2] - cap[2]) * dz) / ll
                f = min(max(f, 0.0), 1.0)
            nx = p[0] - cap[0] - f * dx
            ny = p[1] - cap[1] - f * dy
            nz = p[2] - cap[2] - f * dz
        else:
            sph = scene.spheres[index - n_caps]
            nx, ny, nz = p[0] - sph[0], p[1] - sph[1], p[2] - sph[2]
    else:
        return False
    norm = math.sqrt(nx * nx + ny * ny + nz * nz)
    if norm <= 0.0:
        return False
    return -(nx * u[0] + ny * u[1] + nz * u[2]) / norm >= cos_facing


@numba.njit(cache=True)
def _chord(x, u, limit, scene, near, walls, cos_facing):
    """The gap chord through x along +-u (3,) unit: its length [m] and its two ends, or
    inf when it is longer than ``limit``, open at an end, or not facing at both."""
    a = np.full(3, np.nan)
    b = np.full(3, np.nan)
    t_plus, what_plus, index_plus = _first_hit(x, u, limit, scene, near, walls)
    if t_plus > limit:
        return math.inf, a, b
    back = -u
    t_minus, what_minus, index_minus = _first_hit(x, back, limit - t_plus, scene, near, walls)
    if t_plus + t_minus > limit:
        return math.inf, a, b
    a = x + t_plus * u
    b = x + t_minus * back
    if not _facing(a, u, what_plus, index_plus, scene, cos_facing):
        return math.inf, a, b
    if not _facing(b, back, what_minus, index_minus, scene, cos_facing):
        return math.inf, a, b
    return t_plus + t_minus, a, b


@numba.njit(cache=True)
def _coarse(samples, directions, scene, walls, cos_facing, cap, margin):
    """Per sample (S, 3): the shortest gap chord over ``directions`` (N, 3) [m] and its
    direction's index, or (inf, -1) where none is within the best so far + ``margin``
    (or within ``cap``)."""
    count = samples.shape[0]
    widths = np.full(count, np.inf)
    which = np.full(count, -1, dtype=np.int64)
    best = cap
    for s in range(count):
        x = samples[s]
        limit = min(best + margin, cap)
        near = _near_shapes(x, limit, scene.bounds)
        for d in range(directions.shape[0]):
            w, _, _ = _chord(
                x, directions[d], min(limit, widths[s]), scene, near, walls, cos_facing
            )
            if w < widths[s]:
                widths[s] = w
                which[s] = d
        best = min(best, widths[s])
    return widths, which


@numba.njit(cache=True)
def _chord_at(x, u, scene, walls, cos_facing, limit):
    """:func:`_chord` through x along +-u, out to ``limit`` [m]."""
    near = _near_shapes(x, limit, scene.bounds)
    return _chord(x, u, limit, scene, near, walls, cos_facing)


def _hemisphere(count: int) -> np.ndarray:
    """(count, 3) unit vectors spread evenly over the upper hemisphere (a golden spiral
    in height, so equal areas): a chord along u is the chord along -u."""
    k = np.arange(count) + 0.5
    z = k / count
    angle = k * math.pi * (3.0 - math.sqrt(5.0))
    ring = np.sqrt(1.0 - z * z)
    return np.column_stack([ring * np.cos(angle), ring * np.sin(angle), z])


class _Polyline:
    """Points of a polyline by arc length."""

    def __init__(self, points: np.ndarray) -> None:
        self.points = points
        self.cumulative = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
        self.length = float(self.cumulative[-1])

    def at(self, s: float) -> np.ndarray:
        s = min(max(s, 0.0), self.length)
        k = int(
            np.clip(np.searchsorted(self.cumulative, s, side="right") - 1, 0, len(self.points) - 2)
        )
        span = self.cumulative[k + 1] - self.cumulative[k]
        f = 0.0 if span <= 0 else (s - self.cumulative[k]) / span
        return self.points[k] + f * (self.points[k + 1] - self.points[k])

    def samples(self, spacing: float) -> np.ndarray:
        """Arc lengths every ``spacing`` at most, every vertex included."""
        values = [self.cumulative]
        for a, b in itertools.pairwise(self.cumulative):
            n = math.ceil((b - a) / spacing)
            values.append(a + (b - a) * np.arange(1, n) / max(n, 1))
        return np.unique(np.concatenate(values))


def _basis(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(u, e1)


def _refine(line, s, u, scene, walls, cos_facing, limit):
    """Compass search from (s, u) over the arc length and the direction, among the chords
    up to ``limit`` [m]; returns (width, s, u, ends)."""
    best, a, b = _chord_at(line.at(s), u, scene, walls, cos_facing, limit)
    if not math.isfinite(best):
        return best, s, u, np.array([a, b])
    step_s, step_u = _FIRST_STEP
    while step_s > _LAST_STEP or step_u > _LAST_STEP:
        moved = False
        e1, e2 = _basis(u)
        for ds, turn in (
            (step_s, None), (-step_s, None), (0.0, e1), (0.0, -e1), (0.0, e2), (0.0, -e2),
        ):  # fmt: skip
            s_new = min(max(s + ds, 0.0), line.length)
            u_new = u if turn is None else u + step_u * turn
            u_new = u_new / np.linalg.norm(u_new)
            w, a_new, b_new = _chord_at(line.at(s_new), u_new, scene, walls, cos_facing, best)
            if w < best:
                best, s, u, a, b = w, s_new, u_new, a_new, b_new
                moved = True
                break
        if not moved:
            step_s *= 0.5
            step_u *= 0.5
    return best, s, u, np.array([a, b])


def narrowest_gap3d(scene: Scene, waypoints, bounds, goal, goal_radius: float) -> NarrowestGap3D:
    """The narrowest gap the path ``waypoints`` flies through (module docstring).

    Args:
        scene: the true shapes and terrain (``Forest3D.scene``).
        waypoints: (K, 3) world frame [m], the path from the start (as
            :attr:`~evaluation.measurement.optimal_path3d.OptimalPath3D.waypoints`);
            the part inside the goal region is left out.
        bounds: (2, 3) the flight volume's low and high corners [m]; its lateral sides
            (y) and ceiling are surfaces.
        goal: (3,) the goal region's centre [m].
        goal_radius: its radius [m] (> 0).

    Returns:
        A :class:`NarrowestGap3D`.
    """
    none = NarrowestGap3D(math.nan, np.full((2, 3), np.nan), np.full(3, np.nan))
    points = np.asarray(waypoints, dtype=np.float64).reshape(-1, 3)
    box = np.asarray(bounds, dtype=np.float64)
    if box.shape != (2, 3):
        raise ValueError(f"bounds has shape {box.shape}: expected (2, 3) low and high corners [m].")
    centre = np.asarray(goal, dtype=np.float64)
    if len(points) < 2:
        return none
    points = _until_goal(points, centre, float(goal_radius))
    if len(points) < 2:
        return none
    line = _Polyline(points)
    walls = np.array([box[0, 1], box[1, 1], box[1, 2]])
    cos_facing = math.cos(FACING_ANGLE)
    # No chord inside the volume is longer than its diagonal.
    cap = float(np.linalg.norm(box[1] - box[0]))
    arcs = line.samples(SAMPLE_SPACING)
    samples = np.array([line.at(s) for s in arcs])
    directions = _hemisphere(DIRECTIONS)
    widths, which = _coarse(samples, directions, scene, walls, cos_facing, cap, _MARGIN)
    if not np.isfinite(widths).any():
        return NarrowestGap3D(math.inf, none.ends, none.at)
    best = (math.inf, 0.0, directions[0], none.ends)
    for k in _candidates(widths, _MARGIN):
        start = (float(arcs[k]), directions[which[k]])
        found = _refine(line, *start, scene, walls, cos_facing, widths[k] + _MARGIN)
        if found[0] < best[0]:
            best = found
    width, s, _, ends = best
    return NarrowestGap3D(float(width), ends, line.at(s))


def _until_goal(points: np.ndarray, goal: np.ndarray, radius: float) -> np.ndarray:
    """The polyline up to where it first enters the ball of ``radius`` around ``goal``."""
    kept = [points[0]]
    if np.linalg.norm(points[0] - goal) <= radius:
        return np.array(kept)
    for a, b in itertools.pairwise(points):
        d = b - a
        f = a - goal
        aa, bb, cc = d @ d, 2 * f @ d, f @ f - radius * radius
        disc = bb * bb - 4 * aa * cc
        if aa > 0 and disc >= 0:
            t = (-bb - math.sqrt(disc)) / (2 * aa)
            if 0.0 <= t <= 1.0:
                kept.append(a + t * d)
                return np.array(kept)
        kept.append(b)
    return np.array(kept)


def _candidates(widths: np.ndarray, margin: float) -> list[int]:
    """Samples to refine: the best of each run of consecutive samples within ``margin``
    of the coarse minimum, the :data:`REFINED` best runs."""
    near = widths <= widths.min() + margin
    runs = []
    k = 0
    while k < len(widths):
        if near[k]:
            end = k
            while end + 1 < len(widths) and near[end + 1]:
                end += 1
            runs.append(k + int(np.argmin(widths[k : end + 1])))
            k = end + 1
        else:
            k += 1
    runs.sort(key=lambda i: widths[i])
    return runs[:REFINED]
