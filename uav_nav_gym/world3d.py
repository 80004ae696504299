"""A 3D forest drawn from a seed, with a route guaranteed at the vehicle's inflated radius.

World frame (x along the course, y left, z up), metres, radians. :func:`generate_forest3d`
draws, from one ``np.random.Generator`` and :class:`~uav_nav_gym.config.Forest3DConfig`:

- **terrain**: a heightfield (fBm of value noise, four octaves) over the flight volume's
  footprint, its lowest vertex at z = 0 and its peak-to-peak height drawn per forest;
- **trunks**: capsules whose base sits on the terrain, dart-thrown with ``min_gap``
  between base surfaces, leaning U(0, ``max_lean``) towards a uniform azimuth, their
  axis length drawn from ``trunk_height_range`` (the short ones can be overflown);
- **branches**: thin capsules from a point of the trunk axis, pitched, yawed at random;
- **hanging limbs**: capsules from the trunk axis down and out to a tip in the flight band;
- **canopy**: spheres around a trunk's top, their underside above ``canopy_underside``;
- **bushes**: spheres centred at most their radius above the terrain;
- **fallen logs**: capsules lying on the terrain with one end raised;
- start and goal at ``altitude`` above the terrain under them; a trunk closer than
  ``clear_radius`` to either is dropped with all it carries, any other shape by itself.

``clutter`` (the share of 3D obstacles) fills each slot of branches, limbs and canopy per
trunk and of bushes and logs per trunk with that chance; ``density`` scales them all with
the trunks; ``terrain_amplitude_range`` and ``terrain_roughness`` shape the ground.

**The route check** (:func:`free_voxels`, :func:`reachable`): the flight volume is cut
into voxels of ``route_resolution`` h; a voxel is free when its centre lies at least
``r = vehicle_radius + route_margin`` inside the volume's sides and below the ceiling,
and its exact clearance (:func:`uav_nav_gym.geometry3d.clearance`: every capsule, sphere
and the terrain) is at least ``r + h / 2``. Free voxels are joined to their 6 face
neighbours; since clearance is 1-Lipschitz, the segment between two free neighbours
keeps ``r`` from every surface, so a chain of free voxels from the start's to the goal's
is a flight that keeps ``route_margin`` beyond the vehicle radius (start and goal keep
``r + 1.5 h`` by construction, which covers the step to their voxel's centre). The
search is a compiled flood fill. It is a sufficient test: a route through a gap with less
than a voxel's slack may exist and go unseen; then the forest is redrawn, at most
``max_attempts`` times.

**Altitude changes** (:class:`Routes`, :func:`column_route_exists`). A forest *needs
altitude changes* (``Forest3D.needs_altitude_change``) when it has a route but none at
the start's altitude: the same flood fill with horizontal steps in the start's layer of
voxels only and vertical steps only in the goal's column does not reach the goal.
Measured on seeds 0-49 of the defaults (``python benchmarks/bench_world3d.py --seeds
50``): 22 of 50 forests (44%) need altitude changes; none lacks a route at some single
altitude (climb above the start, fly one layer, descend above the goal: 0 of 50); the
inflated 2D projection of the shapes in the flight band (what a planner of occupied
columns sees) disconnects start from goal on 50 of 50. The share moves steeply with the
knobs (30 seeds each): clutter 0 gives 0%, clutter 0.5 10%, density 0.08 3%, density
0.12 with clutter 1 93%.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from uav_nav_gym.config import Forest3DConfig
from uav_nav_gym.geometry3d import Scene, clearance, make_scene, terrain_height

__all__ = [
    "KINDS",
    "Forest3D",
    "NotAvailableIn3DError",
    "Routes",
    "VoxelGrid",
    "column_route_exists",
    "find_routes",
    "flight_bounds",
    "free_voxels",
    "generate_forest3d",
    "hand_built_forest3d",
    "reachable",
]

logger = logging.getLogger(__name__)

KINDS: tuple[str, ...] = ("trunks", "branches", "limbs", "logs", "canopy", "bushes")
"""The shape kinds of a :class:`Forest3D`: four of capsules, then two of spheres."""

_OCTAVES = 4
# Dart throwing gives up after this many candidate bases per trunk wanted.
_CANDIDATES_PER_TREE = 50
# Voxel columns per side of a tile of the route check: each tile's clearance is taken
# against the shapes that can reach it only.
_TILE = 8
# How far beyond the needed clearance the route check asks for distances [m]: one
# clearance decides up to this far up its column (1.0 m: fastest of 0.6, 1.0, 2.0).
_STRIDE_REACH = 1.0


class NotAvailableIn3DError(NotImplementedError, ValueError):
    """Something of the 2D world that the 3D world does not have (``env.forest``, whose
    3D counterpart is ``env.forest3d``): a ``NotImplementedError``
    that is also a ``ValueError``, so callers catching either see it."""


class Routes(NamedTuple):
    """What the route check certifies between a start and a goal (see the module
    docstring); each a sufficient answer on the voxel grid.

    Attributes:
        route: a route exists.
        at_start_altitude: one exists that flies the start's layer of voxels and changes
            altitude only in the goal's column.
        at_one_altitude: one exists that flies a single layer of voxels and changes
            altitude only in the start's and the goal's columns.
    """

    route: bool
    at_start_altitude: bool
    at_one_altitude: bool


@dataclass(frozen=True, eq=False)
class Forest3D:
    """A generated 3D forest. Compared by identity (arrays have no single truth value).

    Attributes:
        scene: the :class:`~uav_nav_gym.geometry3d.Scene` of every shape and the terrain
            (capsules: trunks, branches, limbs, logs in that order; spheres: canopy, then
            bushes).
        start, goal: (3,) float64 world frame [m], ``altitude`` above the terrain.
            This and the arrays below are read-only (the scene holds its own copies).
        bounds: (2, 3) float64 the flight volume's low and high corners [m]
            (``z`` from 0, the terrain's lowest point, to the ceiling).
        trunks, branches, limbs, logs: (N_kind, 7) float64 capsule rows
            ``[x0, y0, z0, x1, y1, z1, radius]`` [m]; a trunk's ``p0`` is its base, a
            branch's and a limb's ``p0`` lies on its trunk's axis, a log's ``p0`` is its
            resting end.
        canopy, bushes: (N_kind, 4) float64 sphere rows ``[x, y, z, radius]`` [m].
        terrain_amplitude: the terrain's peak-to-peak height drawn for this forest [m].
        attempts: forests drawn until this one (1 when the first had a route).
        routes: what the route check certified (:class:`Routes`); None without one.
    """

    scene: Scene
    start: np.ndarray
    goal: np.ndarray
    bounds: np.ndarray
    trunks: np.ndarray
    branches: np.ndarray
    limbs: np.ndarray
    logs: np.ndarray
    canopy: np.ndarray
    bushes: np.ndarray
    terrain_amplitude: float
    attempts: int
    routes: Routes | None

    @property
    def needs_altitude_change(self) -> bool | None:
        """Whether the route must leave the start's altitude before the goal's column
        (a route, none at the start's altitude); None without a route check."""
        if self.routes is None:
            return None
        return self.routes.route and not self.routes.at_start_altitude

    @property
    def counts(self) -> dict[str, int]:
        """The number of shapes of each kind, keyed by :data:`KINDS`."""
        return {kind: int(getattr(self, kind).shape[0]) for kind in KINDS}


@dataclass(frozen=True, eq=False)
class VoxelGrid:
    """The free voxels of a flight volume (see the module docstring).

    Attributes:
        free: (nx, ny, nz) bool, voxel ``(i, j, k)`` centred at
            ``low + (i + 0.5, j + 0.5, k + 0.5) * resolution``.
        low: (3,) float64 world corner of voxel (0, 0, 0) [m].
        resolution: the voxel size [m].
    """

    free: np.ndarray
    low: np.ndarray
    resolution: float

    def index_of(self, point: np.ndarray) -> tuple[int, int, int] | None:
        """The voxel holding ``point`` (3,) [m], or None outside the grid."""
        index = np.floor((np.asarray(point, dtype=np.float64) - self.low) / self.resolution)
        if np.all(index >= 0) and np.all(index < self.free.shape):
            return int(index[0]), int(index[1]), int(index[2])
        return None


# --------------------------------------------------------------------------------------
# The route check
# --------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _near_terrain_top(x, y, reach, scene):
    """The highest terrain vertex of the cells within ``reach`` [m] of (x, y) in x and y;
    -inf where there are none."""
    nx, ny = scene.cell_top.shape
    i0 = max(math.floor((x - reach - scene.origin[0]) / scene.cell), 0)
    i1 = min(math.floor((x + reach - scene.origin[0]) / scene.cell), nx - 1)
    j0 = max(math.floor((y - reach - scene.origin[1]) / scene.cell), 0)
    j1 = min(math.floor((y + reach - scene.origin[1]) / scene.cell), ny - 1)
    top = -math.inf
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            top = max(top, scene.cell_top[i, j])
    return top


@numba.njit(cache=True)
def _free_tile(free, ranges, box, h, need, terrain, shapes):
    """Mark free the voxels ``free[i0:i1, j0:j1, :]`` (``ranges`` = (i0, i1, j0, j1))
    whose centre lies inside the box ``box[1]``..``box[2]`` (x, y, and z below ``box[2,
    2]``) and has clearance >= ``need`` [m]; ``box[0]`` is the grid's corner, ``h`` the
    voxel size [m]. ``terrain`` holds the terrain alone and ``shapes`` every shape
    within ``need`` of the tile's columns, without the terrain (a shape farther away
    cannot block a voxel of the tile, whatever the stride).

    Each column is walked upwards in strides: clearance is 1-Lipschitz, so a centre at
    clearance d decides the ``|d - need| / h`` voxels above it as well (free when d >=
    need, not free when d < need). Within ``need`` above the terrain's highest nearby
    vertex each voxel is taken against the terrain too (blocked verdicts still stride);
    above that the terrain is at least ``need`` away and ``shapes`` alone decide."""
    point = np.empty(3)
    reach = need + _STRIDE_REACH
    top = min(free.shape[2], math.floor((box[2, 2] - box[0, 2]) / h - 0.5) + 1)
    for i in range(ranges[0], ranges[1]):
        point[0] = box[0, 0] + (i + 0.5) * h
        if point[0] < box[1, 0] or point[0] > box[2, 0]:
            continue
        for j in range(ranges[2], ranges[3]):
            point[1] = box[0, 1] + (j + 0.5) * h
            if point[1] < box[1, 1] or point[1] > box[2, 1]:
                continue
            ground = _near_terrain_top(point[0], point[1], need, terrain) + need
            k = 0
            while k < top:
                point[2] = box[0, 2] + (k + 0.5) * h
                near_ground = point[2] < ground
                if near_ground:
                    d = min(clearance(point, need, shapes), clearance(point, need, terrain))
                else:
                    d = clearance(point, reach, shapes)
                # Voxels k .. k + decided share this one's verdict (at least itself).
                decided = math.floor(abs(d - need) / h * (1.0 - 1e-9))
                if d >= need:
                    if near_ground:
                        decided = 0
                    for m in range(k, min(k + decided + 1, top)):
                        free[i, j, m] = True
                k += decided + 1


def free_voxels(
    scene: Scene, bounds: np.ndarray, inflated_radius: float, resolution: float
) -> VoxelGrid:
    """The voxels of the flight volume a sphere of ``inflated_radius`` may pass between.

    Args:
        scene: the shapes and terrain.
        bounds: (2, 3) the flight volume's low and high corners [m].
        inflated_radius: r, the vehicle radius plus the route's margin [m].
        resolution: h, the voxel size [m].

    Returns:
        A :class:`VoxelGrid` covering ``bounds``: a voxel is free when its centre lies at
        least r inside the volume's x and y sides and below its ceiling and its exact
        clearance is at least ``r + h / 2`` (so the segment to a free face neighbour keeps
        r from every surface). The floor is the terrain's business (``bounds[0, 2]`` is
        its lowest point).
    """
    bounds = np.asarray(bounds, dtype=np.float64)
    low, high = bounds[0], bounds[1]
    shape = np.ceil((high - low) / resolution - 1e-9).astype(np.int64)
    free = np.zeros(tuple(shape), dtype=np.bool_)
    need = inflated_radius + resolution / 2
    # Row 0: the grid's corner; rows 1, 2: the box a free centre must lie in.
    box = np.array([low, low + inflated_radius, high - inflated_radius])
    reach = scene.bounds[:, 3] + need
    n_caps = scene.capsules.shape[0]
    no_grid = np.zeros((0, 0))
    terrain = scene._replace(
        capsules=np.zeros((0, 7)), spheres=np.zeros((0, 4)), bounds=np.zeros((0, 4))
    )
    for i0 in range(0, shape[0], _TILE):
        i1 = min(i0 + _TILE, shape[0])
        for j0 in range(0, shape[1], _TILE):
            j1 = min(j0 + _TILE, shape[1])
            x_lo, x_hi = low[0] + i0 * resolution, low[0] + i1 * resolution
            y_lo, y_hi = low[1] + j0 * resolution, low[1] + j1 * resolution
            # Horizontal distance from each bounding sphere's centre to the tile.
            dx = np.maximum(np.maximum(x_lo - scene.bounds[:, 0], scene.bounds[:, 0] - x_hi), 0)
            dy = np.maximum(np.maximum(y_lo - scene.bounds[:, 1], scene.bounds[:, 1] - y_hi), 0)
            near = dx * dx + dy * dy < reach * reach
            # The tile's shapes (rows of the scene's arrays, so bounds still match), no terrain.
            shapes = scene._replace(
                capsules=scene.capsules[near[:n_caps]],
                spheres=scene.spheres[near[n_caps:]],
                bounds=scene.bounds[near],
                heights=no_grid,
                cell_top=no_grid,
            )
            ranges = np.array([i0, i1, j0, j1], dtype=np.int64)
            _free_tile(free, ranges, box, float(resolution), float(need), terrain, shapes)
    return VoxelGrid(free=free, low=low.copy(), resolution=float(resolution))


@numba.njit(cache=True)
def _flood(free, si, sj, sk, vertical):
    """The voxels of ``free`` (nx, ny, nz) joined to (si, sj, sk) through face
    neighbours, vertical steps only in the columns where ``vertical`` (nx, ny) is set."""
    nx, ny, nz = free.shape
    reached = np.zeros(free.shape, dtype=np.bool_)
    if not free[si, sj, sk]:
        return reached
    queue = np.empty(nx * ny * nz, dtype=np.int64)
    queue[0] = (si * ny + sj) * nz + sk
    reached[si, sj, sk] = True
    head, tail = 0, 1
    while head < tail:
        flat = queue[head]
        head += 1
        k = flat % nz
        j = (flat // nz) % ny
        i = flat // (nz * ny)
        for step in range(6):
            a, b, c = i, j, k
            if step == 0:
                a -= 1
            elif step == 1:
                a += 1
            elif step == 2:
                b -= 1
            elif step == 3:
                b += 1
            elif not vertical[i, j]:
                continue
            elif step == 4:
                c -= 1
            else:
                c += 1
            if a < 0 or b < 0 or c < 0 or a >= nx or b >= ny or c >= nz:
                continue
            if free[a, b, c] and not reached[a, b, c]:
                reached[a, b, c] = True
                queue[tail] = (a * ny + b) * nz + c
                tail += 1
    return reached


def reachable(
    grid: VoxelGrid, start: tuple[int, int, int], vertical: np.ndarray | None = None
) -> np.ndarray:
    """(nx, ny, nz) bool: the free voxels joined to ``start`` by face-neighbour steps.

    Args:
        grid: the free voxels.
        start: a voxel index (all False when it is not free).
        vertical: (nx, ny) bool, the columns in which vertical steps are allowed; None
            allows them everywhere (the 3D route); the goal's column alone, or the
            start's and the goal's, give the single-altitude routes of :class:`Routes`.
    """
    if vertical is None:
        vertical = np.ones(grid.free.shape[:2], dtype=np.bool_)
    return _flood(grid.free, int(start[0]), int(start[1]), int(start[2]), vertical)


def find_routes(
    scene: Scene,
    start: np.ndarray,
    goal: np.ndarray,
    bounds: np.ndarray,
    inflated_radius: float,
    resolution: float,
) -> Routes:
    """The :class:`Routes` from ``start`` to ``goal`` (3,) [m] that keep
    ``inflated_radius`` [m] from every surface inside ``bounds`` (2, 3) [m]
    (:func:`free_voxels` at ``resolution`` [m], then :func:`reachable`). Start and goal
    themselves must keep ``inflated_radius + 1.5 * resolution`` (the step to their
    voxel's centre); no route otherwise."""
    none = Routes(False, False, False)
    for point in (start, goal):
        point = np.asarray(point, dtype=np.float64)
        needed = inflated_radius + 1.5 * resolution
        if clearance(point, needed, scene) < needed:
            return none
    grid = free_voxels(scene, bounds, inflated_radius, resolution)
    s, g = grid.index_of(start), grid.index_of(goal)
    if s is None or g is None or not reachable(grid, s)[g]:
        return none
    columns = np.zeros(grid.free.shape[:2], dtype=np.bool_)
    columns[g[:2]] = True
    at_start = bool(reachable(grid, s, columns)[g])
    columns[s[:2]] = True
    return Routes(True, at_start, at_start or bool(reachable(grid, s, columns)[g]))


@numba.njit(cache=True)
def _ground_under(xs, ys, scene):
    """(len(xs), len(ys)) the terrain's height under each (x, y) [m]; -inf off its grid."""
    out = np.empty((xs.shape[0], ys.shape[0]))
    for i in range(xs.shape[0]):
        for j in range(ys.shape[0]):
            out[i, j] = terrain_height(xs[i], ys[j], scene)
    return out


def column_route_exists(
    scene: Scene,
    start: np.ndarray,
    goal: np.ndarray,
    bounds: np.ndarray,
    inflated_radius: float,
    resolution: float,
) -> bool:
    """Whether a planner of occupied columns finds a route: the 2D projection of every
    voxel a shape blocks (clearance below ``inflated_radius + resolution / 2``, the
    terrain aside) within the flight band (from ``inflated_radius + resolution / 2``
    above the terrain under the column's centre up to ``inflated_radius`` below the
    ceiling) must leave start's and goal's columns joined by 4-neighbour steps. Same
    arguments as :func:`find_routes`; a column outside the volume's inset sides is
    blocked."""
    shapes = make_scene(scene.capsules, scene.spheres)
    grid = free_voxels(shapes, bounds, inflated_radius, resolution)
    s, g = grid.index_of(start), grid.index_of(goal)
    if s is None or g is None:
        return False
    nx, ny, nz = grid.free.shape
    h = grid.resolution
    xs, ys, zs = (grid.low[axis] + (np.arange(n) + 0.5) * h for axis, n in enumerate((nx, ny, nz)))
    ground = _ground_under(xs, ys, scene) if scene.heights.size else np.full((nx, ny), -np.inf)
    band = (zs >= ground[:, :, None] + inflated_radius + h / 2) & (
        zs <= bounds[1][2] - inflated_radius
    )
    inside = grid.free.any(axis=2)  # the inset sides leave whole columns not free
    columns = inside & ~np.any(band & ~grid.free, axis=2)
    flat = VoxelGrid(columns[:, :, None], grid.low, h)
    no_climb = np.zeros((nx, ny), dtype=np.bool_)
    return bool(reachable(flat, (s[0], s[1], 0), no_climb)[g[0], g[1], 0])


# --------------------------------------------------------------------------------------
# Generation
# --------------------------------------------------------------------------------------


def _fbm(rng: np.random.Generator, x: np.ndarray, y: np.ndarray, config: Forest3DConfig):
    """fBm of value noise at the points (x, y) [m]: each octave a lattice of uniform
    values at spacing ``wavelength / 2^o``, smoothstep-interpolated, weighted
    ``roughness^o``. Same shape as x."""
    total = np.zeros_like(x)
    for octave in range(_OCTAVES):
        spacing = config.terrain_wavelength / 2**octave
        u, v = (x - x.min()) / spacing, (y - y.min()) / spacing
        lattice = rng.random((int(u.max()) + 2, int(v.max()) + 2))
        i, j = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
        fu, fv = u - i, v - j
        su, sv = fu * fu * (3 - 2 * fu), fv * fv * (3 - 2 * fv)
        bottom = lattice[i, j] * (1 - su) + lattice[i + 1, j] * su
        top = lattice[i, j + 1] * (1 - su) + lattice[i + 1, j + 1] * su
        total += config.terrain_roughness**octave * (bottom * (1 - sv) + top * sv)
    return total


def _terrain(rng, config, bounds):
    """(heights (nx + 1, ny + 1), origin (2,), amplitude): the heightfield over the
    footprint of ``bounds``, its lowest vertex at 0 and its highest at the amplitude."""
    cell = config.terrain_cell
    n = np.ceil((bounds[1, :2] - bounds[0, :2]) / cell - 1e-9).astype(np.int64)
    x, y = np.meshgrid(np.arange(n[0] + 1) * cell, np.arange(n[1] + 1) * cell, indexing="ij")
    amplitude = float(rng.uniform(*config.terrain_amplitude_range))
    noise = _fbm(rng, x, y, config)
    spread = noise.max() - noise.min()
    heights = amplitude * (noise - noise.min()) / spread if spread > 0 else np.zeros_like(x)
    return heights, (float(bounds[0, 0]), float(bounds[0, 1])), amplitude


def _ground(terrain: Scene, xy: np.ndarray) -> np.ndarray:
    """(N,) terrain height under the points ``xy`` (N, 2) [m]."""
    return np.array([terrain_height(float(x), float(y), terrain) for x, y in xy])


def _trunk_bases(rng, config):
    """(N, 3) trunk base x, y and radius: dart throwing over the forest rectangle, a
    candidate kept when its base surface keeps ``min_gap`` to every kept one."""
    wanted = round(config.density * config.length * config.width)
    low = np.array([0.0, -config.width / 2, config.trunk_radius_range[0]])
    high = np.array([config.length, config.width / 2, config.trunk_radius_range[1]])
    candidates = low + (high - low) * rng.random((_CANDIDATES_PER_TREE * max(wanted, 1), 3))
    kept = np.empty((wanted, 3))
    count = 0
    for x, y, r in candidates:
        if count == wanted:
            break
        gaps = np.hypot(kept[:count, 0] - x, kept[:count, 1] - y) - kept[:count, 2] - r
        if gaps.size == 0 or gaps.min() >= config.min_gap:
            kept[count] = x, y, r
            count += 1
    if count < wanted:
        logger.warning(
            "density %.3f trunks/m^2 does not fit with min_gap=%.2f m: placed %d of %d "
            "trunks after %d candidates; lower density or min_gap for the full count",
            config.density,
            config.min_gap,
            count,
            wanted,
            candidates.shape[0],
        )
    return kept[:count]


def _unit(azimuth: np.ndarray, elevation: np.ndarray) -> np.ndarray:
    """(N, 3) unit vectors at ``azimuth`` from +x and ``elevation`` above horizontal."""
    return np.c_[
        np.cos(elevation) * np.cos(azimuth),
        np.cos(elevation) * np.sin(azimuth),
        np.sin(elevation),
    ]


def _slots(rng, slots: int, clutter: float, count: int) -> np.ndarray:
    """(count,) int: how many of ``slots`` are filled per trunk, each with ``clutter``."""
    return rng.binomial(slots, clutter, size=count)


def _trunks(rng, config, terrain):
    """(trunks (N, 7), axes (N, 3) unit, lengths (N,))."""
    bases = _trunk_bases(rng, config)
    n = bases.shape[0]
    lean = rng.uniform(0.0, config.max_lean, n)
    axes = _unit(rng.uniform(0.0, 2 * math.pi, n), math.pi / 2 - lean)
    lengths = rng.uniform(*config.trunk_height_range, n)
    p0 = np.c_[bases[:, :2], _ground(terrain, bases[:, :2])]
    return np.c_[p0, p0 + lengths[:, None] * axes, bases[:, 2]], axes, lengths


def _branches(rng, config, trunks, axes, lengths):
    """(B, 7) and their trunks' indices (B,): branches leaving each trunk's axis at
    ``branch_height_range`` (clipped to the trunk), pitched ``branch_pitch_range``, at a
    uniform yaw."""
    owner = np.repeat(
        np.arange(trunks.shape[0]),
        _slots(rng, config.branches_per_tree, config.clutter, trunks.shape[0]),
    )
    n = owner.size
    along = np.minimum(rng.uniform(*config.branch_height_range, n), lengths[owner])
    p0 = trunks[owner, :3] + along[:, None] * axes[owner]
    direction = _unit(rng.uniform(0, 2 * math.pi, n), rng.uniform(*config.branch_pitch_range, n))
    p1 = p0 + rng.uniform(*config.branch_length_range, n)[:, None] * direction
    return np.c_[p0, p1, rng.uniform(*config.branch_radius_range, n)], owner


def _limbs(rng, config, trunks, axes, lengths):
    """(L, 7) and their trunks' indices (L,): hanging limbs from a trunk's axis, ``drop``
    above their tip, out to a tip ``limb_tip_range`` above the trunk's base at a
    ``limb_reach_range`` horizontal reach; a limb whose attachment would lie above its
    trunk's top is not grown."""
    n_trees = trunks.shape[0]
    owner = np.repeat(
        np.arange(n_trees), _slots(rng, config.limbs_per_tree, config.clutter, n_trees)
    )
    n = owner.size
    tip = rng.uniform(*config.limb_tip_range, n)
    attach = tip + rng.uniform(*config.limb_drop_range, n)
    reach = rng.uniform(*config.limb_reach_range, n)
    yaw = rng.uniform(0, 2 * math.pi, n)
    along = attach / axes[owner, 2]
    p0 = trunks[owner, :3] + along[:, None] * axes[owner]
    p1 = np.c_[p0[:, :2] + reach[:, None] * _unit(yaw, np.zeros(n))[:, :2], trunks[owner, 2] + tip]
    grown = along <= lengths[owner]
    return np.c_[p0, p1, rng.uniform(*config.branch_radius_range, n)][grown], owner[grown]


def _canopy(rng, config, trunks, lengths):
    """(C, 4) and their trunks' indices (C,): canopy spheres within ``canopy_spread`` of
    a trunk's top, their underside ``canopy_underside_range`` above its base, kept where
    that is below the top."""
    n_trees = trunks.shape[0]
    owner = np.repeat(
        np.arange(n_trees), _slots(rng, config.canopy_per_tree, config.clutter, n_trees)
    )
    n = owner.size
    radius = rng.uniform(*config.canopy_radius_range, n)
    underside = rng.uniform(*config.canopy_underside_range, n)
    offset = config.canopy_spread * np.sqrt(rng.random(n))
    xy = (
        trunks[owner, 3:5]
        + offset[:, None] * _unit(rng.uniform(0, 2 * math.pi, n), np.zeros(n))[:, :2]
    )
    spheres = np.c_[xy, trunks[owner, 2] + underside + radius, radius]
    kept = underside < trunks[owner, 5] - trunks[owner, 2]
    return spheres[kept], owner[kept]


def _uniform_xy(rng, config, n):
    """(n, 2) points uniform over the forest rectangle."""
    low = np.array([0.0, -config.width / 2])
    high = np.array([config.length, config.width / 2])
    return low + (high - low) * rng.random((n, 2))


def _bushes(rng, config, terrain, n_trees):
    """(U, 4): bushes over the forest, centred U(0, radius) above the terrain."""
    n = rng.binomial(round(config.bushes_per_tree * n_trees), config.clutter)
    xy = _uniform_xy(rng, config, n)
    radius = rng.uniform(*config.bush_radius_range, n)
    return np.c_[xy, _ground(terrain, xy) + radius * rng.random(n), radius]


def _logs(rng, config, terrain, n_trees):
    """(G, 7): fallen logs. The resting end's axis lies ``radius`` above the terrain,
    the other end ``radius + raise``, ``log_length_range`` away horizontally at a
    uniform yaw mirrored back into the forest where it would leave it."""
    n = rng.binomial(round(config.logs_per_tree * n_trees), config.clutter)
    p0 = _uniform_xy(rng, config, n)
    step = (
        rng.uniform(*config.log_length_range, n)[:, None]
        * _unit(rng.uniform(0, 2 * math.pi, n), np.zeros(n))[:, :2]
    )
    low = np.array([0.0, -config.width / 2])
    high = np.array([config.length, config.width / 2])
    outside = (p0 + step < low) | (p0 + step > high)
    p1 = p0 + np.where(outside, -step, step)
    radius = rng.uniform(*config.log_radius_range, n)
    raise_ = rng.uniform(*config.log_raise_range, n)
    z0 = _ground(terrain, p0) + radius
    z1 = _ground(terrain, p1) + radius + raise_
    return np.c_[p0, z0, p1, z1, radius]


def _segment_distances(capsules: np.ndarray, point: np.ndarray) -> np.ndarray:
    """(N,) distance from ``point`` (3,) to each capsule's surface [m]."""
    a, b = capsules[:, :3], capsules[:, 3:6]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", point - a, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
    return np.linalg.norm(point - (a + t[:, None] * ab), axis=1) - capsules[:, 6]


def _clear_of(shapes: np.ndarray, points: tuple[np.ndarray, ...], radius: float) -> np.ndarray:
    """(N,) bool: the rows of ``shapes`` (capsules (N, 7) or spheres (N, 4)) whose surface
    keeps ``radius`` from every point of ``points``."""
    keep = np.ones(shapes.shape[0], dtype=bool)
    for point in points:
        if shapes.shape[1] == 7:
            distance = _segment_distances(shapes, point)
        else:
            distance = np.linalg.norm(shapes[:, :3] - point, axis=1) - shapes[:, 3]
        keep &= distance >= radius
    return keep


def flight_bounds(config: Forest3DConfig) -> np.ndarray:
    """(2, 3) the flight volume's low and high corners [m]
    (:attr:`Forest3DConfig.flight_volume`)."""
    return np.array(config.flight_volume, dtype=np.float64)


def _draw(rng: np.random.Generator, config: Forest3DConfig, bounds: np.ndarray) -> dict:
    """One forest's shapes, terrain, start and goal (every draw from ``rng``, in order)."""
    heights, origin, amplitude = _terrain(rng, config, bounds)
    terrain = make_scene(heights=heights, origin=origin, cell=config.terrain_cell)
    ends = np.array([[-config.start_offset, 0.0], [config.length + config.start_offset, 0.0]])
    ends[:, 1] = rng.uniform(-config.lateral_spread, config.lateral_spread, 2)
    start, goal = np.c_[ends, _ground(terrain, ends) + config.altitude]
    trunks, axes, lengths = _trunks(rng, config, terrain)
    n_trees = trunks.shape[0]
    carried = {
        "branches": _branches(rng, config, trunks, axes, lengths),
        "limbs": _limbs(rng, config, trunks, axes, lengths),
        "canopy": _canopy(rng, config, trunks, lengths),
    }
    loose = {
        "bushes": _bushes(rng, config, terrain, n_trees),
        "logs": _logs(rng, config, terrain, n_trees),
    }
    # A trunk too near start or goal goes with all it carries; any other shape by itself.
    standing = _clear_of(trunks, (start, goal), config.clear_radius)
    kept = {"trunks": trunks[standing]}
    for kind, (rows, owner) in carried.items():
        kept[kind] = rows[_clear_of(rows, (start, goal), config.clear_radius) & standing[owner]]
    for kind, rows in loose.items():
        kept[kind] = rows[_clear_of(rows, (start, goal), config.clear_radius)]
    return dict(kept, heights=heights, origin=origin, amplitude=amplitude, start=start, goal=goal)


def _read_only(array: np.ndarray) -> np.ndarray:
    """A read-only C-contiguous float64 copy of ``array``."""
    out = np.array(array, dtype=np.float64, order="C")
    out.flags.writeable = False
    return out


def generate_forest3d(
    config: Forest3DConfig, rng: np.random.Generator, *, check_route: bool = True
) -> Forest3D:
    """A random 3D forest with a route at the inflated radius (see the module docstring).

    Args:
        config: what to draw.
        rng: the only source of randomness; the same state gives a bit-identical forest.
        check_route: False skips the route check (and ``needs_altitude_change`` is None):
            for timing and for callers that check routes their own way.

    Returns:
        A :class:`Forest3D`.

    Raises:
        RuntimeError: no forest with a route in ``config.max_attempts`` draws.
    """
    bounds = flight_bounds(config)
    inflated = config.vehicle_radius + config.route_margin
    for attempt in range(1, config.max_attempts + 1):
        drawn = _draw(rng, config, bounds)
        scene = make_scene(
            np.concatenate([drawn[kind] for kind in KINDS[:4]]),
            np.concatenate([drawn[kind] for kind in KINDS[4:]]),
            drawn["heights"],
            drawn["origin"],
            config.terrain_cell,
        )
        routes = None
        if check_route:
            routes = find_routes(
                scene, drawn["start"], drawn["goal"], bounds, inflated, config.route_resolution
            )
            if not routes.route:
                continue
        return Forest3D(
            scene=scene,
            start=_read_only(drawn["start"]),
            goal=_read_only(drawn["goal"]),
            bounds=_read_only(bounds),
            **{kind: _read_only(drawn[kind]) for kind in KINDS},
            terrain_amplitude=drawn["amplitude"],
            attempts=attempt,
            routes=routes,
        )
    raise RuntimeError(
        f"no 3D forest with a route at the inflated radius {inflated:g} m in "
        f"max_attempts={config.max_attempts} draws (density={config.density}, "
        f"clutter={config.clutter}, min_gap={config.min_gap}, width={config.width}, "
        f"ceiling={config.ceiling}); lower density or clutter, raise min_gap or the "
        f"ceiling, widen the forest, or raise max_attempts."
    )


def hand_built_forest3d(
    scene: Scene, start: np.ndarray, goal: np.ndarray, bounds: np.ndarray, vehicle_radius: float
) -> Forest3D:
    """A hand-built 3D scene checked and frozen into a :class:`Forest3D` (the env's reset
    option ``scene``).

    Its capsules are reported as ``trunks`` and its spheres as ``canopy`` (a hand-built
    scene has no kinds; the scene itself holds the shapes as given), no other kind,
    ``attempts`` 0 and ``routes`` None (no route is certified).

    Args:
        scene: the shapes and terrain (:func:`uav_nav_gym.geometry3d.make_scene`).
        start, goal: (3,) world frame [m]: finite, inside ``bounds``, and at least
            ``vehicle_radius`` from every surface of ``scene`` (a start closer would begin
            in a collision, a goal closer could not be reached without one).
        bounds: (2, 3) the flight volume's low and high corners [m].
        vehicle_radius: [m].

    Raises:
        ValueError: naming what is wrong and what was expected.
    """
    if not isinstance(scene, Scene):
        raise ValueError(
            f"scene is a {type(scene).__name__}: expected a geometry3d.Scene, built with "
            "uav_nav_gym.geometry3d.make_scene(capsules, spheres, heights, origin, cell)."
        )
    bounds = np.asarray(bounds, dtype=np.float64)
    points = {}
    for name, value in (("start", start), ("goal", goal)):
        p = np.asarray(value, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(
                f"{name} = {np.asarray(value).tolist()} (shape {p.shape}): expected three "
                "finite coordinates [x, y, z] in metres."
            )
        if np.any(p < bounds[0]) or np.any(p > bounds[1]):
            raise ValueError(
                f"{name} = {p.tolist()} lies outside the flight volume "
                f"{bounds[0].tolist()} .. {bounds[1].tolist()}: move it inside, or enlarge "
                "the volume (Forest3DConfig.length, width, start_offset, end_margin, ceiling)."
            )
        # The height above the terrain bounds the distance to it, so the search stays
        # local; off the terrain nothing is near (1 km keeps the search finite).
        above = float(p[2] - terrain_height(p[0], p[1], scene)) if scene.cell_top.size else 1e3
        gap = float(clearance(p, min(above, 1e3), scene))
        if gap < vehicle_radius:
            raise ValueError(
                f"{name} = {p.tolist()} is {gap:.3f} m from the nearest surface of the "
                f"scene: expected at least the vehicle radius {vehicle_radius} m; move it "
                "away from the shapes and above the terrain."
            )
        points[name] = p
    amplitude = float(np.ptp(scene.heights)) if scene.heights.size else 0.0
    no_capsules, no_spheres = np.zeros((0, 7)), np.zeros((0, 4))
    return Forest3D(
        scene=scene,
        start=_read_only(points["start"]),
        goal=_read_only(points["goal"]),
        bounds=_read_only(bounds),
        trunks=_read_only(scene.capsules),
        branches=_read_only(no_capsules),
        limbs=_read_only(no_capsules),
        logs=_read_only(no_capsules),
        canopy=_read_only(scene.spheres),
        bushes=_read_only(no_spheres),
        terrain_amplitude=amplitude,
        attempts=0,
        routes=None,
    )
