"""The forest: vertical trunks on flat ground, its generation from a seed, and clearance.

Frames and units: world frame (x forward along the course, y left, z up), metres.
A forest is a frozen :class:`Forest` of trunks, each a vertical solid cylinder
``[x, y, radius, height]`` standing on the ground ``z = 0`` and reaching ``z = height``,
plus the start and goal of the flight. Everything here is a plain function over frozen
data; the env is the only holder of mutable state.

Generation (:func:`generate_forest`) is dart throwing: candidate trunks are drawn
uniformly over the forest rectangle and accepted in draw order when they keep
``min_gap`` to every accepted trunk and ``clear_radius`` to start and goal. The forest
is then checked for a collision-free route with :func:`path_exists` and regenerated
if it has none.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numba
import numpy as np

from uav_nav_gym.config import EnvConfig

__all__ = [
    "GRID_RESOLUTION",
    "PATH_MARGIN",
    "Forest",
    "cells_connected",
    "clearance",
    "clearance_kernel",
    "collides",
    "generate_forest",
    "nearest_trunk_distances",
    "path_exists",
    "trunk_distance",
    "validate_scene",
]

logger = logging.getLogger(__name__)

TREE_COLUMNS: tuple[str, ...] = ("x", "y", "radius", "height")
"""Meaning of the four columns of ``Forest.trees``."""

GRID_RESOLUTION = 0.1
"""Cell size of the occupancy grid used by :func:`path_exists` [m]."""

PATH_MARGIN = 0.05
"""Extra clearance beyond the vehicle radius that :func:`path_exists` demands [m]."""

# Candidates drawn per tree wanted before dart throwing gives up: at the presets'
# densities fewer than 3 per tree are needed, so hitting this bound means the forest
# cannot hold the requested number of trees with the requested gaps.
_CANDIDATES_PER_TREE = 50
_MIN_CANDIDATES = 1000


@dataclass(frozen=True, eq=False)
class Forest:
    """A frozen forest scene.

    Compared by identity (``eq=False``): field-wise ``==`` on arrays has no single truth
    value; compare ``trees``, ``start`` and ``goal`` with ``np.array_equal`` instead.

    Attributes:
        trees: (N, 4) float64, read-only, rows ``[x, y, radius, height]``, world frame [m].
            Trunk i is the solid cylinder of that radius around the vertical line through
            (x, y), from the ground ``z = 0`` up to ``z = height``. N may be 0.
        start: (3,) float64, read-only, world frame [m]: where the vehicle takes off.
        goal: (3,) float64, read-only, world frame [m]: the centre of the goal region.
    """

    trees: np.ndarray
    start: np.ndarray
    goal: np.ndarray

    @property
    def num_trees(self) -> int:
        """N, the number of trunks."""
        return int(self.trees.shape[0])


def _frozen(array: np.ndarray) -> np.ndarray:
    """A read-only, C-contiguous float64 copy (the caller's array stays untouched)."""
    out = np.array(array, dtype=np.float64, order="C", copy=True)
    out.flags.writeable = False
    return out


# --------------------------------------------------------------------------------------
# Generation
# --------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _dart_throw(
    candidates: np.ndarray,
    start_xy: np.ndarray,
    goal_xy: np.ndarray,
    min_gap: float,
    clear_radius: float,
    n_wanted: int,
    placed: np.ndarray,
    n_placed: int,
) -> int:
    """Accept ``candidates`` in order into ``placed`` (rows from ``n_placed`` on).

    A candidate is accepted when its surface is at least ``min_gap`` from every
    accepted trunk's surface and at least ``clear_radius`` (horizontally) from start
    and goal. Stops at ``n_wanted`` trees. Returns the new number of placed trees.
    Sequential acceptance in draw order is what makes the result independent of how
    the candidate stream was chunked.
    """
    for k in range(candidates.shape[0]):
        if n_placed >= n_wanted:
            break
        x = candidates[k, 0]
        y = candidates[k, 1]
        r = candidates[k, 2]
        reach = r + clear_radius
        if (x - start_xy[0]) ** 2 + (y - start_xy[1]) ** 2 < reach * reach:
            continue
        if (x - goal_xy[0]) ** 2 + (y - goal_xy[1]) ** 2 < reach * reach:
            continue
        ok = True
        for j in range(n_placed):
            need = r + placed[j, 2] + min_gap
            if (x - placed[j, 0]) ** 2 + (y - placed[j, 1]) ** 2 < need * need:
                ok = False
                break
        if ok:
            for c in range(4):
                placed[n_placed, c] = candidates[k, c]
            n_placed += 1
    return n_placed


def _draw_candidates(rng: np.random.Generator, count: int, config: EnvConfig) -> np.ndarray:
    """(count, 4) candidate trunks ``[x, y, radius, height]`` drawn from ``rng``.

    One (count, 4) uniform draw, consumed row by row, so the candidate stream does not
    depend on how it is chunked into calls.
    """
    forest = config.forest
    low = np.array([0.0, -forest.width / 2, forest.radius_range[0], forest.height_range[0]])
    high = np.array(
        [forest.length, forest.width / 2, forest.radius_range[1], forest.height_range[1]]
    )
    return low + (high - low) * rng.random((count, 4))


def _place_trees(
    rng: np.random.Generator, config: EnvConfig, start: np.ndarray, goal: np.ndarray
) -> np.ndarray:
    """Dart-throw ``round(density * length * width)`` trunks; (N, 4) float64.

    If the density is too high for ``min_gap`` and ``clear_radius`` (the rectangle is
    jammed), stops after ``max(50 * wanted, 1000)`` candidates and returns the trees that
    fit, logging a warning: a forest with fewer trees than asked, not an endless loop.
    """
    forest = config.forest
    n_wanted = round(forest.density * forest.length * forest.width)
    placed = np.empty((n_wanted, 4), dtype=np.float64)
    if n_wanted == 0:
        return placed
    budget = max(_CANDIDATES_PER_TREE * n_wanted, _MIN_CANDIDATES)
    n_placed = 0
    drawn = 0
    start_xy = np.ascontiguousarray(start[:2])
    goal_xy = np.ascontiguousarray(goal[:2])
    while n_placed < n_wanted and drawn < budget:
        # Most forests fill from the first chunk; later chunks grow with the rejection rate.
        count = min(budget - drawn, max(64, 2 * (n_wanted - n_placed)))
        candidates = _draw_candidates(rng, count, config)
        drawn += count
        n_placed = _dart_throw(
            candidates,
            start_xy,
            goal_xy,
            float(forest.min_gap),
            float(forest.clear_radius),
            n_wanted,
            placed,
            n_placed,
        )
    if n_placed < n_wanted:
        logger.warning(
            "forest density %.3f trees/m^2 does not fit with min_gap=%.2f m and "
            "clear_radius=%.2f m: placed %d of %d trees after %d candidates; lower "
            "density or min_gap to get the full count",
            forest.density,
            forest.min_gap,
            forest.clear_radius,
            n_placed,
            n_wanted,
            drawn,
        )
    return placed[:n_placed]


def generate_forest(config: EnvConfig, rng: np.random.Generator) -> Forest:
    """A random traversable forest with its start and goal.

    Start is ``(-start_offset, U(-lateral_spread, lateral_spread), altitude)`` and goal
    ``(length + start_offset, U(...), altitude)``; trunk centres lie in
    ``0 <= x <= length``, ``|y| <= width / 2``, radius ~ U(radius_range), height ~
    U(height_range). Trunk surfaces keep ``min_gap`` from each other and ``clear_radius``
    (horizontally) from start and goal. If the density cannot be met with these gaps,
    as many trees as fit are placed (see the log warning).

    The whole scene is redrawn until :func:`path_exists` finds a route, at most
    ``forest.max_attempts`` times.

    Args:
        config: the env configuration (``config.forest`` drives generation).
        rng: the only source of randomness. Ignored (left untouched) when
            ``config.forest.fixed_seed`` is set: then ``np.random.default_rng(fixed_seed)``
            is used, so every call returns the same forest.

    Returns:
        A :class:`Forest`. The same ``rng`` state gives a bit-identical forest.

    Raises:
        RuntimeError: no traversable forest in ``max_attempts`` draws.
    """
    forest = config.forest
    if forest.fixed_seed is not None:
        rng = np.random.default_rng(forest.fixed_seed)
    spread = forest.lateral_spread
    for _ in range(forest.max_attempts):
        start_y, goal_y = rng.uniform(-spread, spread, size=2)
        start = np.array([-forest.start_offset, start_y, forest.altitude])
        goal = np.array([forest.length + forest.start_offset, goal_y, forest.altitude])
        trees = _place_trees(rng, config, start, goal)
        if path_exists(trees, start, goal, config):
            return Forest(trees=_frozen(trees), start=_frozen(start), goal=_frozen(goal))
    needed_gap = 2 * (config.vehicle.radius + PATH_MARGIN + GRID_RESOLUTION / math.sqrt(2.0))
    raise RuntimeError(
        f"no traversable forest found in forest.max_attempts={forest.max_attempts} draws "
        f"(density={forest.density}, min_gap={forest.min_gap}, "
        f"radius_range={forest.radius_range}, width={forest.width}, "
        f"vehicle.radius={config.vehicle.radius}); lower forest.density, raise "
        f"forest.min_gap above {needed_gap:.2f} m (the width the vehicle needs), "
        f"widen forest.width, or raise forest.max_attempts."
    )


# --------------------------------------------------------------------------------------
# Traversability
# --------------------------------------------------------------------------------------


def path_exists(trees: np.ndarray, start: np.ndarray, goal: np.ndarray, config: EnvConfig) -> bool:
    """Whether a collision-free flight from start to goal provably exists.

    A sufficient condition, not an exact one: it looks for a route in the horizontal
    slice at the start altitude (``start[2]``; generated forests fly start and goal at
    the same altitude). The slice of the flight volume is rasterised at
    :data:`GRID_RESOLUTION`; a trunk blocks it when its top is above
    ``altitude - vehicle.radius - PATH_MARGIN``, inflated by
    ``vehicle.radius + PATH_MARGIN + GRID_RESOLUTION / sqrt(2)`` so that the straight
    segments between 8-connected free cell centres keep ``PATH_MARGIN`` from every trunk
    (the last term covers diagonal steps that cut a blocked cell's corner). Cells closer
    than the same inflation to the flight volume's sides are blocked as well. A route
    exists when start and goal cells share a connected component (8-connectivity; a
    compiled flood fill from the start cell, :func:`cells_connected`, which answers as
    ``scipy.ndimage.label`` would at a fraction of its cost: ``tests/test_world.py``).

    Args:
        trees: (N, 4) ``[x, y, radius, height]`` world frame [m].
        start, goal: (3,) world frame [m].
        config: supplies ``vehicle.radius`` and ``flight_volume``.

    Returns:
        True when a route was found; False when none was (a route may still exist that
        this grid cannot certify, e.g. through a gap narrower than one cell of slack).
    """
    trees = np.asarray(trees, dtype=np.float64).reshape(-1, 4)
    start = np.asarray(start, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    (x_low, y_low, _), (x_high, y_high, _) = config.flight_volume
    h = GRID_RESOLUTION
    altitude = float(start[2])
    inflation = config.vehicle.radius + PATH_MARGIN + h / math.sqrt(2.0)

    nx = math.ceil((x_high - x_low) / h)
    ny = math.ceil((y_high - y_low) / h)
    xs = x_low + (np.arange(nx) + 0.5) * h
    ys = y_low + (np.arange(ny) + 0.5) * h
    free = np.ones((nx, ny), dtype=bool)
    free[(xs < x_low + inflation) | (xs > x_high - inflation), :] = False
    free[:, (ys < y_low + inflation) | (ys > y_high - inflation)] = False

    blocking = trees[trees[:, 3] > altitude - config.vehicle.radius - PATH_MARGIN]
    if blocking.shape[0] > 0:
        _stamp_disks(free, blocking[:, :2], blocking[:, 2] + inflation, x_low, y_low, h)

    start_cell = _cell_of(start, x_low, y_low, h, nx, ny)
    goal_cell = _cell_of(goal, x_low, y_low, h, nx, ny)
    if start_cell is None or goal_cell is None:
        return False
    if not (free[start_cell] and free[goal_cell]):
        return False
    return bool(cells_connected(free, start_cell[0], start_cell[1], goal_cell[0], goal_cell[1]))


@numba.njit(cache=True)
def _root(parent: np.ndarray, run: int) -> int:
    """Union-find root of ``run``, halving the path on the way."""
    while parent[run] != run:
        parent[run] = parent[parent[run]]
        run = parent[run]
    return run


@numba.njit(cache=True)
def cells_connected(free: np.ndarray, si: int, sj: int, gi: int, gj: int) -> bool:
    """Whether free cells (si, sj) and (gi, gj) of the (nx, ny) grid ``free`` are joined
    by a chain of free cells, each one of the previous one's 8 neighbours.

    Works on runs (maximal stretches of free cells along a row ``i``), not cells: two
    runs of neighbouring rows touch under 8-connectivity when their column ranges
    overlap or meet at a corner; a union-find over the runs then answers the question
    in time linear in the cells scanned, with a few thousand unions instead of a flood
    fill's visit of every cell.
    """
    nx, ny = free.shape
    if not (free[si, sj] and free[gi, gj]):
        return False
    most = nx * ((ny + 1) // 2)
    first = np.empty(most, dtype=np.int64)  # run r spans columns first[r]..last[r]
    last = np.empty(most, dtype=np.int64)
    row_start = np.empty(nx + 1, dtype=np.int64)  # runs of row i: row_start[i]..[i+1]-1
    count = 0
    start_run = goal_run = -1
    for i in range(nx):
        row_start[i] = count
        j = 0
        while j < ny:
            if not free[i, j]:
                j += 1
                continue
            begin = j
            while j < ny and free[i, j]:
                j += 1
            first[count], last[count] = begin, j - 1
            if i == si and begin <= sj < j:
                start_run = count
            if i == gi and begin <= gj < j:
                goal_run = count
            count += 1
    row_start[nx] = count
    parent = np.arange(count)
    for i in range(1, nx):
        a, a_end = row_start[i - 1], row_start[i]
        b, b_end = row_start[i], row_start[i + 1]
        while a < a_end and b < b_end:
            if first[b] <= last[a] + 1 and first[a] <= last[b] + 1:
                ra, rb = _root(parent, a), _root(parent, b)
                if ra != rb:
                    parent[ra] = rb
            # Step past the run that ends first: it cannot touch the other row's next run.
            if last[a] < last[b]:
                a += 1
            else:
                b += 1
    return _root(parent, start_run) == _root(parent, goal_run)


def _stamp_disks(
    free: np.ndarray, centres: np.ndarray, radii: np.ndarray, x_low: float, y_low: float, h: float
) -> None:
    """Mark cells whose centre lies within ``radii[i]`` of ``centres[i]`` as not free
    (each disk tested on the cells of its bounding box, compiled)."""
    k = math.ceil(2 * radii.max() / h) + 2
    _stamp_kernel(
        free,
        np.ascontiguousarray(centres[:, 0]),
        np.ascontiguousarray(centres[:, 1]),
        np.ascontiguousarray(radii),
        float(x_low),
        float(y_low),
        float(h),
        k,
    )


@numba.njit(cache=True)
def _stamp_kernel(
    free: np.ndarray,
    cx: np.ndarray,
    cy: np.ndarray,
    radii: np.ndarray,
    x_low: float,
    y_low: float,
    h: float,
    k: int,
) -> None:
    """:func:`_stamp_disks` on a k x k box of cells from each disk's lower-left cell."""
    nx, ny = free.shape
    for n in range(radii.shape[0]):
        r = radii[n]
        i0 = math.floor((cx[n] - r - x_low) / h)
        j0 = math.floor((cy[n] - r - y_low) / h)
        for i in range(max(i0, 0), min(i0 + k, nx)):
            dx = x_low + (i + 0.5) * h - cx[n]
            for j in range(max(j0, 0), min(j0 + k, ny)):
                dy = y_low + (j + 0.5) * h - cy[n]
                if dx * dx + dy * dy <= r * r:
                    free[i, j] = False


def _cell_of(
    point: np.ndarray, x_low: float, y_low: float, h: float, nx: int, ny: int
) -> tuple[int, int] | None:
    """Grid cell containing ``point`` (x, y), or None when it is outside the grid."""
    i = math.floor((point[0] - x_low) / h)
    j = math.floor((point[1] - y_low) / h)
    if 0 <= i < nx and 0 <= j < ny:
        return i, j
    return None


# --------------------------------------------------------------------------------------
# Clearance and collision
# --------------------------------------------------------------------------------------


def _as_float64(array: np.ndarray) -> np.ndarray:
    """``array`` as float64 without a copy when it already is one (the per-step case)."""
    if type(array) is np.ndarray and array.dtype == np.float64:
        return array
    return np.asarray(array, dtype=np.float64)


@numba.njit(cache=True, inline="always")
def trunk_distance(tree: np.ndarray, px: float, py: float, pz: float) -> float:
    """Signed distance from (px, py, pz) to a trunk [m]: exact outside, <= 0 inside.

    The trunk is the capped cylinder 0 <= z <= height; above the top the nearest point
    is on the top disk (or its rim), beside it on the side, below ground on the base.
    """
    d_side = math.sqrt((px - tree[0]) ** 2 + (py - tree[1]) ** 2) - tree[2]
    d_cap = max(pz - tree[3], -pz)
    outside = math.sqrt(max(d_side, 0.0) ** 2 + max(d_cap, 0.0) ** 2)
    return outside + min(max(d_side, d_cap), 0.0)


@numba.njit(cache=True)
def clearance_kernel(trees: np.ndarray, point: np.ndarray) -> float:
    """:func:`clearance` compiled, for compiled callers: ``trees`` (N, 4) and ``point``
    (3,) must already be float64."""
    best = np.inf
    for i in range(trees.shape[0]):
        d = trunk_distance(trees[i], point[0], point[1], point[2])
        if d < best:
            best = d
    return best


@numba.njit(cache=True)
def _distances_kernel(trees: np.ndarray, point: np.ndarray) -> np.ndarray:
    out = np.empty(trees.shape[0], dtype=np.float64)
    for i in range(trees.shape[0]):
        out[i] = trunk_distance(trees[i], point[0], point[1], point[2])
    return out


def clearance(trees: np.ndarray, point: np.ndarray) -> float:
    """Distance from ``point`` to the nearest trunk surface [m].

    Exact distance to each finite cylinder: the horizontal distance to the side for
    ``z <= height``, the distance to the top disk or its rim for ``z > height``. Zero on
    a surface, negative inside a trunk (minus the depth). The ground is not a trunk:
    compare ``point[2]`` with the vehicle radius for that (see :func:`collides`).

    Args:
        trees: (N, 4) float64 ``[x, y, radius, height]``, world frame [m].
        point: (3,) world frame [m].

    Returns:
        The clearance [m]; ``+inf`` when there are no trees.
    """
    return clearance_kernel(_as_float64(trees), _as_float64(point))


def nearest_trunk_distances(trees: np.ndarray, point: np.ndarray) -> np.ndarray:
    """(N,) float64 signed distance from ``point`` (3,) to every trunk's surface [m].

    Same metric as :func:`clearance` (whose value is the minimum of this array).
    """
    return _distances_kernel(_as_float64(trees), _as_float64(point))


def collides(
    trees: np.ndarray, point: np.ndarray, radius: float, ceiling: float | None = None
) -> bool:
    """Whether a sphere of ``radius`` [m] centred at ``point`` (3,) touches an obstacle.

    Obstacles are the trunks (``clearance < radius``) and the ground (``z < radius``);
    when ``ceiling`` [m] is given, also the ceiling (``z > ceiling - radius``). Leaving the
    flight volume sideways is not a collision; the env checks that separately.
    """
    z = float(point[2])
    if z < radius:
        return True
    if ceiling is not None and z > ceiling - radius:
        return True
    return clearance(trees, point) < radius


# --------------------------------------------------------------------------------------
# Hand-built scenes
# --------------------------------------------------------------------------------------


def validate_scene(
    trees: np.ndarray, start: np.ndarray, goal: np.ndarray, config: EnvConfig
) -> Forest:
    """Check a hand-built scene and freeze it into a :class:`Forest`.

    Args:
        trees: (N, 4) ``[x, y, radius, height]`` world frame [m], finite, radius > 0,
            height > 0. N = 0 (an empty array, any of shapes (0,), (0, 4)) is allowed.
        start, goal: (3,) finite, inside ``config.flight_volume``, and farther than
            ``config.vehicle.radius`` from every trunk and at least that high above the
            ground (a start lower would begin in a collision, a goal lower could not be
            reached without touching the ground).
        config: supplies the flight volume and vehicle radius.

    Returns:
        A :class:`Forest` holding read-only copies of the inputs.

    Raises:
        ValueError: naming the bad array or row, what was expected and how to fix it.
    """
    trees_arr = np.asarray(trees, dtype=np.float64)
    if trees_arr.size == 0:
        trees_arr = trees_arr.reshape(0, 4)
    if trees_arr.ndim != 2 or trees_arr.shape[1] != 4:
        raise ValueError(
            f"trees has shape {trees_arr.shape}: expected (N, 4) rows of "
            f"[x, y, radius, height] in metres (use np.empty((0, 4)) for no trees)."
        )
    for i, row in enumerate(trees_arr):
        if not np.all(np.isfinite(row)):
            raise ValueError(
                f"trees[{i}] = {row.tolist()} is not finite: expected finite "
                f"[x, y, radius, height] in metres."
            )
        if row[2] <= 0 or row[3] <= 0:
            raise ValueError(
                f"trees[{i}] = {row.tolist()} has radius={row[2]} and height={row[3]}: "
                f"expected radius > 0 and height > 0 m."
            )
    low, high = (np.asarray(corner, dtype=np.float64) for corner in config.flight_volume)
    radius = config.vehicle.radius
    points = {}
    for name, value in (("start", start), ("goal", goal)):
        p = np.asarray(value, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(
                f"{name} = {np.asarray(value).tolist()} (shape {p.shape}): expected three "
                f"finite coordinates [x, y, z] in metres."
            )
        if np.any(p < low) or np.any(p > high):
            raise ValueError(
                f"{name} = {p.tolist()} lies outside the flight volume "
                f"{low.tolist()} .. {high.tolist()}: move it inside, or enlarge the volume "
                f"(forest.length/width/start_offset, lateral_margin, ceiling)."
            )
        if trees_arr.shape[0] > 0:
            distances = nearest_trunk_distances(trees_arr, p)
            i = int(np.argmin(distances))
            if distances[i] < radius:
                where = "inside" if distances[i] <= 0 else "against"
                raise ValueError(
                    f"{name} = {p.tolist()} lies {where} tree {i} at "
                    f"{trees_arr[i].tolist()} (surface distance {distances[i]:.3f} m, "
                    f"vehicle radius {radius} m); move it or remove the tree."
                )
        if p[2] < radius:
            consequence = {
                "start": "the episode would start in a collision with the ground",
                "goal": "the vehicle would touch the ground before reaching it",
            }[name]
            raise ValueError(
                f"{name} = {p.tolist()} is lower than the vehicle radius {radius} m above "
                f"the ground: {consequence}; raise {name} z to at least {radius} m."
            )
        points[name] = p
    return Forest(
        trees=_frozen(trees_arr), start=_frozen(points["start"]), goal=_frozen(points["goal"])
    )
