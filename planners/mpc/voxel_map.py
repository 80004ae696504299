"""Lidar scans -> a probabilistic voxel occupancy grid, inflated by the vehicle's size.

The MPC of Bui et al. 2024 plans on a voxel grid built from the lidar returns: this
module is that grid. Each cell holds a log-odds ``L`` of being occupied (OctoMap, Hornung
et al. 2013), updated **once per scan** by :meth:`VoxelMap.integrate_scan`:

- a cell holding a return of this scan gains ``hit`` (logit 0.7 = +0.85);
- every cell a beam passed through before its return loses ``miss`` (logit 0.4 = -0.41),
  found by an exact 3D DDA traversal (Amanatides and Woo 1987); a beam with no return
  carves up to ``free_range`` (the range the pilot trusts an empty beam to: 2 m of the
  nominal 3 m, since a range cut by a sensor fault also reads "no return"), and only if
  the caller trusts the beam (the MPC trusts a beam once it has returned in the flight,
  so a dead sector, which never returns, carves nothing);
- a cell both hit and passed through in one scan counts as hit (OctoMap's rule), and no
  cell is updated twice in a scan however many beams cross it;
- ``L`` is clamped to ``[logit 0.12, logit 0.97]`` = [-1.99, +3.48], so evidence of a
  change (a spurious return, a cell seen wrongly) is overturned in a bounded number of
  scans.

Each cell is one of three :class:`CellState`: **unknown** (never updated, or its evidence
undecided, ``free_threshold <= L < occupied_threshold``), **free** (``L < free_threshold``
= logit 0.5 = 0) or **occupied** (``L >= occupied_threshold`` = logit 0.8 = 1.39, as
EGO-Planner's grid map). With these defaults a cell is occupied after ``ceil(1.39 /
0.85) = 2`` hitting scans, so a return seen once never blocks a path; a spurious return
seen once (``L = 0.85``) is free after ``ceil(0.85 / 0.41) = 3`` scans that pass through
it. The path search plans on occupied cells only (it may cross unknown space); the
MPC's safe speed keeps every plan able to stop inside seen space (:meth:`VoxelMap.columns_seen`,
:mod:`planners.stopping`).

Two derived layers are kept incrementally, as counts, so that cells may become free again:

- ``inflated``: every cell whose centre lies within ``inflation`` of an occupied cell's
  centre (occupied cells included) -- the grid a 3D path search plans on
  (``planners.mpc.jps.jps_search(map.inflated, ...)``);
- ``blocked_columns``: the (X, Y) columns within ``inflation`` (horizontally) of a column
  holding an occupied cell anywhere in the grid's height: the 2D map the MPC's JPS plans
  on (an occupied voxel blocks its whole column).

:meth:`VoxelMap.insert_points` marks cells occupied with certainty (``L`` at the upper
clamp): for points known to be obstacles (the privileged oracle's true trunks, tests).

Frames and units: world frame, metres. Cell ``(i, j, k)`` covers
``low + [i, i + 1) * resolution`` (and likewise for j, k); its centre is
``low + (idx + 0.5) * resolution``. The grid covers ``[low, upper)`` where ``upper`` is
``high`` rounded up to a whole number of cells.

Inflation is incremental: a precomputed spherical stencil of cell offsets is stamped
(+1, or -1 when a cell stops being occupied) around each cell whose state changes only,
so an update costs O(traversed cells + changed cells * stencil), not O(grid).
``benchmarks/bench_voxel_map.py`` times a scan.

Clearance: a return lies within half a cell diagonal (``resolution * sqrt(3) / 2``) of
its cell's centre, and so does any point of a free cell of its own centre. A path that
only touches free cells (as JPS paths do) therefore keeps at least
``inflation - sqrt(3) * resolution`` from every occupied cell's returns; the caller sizes
the margin accordingly (or relies on the MPC's collision cost for the last few
centimetres).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from planners.stopping import TRUSTED_RANGE

__all__ = [
    "DEFAULT_MAX_CELLS",
    "CellState",
    "OccupancyParameters",
    "VoxelMap",
    "inflation_stencil",
]

DEFAULT_MAX_CELLS = 20_000_000


class CellState(enum.IntEnum):
    """What the map believes of a cell (:meth:`VoxelMap.states`)."""

    UNKNOWN = 0
    FREE = 1
    OCCUPIED = 2


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


@dataclass(frozen=True)
class OccupancyParameters:
    """The log-odds sensor model, as probabilities (see the module docstring).

    Attributes:
        p_hit: occupancy probability a return gives its cell (OctoMap 0.7).
        p_miss: occupancy probability a beam passing through gives a cell (OctoMap 0.4).
        p_min, p_max: clamps of the probability (OctoMap 0.12, 0.97).
        p_occupied: a cell at or above this is occupied (EGO-Planner 0.8).
        p_free: a known cell below this is free.
        free_range: a beam with no return carves free space up to this range [m].
    """

    p_hit: float = 0.7
    p_miss: float = 0.4
    p_min: float = 0.12
    p_max: float = 0.97
    p_occupied: float = 0.8
    p_free: float = 0.5
    free_range: float = TRUSTED_RANGE

    def __post_init__(self) -> None:
        for name in ("p_hit", "p_miss", "p_min", "p_max", "p_occupied", "p_free"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 < value < 1.0):
                raise ValueError(f"{name}={value!r} is invalid: expected a probability in (0, 1).")
        if not self.p_hit > 0.5 > self.p_miss:
            raise ValueError(
                f"p_hit={self.p_hit} and p_miss={self.p_miss} are invalid: a return must "
                "raise occupancy (p_hit > 0.5) and a pass lower it (p_miss < 0.5)."
            )
        if not self.p_min <= self.p_free <= self.p_occupied <= self.p_max:
            raise ValueError(
                f"expected p_min <= p_free <= p_occupied <= p_max, got {self.p_min}, "
                f"{self.p_free}, {self.p_occupied}, {self.p_max}."
            )
        if not (math.isfinite(self.free_range) and self.free_range >= 0.0):
            raise ValueError(f"free_range={self.free_range!r} is invalid: expected >= 0 m.")

    def log_odds(self) -> _Model:
        """The parameters as the kernels' log-odds."""
        return _Model(
            hit=_logit(self.p_hit),
            miss=_logit(self.p_miss),
            lower=_logit(self.p_min),
            upper=_logit(self.p_max),
            occupied=_logit(self.p_occupied),
            free=_logit(self.p_free),
            free_range=float(self.free_range),
        )


class _Model(NamedTuple):
    """Log-odds of :class:`OccupancyParameters` (``miss`` < 0), and the free range [m]."""

    hit: float
    miss: float
    lower: float
    upper: float
    occupied: float
    free: float
    free_range: float


class _Layers(NamedTuple):
    """The grid's mutable arrays (one struct, so no kernel takes a dozen arguments).

    log_odds: (X, Y, Z) float32; stamp: (X, Y, Z) int32, the last scan that updated the
    cell (0 never, -1 a certain insert); occupied: (X, Y, Z) bool; inflated: (X, Y, Z)
    uint16, occupied cells within the stencil; column_cells: (X, Y) int32, occupied cells
    of each column; column_blocked: (X, Y) int32, columns holding an occupied cell within
    the inflation disk; counts: (2,) int64, occupied cells and scans integrated.
    """

    log_odds: np.ndarray
    stamp: np.ndarray
    occupied: np.ndarray
    inflated: np.ndarray
    column_cells: np.ndarray
    column_blocked: np.ndarray
    counts: np.ndarray


class _Geometry(NamedTuple):
    """low (3,) [m], 1 / resolution [1/m], the (S, 3) ball and (D, 2) disk stencils."""

    low: np.ndarray
    inv_res: float
    stencil: np.ndarray
    disk: np.ndarray


@njit(cache=True)
def _set_occupied(i, j, k, now, layers, geometry):
    """Switch cell (i, j, k) to occupied (``now``) or not, updating the derived counts."""
    nx, ny, nz = layers.occupied.shape
    layers.occupied[i, j, k] = now
    sign = 1 if now else -1
    layers.counts[0] += sign
    stencil = geometry.stencil
    for s in range(stencil.shape[0]):
        a = i + stencil[s, 0]
        b = j + stencil[s, 1]
        c = k + stencil[s, 2]
        if 0 <= a < nx and 0 <= b < ny and 0 <= c < nz:
            layers.inflated[a, b, c] += sign
    layers.column_cells[i, j] += sign
    cells = layers.column_cells[i, j]
    if (now and cells == 1) or (not now and cells == 0):
        disk = geometry.disk
        for s in range(disk.shape[0]):
            a = i + disk[s, 0]
            b = j + disk[s, 1]
            if 0 <= a < nx and 0 <= b < ny:
                layers.column_blocked[a, b] += sign


@njit(cache=True)
def _cell_of(x, y, z, geometry, shape):
    """Cell index of a world point, or (-1, -1, -1) outside the grid or not finite."""
    if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
        return -1, -1, -1
    i = math.floor((x - geometry.low[0]) * geometry.inv_res)
    j = math.floor((y - geometry.low[1]) * geometry.inv_res)
    k = math.floor((z - geometry.low[2]) * geometry.inv_res)
    if i < 0 or j < 0 or k < 0 or i >= shape[0] or j >= shape[1] or k >= shape[2]:
        return -1, -1, -1
    return i, j, k


@njit(cache=True, inline="always")
def _axis_setup(a, d, t0, cell):
    """DDA set-up along one axis (cell coordinates): (step, t_max, t_delta)."""
    x = a + t0 * d
    if d > 0.0:
        return 1, t0 + (cell + 1 - x) / d, 1.0 / d
    if d < 0.0:
        return -1, t0 + (cell - x) / d, -1.0 / d
    return 0, np.inf, np.inf


@njit(cache=True, inline="always")
def _clip(a, d, n, t0, t1):
    """The segment's parameter interval [t0, t1] clipped to the slab [0, n) of one axis."""
    if d == 0.0:
        if a < 0.0 or a >= n:
            return 1.0, 0.0
        return t0, t1
    lo = -a / d
    hi = (n - a) / d
    if lo > hi:
        lo, hi = hi, lo
    return max(t0, lo), min(t1, hi)


@njit(cache=True)
def _integrate(origin, points, hits, trusted, layers, geometry, model):
    """One scan: beams from ``origin`` (3,) to ``points`` (N, 3) world [m], ``hits`` (N,)
    bool. Hits first (a cell hit in this scan is not also carved), then every beam carves
    the cells before its return (a beam without one: up to ``free_range``, if
    ``trusted`` (N,) bool) by an exact DDA in cell coordinates (Amanatides and Woo),
    clipped to the grid; a beam without a return carves its end cell too. Returns (cells
    newly occupied, cells freed).

    The walk is written out in the beam loop, on 1D views of the stamp, log-odds and
    occupied layers with a flat index kept beside (i, j, k), rather than called per beam:
    a call that takes the layers costs about as much as a 30-cell walk in reference
    counting alone (``benchmarks/bench_voxel_map.py``). The cells visited, their order and
    their values are those of the reference walk (``tests/test_voxel_map_fast.py``
    against ``benchmarks/_reference_voxel_map.py``)."""
    layers.counts[1] += 1
    scan = np.int32(layers.counts[1])
    nx, ny, nz = layers.occupied.shape
    stamp = layers.stamp.reshape(-1)
    log_odds = layers.log_odds.reshape(-1)
    occupied = layers.occupied.reshape(-1)
    miss, lower, threshold = model.miss, model.lower, model.occupied
    hit, upper = model.hit, model.upper
    low0, low1, low2 = geometry.low[0], geometry.low[1], geometry.low[2]
    inv = geometry.inv_res
    occupied_cells = 0
    # The hits, before any carving: the cell lookup and the clamped update written out,
    # as the walk below is (a call per return that takes the layers costs more than the
    # update itself).
    for n in range(points.shape[0]):
        if not hits[n]:
            continue
        x, y, z = points[n, 0], points[n, 1], points[n, 2]
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
            continue
        i = math.floor((x - low0) * inv)
        j = math.floor((y - low1) * inv)
        k = math.floor((z - low2) * inv)
        if i < 0 or j < 0 or k < 0 or i >= nx or j >= ny or k >= nz:
            continue
        at = (i * ny + j) * nz + k
        if stamp[at] == scan:
            continue
        stamp[at] = scan
        value = min(max(log_odds[at] + hit, lower), upper)
        log_odds[at] = value
        now = value >= threshold
        if now != occupied[at]:
            _set_occupied(i, j, k, now, layers, geometry)
            if now:
                occupied_cells += 1
    free_range = model.free_range
    o0, o1, o2 = origin[0], origin[1], origin[2]
    ax = (o0 - geometry.low[0]) * inv
    ay = (o1 - geometry.low[1]) * inv
    az = (o2 - geometry.low[2]) * inv
    freed = 0
    for n in range(points.shape[0]):
        e0, e1, e2 = points[n, 0], points[n, 1], points[n, 2]
        if not (np.isfinite(e0) and np.isfinite(e1) and np.isfinite(e2)):
            continue
        include_end = not hits[n]
        if include_end:
            if not trusted[n]:
                continue
            length = math.sqrt((e0 - o0) ** 2 + (e1 - o1) ** 2 + (e2 - o2) ** 2)
            if length > free_range and length > 0.0:
                scale = free_range / length
                e0 = o0 + (e0 - o0) * scale
                e1 = o1 + (e1 - o1) * scale
                e2 = o2 + (e2 - o2) * scale
        dx = (e0 - o0) * inv
        dy = (e1 - o1) * inv
        dz = (e2 - o2) * inv
        t0, t1 = _clip(ax, dx, nx, 0.0, 1.0)
        t0, t1 = _clip(ay, dy, ny, t0, t1)
        t0, t1 = _clip(az, dz, nz, t0, t1)
        if t0 >= t1:
            continue
        i = min(max(math.floor(ax + t0 * dx), 0), nx - 1)
        j = min(max(math.floor(ay + t0 * dy), 0), ny - 1)
        k = min(max(math.floor(az + t0 * dz), 0), nz - 1)
        last_i = math.floor(ax + dx)
        last_j = math.floor(ay + dy)
        last_k = math.floor(az + dz)
        si, ti, di = _axis_setup(ax, dx, t0, i)
        sj, tj, dj = _axis_setup(ay, dy, t0, j)
        sk, tk, dk = _axis_setup(az, dz, t0, k)
        # The walk never leaves the grid, so an end cell outside it is never reached: -1
        # stands for it (the flat index of an out-of-range (i, j, k) may alias a real cell).
        inside = 0 <= last_i < nx and 0 <= last_j < ny and 0 <= last_k < nz
        last = (last_i * ny + last_j) * nz + last_k if inside else -1
        at = (i * ny + j) * nz + k
        step_i, step_j, step_k = si * ny * nz, sj * nz, sk
        limit = 3 + abs(last_i - i) + abs(last_j - j) + abs(last_k - k)
        for _ in range(limit + 1):
            at_end = at == last
            if at_end and not include_end:
                break
            if stamp[at] != scan:
                stamp[at] = scan
                # The miss, written out: this is the kernel's inner loop.
                value = max(log_odds[at] + miss, lower)
                log_odds[at] = value
                if occupied[at] and value < threshold:
                    _set_occupied(i, j, k, False, layers, geometry)
                    freed += 1
            if at_end:
                break
            if ti <= tj and ti <= tk:
                if ti > t1:
                    break
                i += si
                ti += di
                if i < 0 or i >= nx:
                    break
                at += step_i
            elif tj <= tk:
                if tj > t1:
                    break
                j += sj
                tj += dj
                if j < 0 or j >= ny:
                    break
                at += step_j
            else:
                if tk > t1:
                    break
                k += sk
                tk += dk
                if k < 0 or k >= nz:
                    break
                at += step_k
    return occupied_cells, freed


@njit(cache=True)
def _insert(points, layers, geometry, model):
    """Mark the cells of ``points`` (K, 3) world [m] occupied with certainty (log-odds at
    the upper clamp). Returns the number of newly occupied cells."""
    shape = layers.occupied.shape
    new = 0
    for n in range(points.shape[0]):
        i, j, k = _cell_of(points[n, 0], points[n, 1], points[n, 2], geometry, shape)
        if i < 0:
            continue
        if layers.stamp[i, j, k] == 0:
            layers.stamp[i, j, k] = -1
        layers.log_odds[i, j, k] = model.upper
        if not layers.occupied[i, j, k]:
            _set_occupied(i, j, k, True, layers, geometry)
            new += 1
    return new


@njit(cache=True)
def _states(layers, model, out):
    """Fill ``out`` (X, Y, Z) int8 with the CellState of every cell."""
    nx, ny, nz = out.shape
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if layers.occupied[i, j, k]:
                    out[i, j, k] = 2
                elif layers.stamp[i, j, k] != 0 and layers.log_odds[i, j, k] < model.free:
                    out[i, j, k] = 1
                else:
                    out[i, j, k] = 0


@njit(cache=True)
def _nearest_free(observed, inflated, i0, j0, k0, radius):
    """Breadth-first search (26-connected, through cells that are not observed) for a
    free cell within Chebyshev radius; among the first BFS layer holding free cells,
    the one nearest (Euclidean) to the start. Returns (i, j, k) or (-1, -1, -1)."""
    nx, ny, nz = observed.shape
    side = 2 * radius + 1
    seen = np.zeros((side, side, side), np.bool_)
    queue = np.empty((side * side * side, 3), np.int64)
    queue[0, 0], queue[0, 1], queue[0, 2] = i0, j0, k0
    seen[radius, radius, radius] = True
    head, tail = 0, 1
    while head < tail:
        layer_end = tail
        best, best_d2 = -1, 1 << 62
        for q in range(head, layer_end):
            i, j, k = queue[q, 0], queue[q, 1], queue[q, 2]
            if not inflated[i, j, k]:
                d2 = (i - i0) ** 2 + (j - j0) ** 2 + (k - k0) ** 2
                if d2 < best_d2:
                    best, best_d2 = q, d2
        if best >= 0:
            return queue[best, 0], queue[best, 1], queue[best, 2]
        for q in range(head, layer_end):
            i, j, k = queue[q, 0], queue[q, 1], queue[q, 2]
            for di in range(-1, 2):
                for dj in range(-1, 2):
                    for dk in range(-1, 2):
                        a, b, c = i + di, j + dj, k + dk
                        u, v, w = a - i0 + radius, b - j0 + radius, c - k0 + radius
                        if u < 0 or v < 0 or w < 0 or u >= side or v >= side or w >= side:
                            continue
                        if a < 0 or b < 0 or c < 0 or a >= nx or b >= ny or c >= nz:
                            continue
                        if seen[u, v, w] or observed[a, b, c]:
                            continue
                        seen[u, v, w] = True
                        queue[tail, 0], queue[tail, 1], queue[tail, 2] = a, b, c
                        tail += 1
        head = layer_end
    return -1, -1, -1


@njit(cache=True)
def _occupied_points(observed, column_cells, low, res, lo, hi, center, radius, altitude):
    """Centres [m] of observed cells in the index box [lo, hi) within radius of center
    (columns without an occupied cell, per ``column_cells``, are skipped unread); with a
    finite ``altitude`` [m], one point per such column instead, its centre at that
    altitude, in (i, j) order."""
    per_column = math.isfinite(altitude)
    r2 = radius * radius
    count = 0
    for pass_ in range(2):  # count, then fill
        if pass_ == 1:
            out = np.empty((count, 3), np.float64)
            count = 0
        for i in range(lo[0], hi[0]):
            x = low[0] + (i + 0.5) * res
            dx2 = (x - center[0]) ** 2
            if dx2 > r2:
                continue
            for j in range(lo[1], hi[1]):
                y = low[1] + (j + 0.5) * res
                dxy2 = dx2 + (y - center[1]) ** 2
                if dxy2 > r2 or column_cells[i, j] == 0:
                    continue
                for k in range(lo[2], hi[2]):
                    if not observed[i, j, k]:
                        continue
                    z = low[2] + (k + 0.5) * res
                    if dxy2 + (z - center[2]) ** 2 <= r2:
                        if pass_ == 1:
                            out[count, 0] = x
                            out[count, 1] = y
                            out[count, 2] = altitude if per_column else z
                        count += 1
                        if per_column:
                            break
    return out


@njit(cache=True)
def _column_lookup(points, low, res, column_blocked, stamp, blocked, seen):
    """Fill ``blocked`` and ``seen`` (K,) bool for the (X, Y) columns of ``points`` (K, 2+)
    world [m] (:meth:`VoxelMap.column_states`); a point outside the grid (or not finite)
    is blocked and unseen. An empty ``stamp`` (0, Y, Z) leaves every point unseen."""
    nx, ny = column_blocked.shape
    nz = stamp.shape[2]
    for n in range(points.shape[0]):
        x = (points[n, 0] - low[0]) / res
        y = (points[n, 1] - low[1]) / res
        blocked[n] = True
        seen[n] = False
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        i = math.floor(x)
        j = math.floor(y)
        if not (0 <= i < nx and 0 <= j < ny):
            continue
        blocked[n] = column_blocked[i, j] > 0
        for a in range(max(i - 1, 0), min(i + 2, stamp.shape[0])):
            for b in range(max(j - 1, 0), min(j + 2, ny)):
                for c in range(nz):
                    if stamp[a, b, c] != 0:
                        seen[n] = True
                        break
                if seen[n]:
                    break
            if seen[n]:
                break


@njit(cache=True)
def _voxel_lookup(points, low, res, inflated, stamp, blocked, seen):
    """Fill ``blocked`` and ``seen`` (K,) bool for the cells of ``points`` (K, 3) world [m]
    (:meth:`VoxelMap.voxel_states`); a point outside the grid (or not finite) is blocked
    and unseen. An empty ``stamp`` leaves every point unseen."""
    nx, ny, nz = inflated.shape
    check = stamp.shape[0] > 0
    for n in range(points.shape[0]):
        blocked[n] = True
        seen[n] = False
        x = (points[n, 0] - low[0]) / res
        y = (points[n, 1] - low[1]) / res
        z = (points[n, 2] - low[2]) / res
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
            continue
        i, j, k = math.floor(x), math.floor(y), math.floor(z)
        if not (0 <= i < nx and 0 <= j < ny and 0 <= k < nz):
            continue
        blocked[n] = inflated[i, j, k] > 0
        if not check:
            continue
        for a in range(max(i - 1, 0), min(i + 2, nx)):
            for b in range(max(j - 1, 0), min(j + 2, ny)):
                for c in range(max(k - 1, 0), min(k + 2, nz)):
                    if stamp[a, b, c] != 0:
                        seen[n] = True
                        break
                if seen[n]:
                    break
            if seen[n]:
                break


def _vector3(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,) or not all(map(math.isfinite, arr.tolist())):
        raise ValueError(f"{name} must be 3 finite numbers (x, y, z) [m], got {value!r}.")
    return arr


def inflation_stencil(inflation: float, resolution: float) -> np.ndarray:
    """(S, 3) int64 cell offsets whose centres lie within ``inflation`` [m] of the origin
    cell's centre, for cells of size ``resolution`` [m] (the origin included)."""
    r = math.floor(inflation / resolution)
    limit = (inflation / resolution) ** 2
    axis = np.arange(-r, r + 1)
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    return grid[(grid**2).sum(axis=1) <= limit + 1e-9].astype(np.int64)


class VoxelMap:
    """A dense probabilistic occupancy grid with fixed world-frame bounds, built from lidar
    scans (see the module docstring).

    Args:
        low: (3,) lower corner of the mapped volume, world frame [m].
        high: (3,) upper corner [m]; rounded up to a whole number of cells.
        resolution: cell edge length [m].
        inflation: vehicle radius + safety margin [m]; cells whose centre is within this
            distance of an observed cell's centre are blocked for planning.
        max_cells: refuse grids larger than this (the layers take 11 bytes per cell).
        occupancy: the log-odds sensor model (default :class:`OccupancyParameters`).

    Attributes:
        low: (3,) float64 lower corner [m].
        upper: (3,) float64 upper corner actually covered, ``low + shape * resolution``.
        resolution, inflation: as given [m].
        shape: (X, Y, Z) number of cells per axis.
        stencil: (S, 3) int64 inflation offsets stamped around each occupied cell.
        occupancy: the sensor model.

    Raises:
        ValueError: on non-finite or inverted bounds, a non-positive resolution, a
            negative inflation, or a grid of more than ``max_cells`` cells.
    """

    def __init__(
        self,
        low,
        high,
        resolution: float = 0.15,
        *,
        inflation: float,
        max_cells: int = DEFAULT_MAX_CELLS,
        occupancy: OccupancyParameters | None = None,
    ) -> None:
        self.low = _vector3(low, "low")
        high_arr = _vector3(high, "high")
        if not np.all(high_arr > self.low):
            raise ValueError(
                f"high must exceed low on every axis, got low={self.low.tolist()}, "
                f"high={high_arr.tolist()}."
            )
        if not (math.isfinite(resolution) and resolution > 0):
            raise ValueError(f"resolution must be a finite cell size > 0 m, got {resolution!r}.")
        if not (math.isfinite(inflation) and inflation >= 0):
            raise ValueError(
                f"inflation must be a finite distance >= 0 m (vehicle radius + margin), "
                f"got {inflation!r}."
            )
        extent = high_arr - self.low
        # A tolerance so that an extent that is a whole number of cells is not rounded up.
        shape = tuple(max(1, math.ceil(e / resolution - 1e-9)) for e in extent)
        cells = math.prod(shape)
        if cells > max_cells:
            coarser = resolution * (cells / max_cells) ** (1.0 / 3.0)
            while math.prod(math.ceil(e / coarser) for e in extent) > max_cells:
                coarser *= 1.01  # rounding up to whole cells can still overshoot
            raise ValueError(
                f"a {resolution} m grid over {extent.round(3).tolist()} m has shape {shape} = "
                f"{cells:,} cells, more than max_cells={max_cells:,}; use a resolution of at "
                f"least {math.ceil(coarser * 1000) / 1000} m, smaller bounds, or a larger "
                "max_cells."
            )
        self.resolution = float(resolution)
        self.inflation = float(inflation)
        self.shape: tuple[int, int, int] = shape  # type: ignore[assignment]
        self.upper = self.low + np.array(shape) * self.resolution
        self.stencil = inflation_stencil(self.inflation, self.resolution)
        self.occupancy = occupancy or OccupancyParameters()
        self._model = self.occupancy.log_odds()
        disk = self.stencil[self.stencil[:, 2] == 0][:, :2]
        self._geometry = _Geometry(
            self.low, 1.0 / self.resolution, self.stencil, np.ascontiguousarray(disk)
        )
        self._layers = _Layers(
            log_odds=np.zeros(shape, dtype=np.float32),
            stamp=np.zeros(shape, dtype=np.int32),
            occupied=np.zeros(shape, dtype=np.bool_),
            inflated=np.zeros(shape, dtype=np.uint16),
            column_cells=np.zeros(shape[:2], dtype=np.int32),
            column_blocked=np.zeros(shape[:2], dtype=np.int32),
            counts=np.zeros(2, dtype=np.int64),
        )

    # ---- layers --------------------------------------------------------------------

    @staticmethod
    def _read_only(array: np.ndarray) -> np.ndarray:
        view = array.view()
        view.flags.writeable = False
        return view

    @property
    def observed(self) -> np.ndarray:
        """(X, Y, Z) bool read-only view: occupied cells (log-odds at or above the
        occupied threshold)."""
        return self._read_only(self._layers.occupied)

    @property
    def inflated(self) -> np.ndarray:
        """(X, Y, Z) bool read-only array: blocked for planning (within inflation of an
        occupied cell); pass it to :func:`planners.mpc.jps.jps_search`."""
        return self._read_only(self._layers.inflated > 0)

    @property
    def blocked_columns(self) -> np.ndarray:
        """(X, Y) bool read-only array: columns within the inflation (horizontally) of a
        column holding an occupied cell; equal to ``inflated.any(axis=2)`` for a ball
        stencil centred inside the grid's height."""
        return self._read_only(self._layers.column_blocked > 0)

    @property
    def log_odds(self) -> np.ndarray:
        """(X, Y, Z) float32 read-only view: each cell's log-odds of occupancy."""
        return self._read_only(self._layers.log_odds)

    @property
    def n_observed(self) -> int:
        """Number of occupied cells."""
        return int(self._layers.counts[0])

    @property
    def scans(self) -> int:
        """Number of scans integrated since construction or :meth:`clear`."""
        return int(self._layers.counts[1])

    def states(self) -> np.ndarray:
        """(X, Y, Z) int8: the :class:`CellState` of every cell (a new array)."""
        out = np.empty(self.shape, dtype=np.int8)
        _states(self._layers, self._model, out)
        return out

    def state(self, idx) -> CellState:
        """The :class:`CellState` of cell ``idx`` (3,) inside the grid."""
        if not self.in_bounds(idx):
            raise ValueError(f"idx {idx!r} lies outside the grid of shape {self.shape}.")
        i, j, k = (int(v) for v in idx)
        if self._layers.occupied[i, j, k]:
            return CellState.OCCUPIED
        if self._layers.stamp[i, j, k] != 0 and self._layers.log_odds[i, j, k] < self._model.free:
            return CellState.FREE
        return CellState.UNKNOWN

    def columns_seen(self, points) -> np.ndarray:
        """(K,) bool: whether each world point's (X, Y) column has been seen, i.e. some
        scan (or certain insert) has updated a cell of it or of one of its 8 neighbours,
        at any height of the grid. Points outside the grid are unseen.

        The neighbourhood closes the gaps a scan leaves between its beams: beams ``dphi``
        apart in azimuth pass ``r dphi`` apart at range ``r``, and a gap of up to two
        cells (0.2 m at 0.1 m, ``r <= 2.9 m`` for the default lidar's 4 degrees) has a
        carved cell beside every one of its cells. Free or occupied is a separate question
        (:attr:`blocked_columns`): this tells seen from never seen (the planner's unknown
        space, :mod:`planners.mpc.policy`).
        """
        return self.column_states(points)[1]

    def columns_blocked(self, points) -> np.ndarray:
        """(K,) bool: whether each world point's column is in :attr:`blocked_columns`
        (points outside the grid count as blocked)."""
        return self.column_states(points, seen=False)[0]

    def column_states(self, points, seen: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(:meth:`columns_blocked`, :meth:`columns_seen`) of (K, 2+) world points [m],
        in one pass (the second all False unless ``seen``: it reads up to nine columns'
        cells a point, the first one cell)."""
        xy = np.asarray(points, dtype=np.float64)
        xy = np.ascontiguousarray(xy.reshape(-1, xy.shape[-1] if xy.ndim else 1))
        if xy.shape[1] < 2:
            raise ValueError(f"points must be (K, 2+) world points [m], got shape {xy.shape}.")
        return self._lookup(_column_lookup, xy, self._layers.column_blocked, seen)

    def voxel_states(self, points, seen: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """The 3D counterpart of :meth:`column_states`, for the MPC's 3D planning mode: for
        (K, 3) world points [m], (whether each point's cell is in :attr:`inflated`, whether
        it or one of its 26 neighbours was ever updated), in one pass (the second all
        False unless ``seen``). Points outside the grid are blocked and unseen."""
        xyz = np.ascontiguousarray(np.asarray(points, dtype=np.float64))
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise ValueError(f"points must be (K, 3) world points [m], got shape {xyz.shape}.")
        return self._lookup(_voxel_lookup, xyz, self._layers.inflated, seen)

    def _lookup(self, kernel, points, layer, seen: bool) -> tuple[np.ndarray, np.ndarray]:
        """(blocked, seen) (K,) bool of ``points`` by ``kernel`` (a lookup of ``layer``
        and, if ``seen``, of the stamps; an empty stamp array leaves all unseen)."""
        blocked = np.empty(len(points), dtype=np.bool_)
        known = np.empty(len(points), dtype=np.bool_)
        stamp = self._layers.stamp if seen else self._layers.stamp[:0]
        kernel(points, self.low, self.resolution, layer, stamp, blocked, known)
        return blocked, known

    # ---- updates -------------------------------------------------------------------

    def integrate_scan(self, origin, points_world, hits, trusted=None) -> tuple[int, int]:
        """Fold one lidar scan into the log-odds (once per scan; module docstring).

        Args:
            origin: (3,) the sensor's position, world frame [m].
            points_world: (N, 3) every beam's end point, world frame [m]: its return, or
                for a beam with no return any point along it (the max-range point), which
                is carved up to ``occupancy.free_range``.
            hits: (N,) bool (or 0/1) whether each beam returned.
            trusted: (N,) bool, whether a beam without a return may carve (default all).
                A pilot passes the beams that have returned at least once this flight: a
                dead sector of the sensor never returns, and must not carve what it
                cannot see.

        Returns:
            (cells that became occupied, cells that stopped being occupied).
        """
        centre = _vector3(origin, "origin")
        pts = np.asarray(points_world, dtype=np.float64)
        flags = np.asarray(hits).astype(np.bool_).reshape(-1)
        if pts.ndim != 2 or pts.shape[1] != 3 or flags.shape[0] != pts.shape[0]:
            raise ValueError(
                f"points_world must be (N, 3) world points [m] and hits (N,), got shapes "
                f"{pts.shape} and {np.asarray(hits).shape}."
            )
        if trusted is None:
            trust = np.ones(flags.shape[0], dtype=np.bool_)
        else:
            trust = np.asarray(trusted).astype(np.bool_).reshape(-1)
            if trust.shape != flags.shape:
                raise ValueError(
                    f"trusted has shape {np.asarray(trusted).shape}: expected ({flags.shape[0]},)"
                    ", one flag per beam."
                )
        occupied, freed = _integrate(
            centre,
            np.ascontiguousarray(pts),
            flags,
            trust,
            self._layers,
            self._geometry,
            self._model,
        )
        return int(occupied), int(freed)

    def insert_points(self, points_world) -> int:
        """Mark the cells of known obstacle points occupied with certainty (log-odds at
        the upper clamp) and inflate around the new ones.

        Args:
            points_world: (K, 3) float points, world frame [m]. Points outside the grid
                and non-finite points are ignored.

        Returns:
            The number of newly occupied cells.
        """
        pts = np.asarray(points_world, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(
                f"points_world must be a (K, 3) array of world-frame points [m], got shape "
                f"{pts.shape}."
            )
        new = _insert(np.ascontiguousarray(pts), self._layers, self._geometry, self._model)
        return int(new)

    def clear(self) -> None:
        """Forget every observation (every cell unknown again); O(grid), e.g. at reset."""
        for array in self._layers:
            array[...] = 0

    # ---- coordinates ---------------------------------------------------------------

    def contains(self, p) -> bool:
        """Whether world point p (3,) [m] lies inside the grid ``[low, upper)``."""
        arr = _vector3(p, "p")
        return bool(np.all(arr >= self.low) and np.all(arr < self.upper))

    def world_to_index(self, p, clip: bool = False) -> np.ndarray:
        """Cell index of world point(s).

        Args:
            p: (3,) or (M, 3) world points [m].
            clip: clamp points outside the grid to the nearest border cell instead of
                raising.

        Returns:
            (3,) or (M, 3) int64 cell indices.

        Raises:
            ValueError: if a point is outside ``[low, upper)`` and ``clip`` is False.
        """
        arr = np.asarray(p, dtype=np.float64)
        if arr.shape[-1:] != (3,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"p must be finite world points of shape (3,) or (M, 3), got {p!r}.")
        idx = np.floor((arr - self.low) / self.resolution).astype(np.int64)
        top = np.array(self.shape) - 1
        if clip:
            return np.clip(idx, 0, top)
        if np.any(idx < 0) or np.any(idx > top):
            raise ValueError(
                f"point(s) {arr.tolist()} lie outside the map [{self.low.tolist()}, "
                f"{self.upper.tolist()}) m; pass clip=True to use the nearest border cell."
            )
        return idx

    def index_to_world(self, idx) -> np.ndarray:
        """(3,) or (M, 3) float64 world-frame centre(s) [m] of cell index(es) idx."""
        arr = np.asarray(idx)
        if arr.shape[-1:] != (3,):
            raise ValueError(f"idx must have shape (3,) or (M, 3), got {arr.shape}.")
        return self.low + (arr.astype(np.float64) + 0.5) * self.resolution

    def in_bounds(self, idx) -> bool:
        """Whether cell index idx (3,) lies inside the grid."""
        arr = np.asarray(idx)
        return bool(arr.shape == (3,) and np.all(arr >= 0) and np.all(arr < self.shape))

    # ---- queries -------------------------------------------------------------------

    def is_free(self, idx) -> bool:
        """Whether cell idx (3,) is inside the grid and not inflated-occupied (unknown
        cells count as free for planning)."""
        if not self.in_bounds(idx):
            return False
        i, j, k = (int(v) for v in idx)
        return not self._layers.inflated[i, j, k]

    def occupied_points(self, center, radius: float) -> np.ndarray:
        """(M, 3) float64 world centres [m] of occupied (not inflated) cells whose centre
        lies within ``radius`` [m] of ``center`` (3,) [m], in index order: the obstacle
        points for the MPC's collision cost (one point per voxel)."""
        return self._in_reach(center, radius, math.nan)

    def occupied_columns(self, center, radius: float, altitude: float) -> np.ndarray:
        """(M, 3) float64 points [m], one per (X, Y) column holding an occupied cell whose
        centre lies within ``radius`` [m] of ``center`` (3,) [m]: the column's centre at
        ``altitude`` [m], in index order. The MPC's obstacles with
        ``obstacle_shape="column"``: an occupied voxel blocks its whole column, and the
        solver measures distances to it horizontally."""
        altitude = float(altitude)
        if not math.isfinite(altitude):
            raise ValueError(f"altitude must be a finite height [m], got {altitude!r}.")
        return self._in_reach(center, radius, altitude)

    def _in_reach(self, center, radius: float, altitude: float) -> np.ndarray:
        """:func:`_occupied_points` on the index box of ``center`` and ``radius``."""
        c, lo, hi = self._index_box(center, radius)
        layers = self._layers
        return _occupied_points(
            layers.occupied, layers.column_cells, self.low, self.resolution, lo, hi, c,
            float(radius), altitude,
        )  # fmt: skip

    def _index_box(self, center, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``center`` checked as (3,) float64, and the index box [lo, hi) (3,) int64 of the
        cells within ``radius`` of it along each axis, clipped to the grid."""
        c = _vector3(center, "center")
        radius = float(radius)
        if not (math.isfinite(radius) and radius >= 0):
            raise ValueError(f"radius must be a finite distance >= 0 m, got {radius!r}.")
        lo = np.empty(3, dtype=np.int64)
        hi = np.empty(3, dtype=np.int64)
        # Python floats and math.floor: the same IEEE arithmetic as the array form, without
        # its per-call overhead (this runs every decision).
        for axis, (value, low, size) in enumerate(
            zip(c.tolist(), self.low.tolist(), self.shape, strict=True)
        ):
            lo[axis] = min(max(math.floor((value - radius - low) / self.resolution), 0), size)
            hi[axis] = min(max(math.floor((value + radius - low) / self.resolution) + 1, 0), size)
        return c, lo, hi

    def nearest_free(self, idx, max_radius: int | None = None) -> np.ndarray | None:
        """The nearest free cell to idx, for a vehicle or goal cell that is inflated.

        A breadth-first search over the 26 neighbours, through cells that are not
        observed (never through a raw obstacle), within ``max_radius`` cells (Chebyshev;
        default: the inflation radius in cells + 2). Among the first BFS layer that holds
        free cells, the one nearest to idx (Euclidean) is returned.

        Args:
            idx: (3,) int cell inside the grid.
            max_radius: search radius [cells].

        Returns:
            (3,) int64 free cell (idx itself if it is free), or None if none is reachable
            within the radius.
        """
        arr = np.asarray(idx)
        if not self.in_bounds(arr) or not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(
                f"idx must be an integer cell index inside the grid of shape {self.shape}, "
                f"got {idx!r}."
            )
        if max_radius is None:
            max_radius = math.ceil(self.inflation / self.resolution) + 2
        if max_radius < 0:
            raise ValueError(f"max_radius must be >= 0 cells, got {max_radius}.")
        i, j, k = _nearest_free(
            self._layers.occupied,
            self._layers.inflated,
            int(arr[0]),
            int(arr[1]),
            int(arr[2]),
            max_radius,
        )
        if i < 0:
            return None
        return np.array([i, j, k], dtype=np.int64)

    def __repr__(self) -> str:
        return (
            f"VoxelMap(shape={self.shape}, resolution={self.resolution}, "
            f"inflation={self.inflation}, low={self.low.tolist()}, occupied={self.n_observed})"
        )
