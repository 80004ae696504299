"""The lidar of the 3D world (``UAVForest3D-v0``): exact returns on capsules, spheres and
the terrain, cast one shape's angular window at a time (compiled).

Frames and units as :mod:`uav_nav_gym.sensors`: the lidar sits at the vehicle's centre,
its beams are fixed in the body frame (:func:`uav_nav_gym.sensors.beam_directions`:
``channels`` rings at ``linspace(-elevation_fov, +elevation_fov, channels)``,
``azimuth_bins`` beams per ring at ``2 pi bin / azimuth_bins``) and rotated into the
world frame by the vehicle's attitude; ranges and points in metres. A beam returns at
the first surface of :mod:`uav_nav_gym.geometry3d`'s scene (capsule, sphere, terrain)
within range; no return reads ``max_range`` with hit 0, as in the 2D world.

**Exact, and the same as** :func:`uav_nav_gym.geometry3d.cast`: every beam's range is the
minimum over the same closed-form intersectors ``cast`` runs, on the same world-frame
directions (:func:`world_directions`), so the ranges, capped at ``max_range``, are
bit-identical to ``cast(position, world_directions(rotation, body_directions),
max_range, scene)`` (``tests/test_env3d.py`` and ``tests/test_lidar3d.py`` check it, the
first also against a marched reference).

**Why not** ``cast`` **itself.** ``cast`` tests every beam against every shape within
range (a bounding-sphere test each): 2,880 beams times the hundred-odd shapes within 5 m
of a default 3D forest is most of a millisecond per scan. Here the loop runs shapes
outside and beams inside, and each shape visits only the beams inside its angular
window: the bounding sphere of radius R at distance D from the lidar subtends the cone
of half-angle ``asin(R / D)`` about its centre's direction, and a beam of elevation phi
lies within angle ``alpha`` of a direction at elevation e and azimuth a exactly when its
azimuth is within ``acos((cos alpha - sin phi sin e) / (cos phi cos e))`` of a. Per ring
that is one contiguous run of azimuth bins (wrapped), found in closed form; a lidar
inside the bounding sphere visits every beam. A beam outside the window cannot meet the
shape, so nothing is lost: the window is widened by ``_WINDOW_MARGIN`` rad against
rounding, and its trigonometry is replaced by upper bounds where they are cheap and tight
(``alpha`` by ``s / sqrt(1 - s^2)`` >= ``asin(s)`` for ``s = R / D < 0.5``, within
``s^3 / 3``; ``sin alpha`` by ``s`` plus the margin; ``cos e`` by the centre's horizontal
share of its distance): a window may hold a beam more, never one fewer
(``tests/test_lidar3d.py`` checks the bounds on a dense grid). A capsule piece beyond the
range or above or below the rings has no window
(found before the azimuth's trigonometry), and a beam of a piece's window that misses
the piece's own ball is not tested there (it cannot first enter the shape in that piece;
another piece's ball holds its entry, and its window holds the beam). The terrain is
ranged per beam afterwards with its DDA (:func:`uav_nav_gym.geometry3d.ray_terrain`),
stopped at the nearest shape already found (a later hit cannot be the first); a beam
above the scan's local terrain band at both ends skips it with one multiply.

**Cost** (issue 25: the 3D env at >= 50% of the 2D env's steps/s; ``benchmarks/bench_env.py
--only-world3d``). The per-beam intersectors take floats only: in numba 0.68 an array
handed to an inlined function inside a loop costs atomic reference counts per call,
which cost more than a beam that misses. A window's beam is tested against the piece's
ball in one branch (about 60% meet it, so four separate tests were often mispredicted).
The ranges are unchanged by every cull above
(``tests/test_lidar3d.py``: bit for bit against ``cast`` on 24 random scenes).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from uav_nav_gym.config import LidarConfig
from uav_nav_gym.geometry3d import Scene, ray_shape, ray_terrain, shape_of
from uav_nav_gym.sensors import add_clutter, apply_noise, beam_directions

__all__ = ["Beams", "beams", "scan3d", "scan3d_into", "scan_ranges", "world_directions"]

# Radians added to every angular window: far above the rounding of the beams' and the
# shapes' angles (~1e-15 rad), far below a beam spacing (~0.03 rad).
_WINDOW_MARGIN = 1e-6
# A capsule's window is taken over pieces of its axis at most this long [m]: shorter
# pieces give tighter windows and more of them (0.5 m: fewest beam tests per scan).
_PIECE = 0.5


class Beams(NamedTuple):
    """A lidar's beams as the compiled scan reads them.

    Attributes:
        body_directions: (N, 3) float64 unit beams, body frame
            (:func:`uav_nav_gym.sensors.beam_directions`), ``N = channels * bins``, beam
            ``channel * bins + bin``.
        elevations: (channels,) float64 each ring's elevation [rad], ascending.
        bins: azimuth bins per ring (bin b at azimuth ``2 pi b / bins`` [rad]).
        max_range: the nominal range [m].
    """

    body_directions: np.ndarray
    elevations: np.ndarray
    bins: int
    max_range: float


def beams(lidar: LidarConfig) -> Beams:
    """The :class:`Beams` of ``lidar`` (its elevations as ``beam_directions`` has them)."""
    if lidar.channels == 1:
        elevations = np.zeros(1)
    else:
        elevations = np.linspace(-lidar.elevation_fov, lidar.elevation_fov, lidar.channels)
    return Beams(beam_directions(lidar), elevations, lidar.azimuth_bins, float(lidar.max_range))


@numba.njit(cache=True)
def _world_soa(rotation: np.ndarray, body_directions: np.ndarray) -> np.ndarray:
    """(3, N) float64 the beams in the world frame, one row per axis (rows stream and
    vectorise; rows of (N, 3) do not)."""
    n = body_directions.shape[0]
    world = np.empty((3, n))
    for c in range(3):
        r0, r1, r2 = rotation[c, 0], rotation[c, 1], rotation[c, 2]
        row = world[c]
        for i in range(n):
            bx, by, bz = body_directions[i, 0], body_directions[i, 1], body_directions[i, 2]
            row[i] = r0 * bx + r1 * by + r2 * bz
    return world


@numba.njit(cache=True)
def world_directions(rotation: np.ndarray, body_directions: np.ndarray) -> np.ndarray:
    """(N, 3) float64 the beams in the world frame: ``rotation`` (3, 3, world from body)
    applied to each row of ``body_directions`` (N, 3); the directions the scan casts."""
    return np.ascontiguousarray(_world_soa(rotation, body_directions).T)


@numba.njit(cache=True, inline="always")
def _window(offset, radius, rotation, rings, cast_range):
    """The beams whose direction may pass through the ball of ``radius`` [m] whose centre
    lies at ``offset`` = (wx, wy, wz) from the lidar (world frame) within ``cast_range``
    [m] (``rotation``: world from body, its nine entries row by row as floats, since an
    array passed into an inlined function costs reference counts per call): ``(first_ring,
    last_ring, first_bin, count)``, the rings within the ball's angular
    radius of its centre's elevation and, in each, ``count`` azimuth bins from
    ``first_bin`` (wrapped) within the cap's azimuth spread ``asin(sin alpha / cos e)``;
    count 0 for none (a ball beyond the range, above or below the rings: found before the
    azimuth's trigonometry). ``rings`` = (lowest elevation [rad], ring spacing [rad],
    channels, bins)."""
    wx, wy, wz = offset
    lowest, spacing, channels, bins = rings
    dist = math.sqrt(wx * wx + wy * wy + wz * wz)
    if dist - radius > cast_range:
        return 0, -1, 0, 0
    first_ring, last_ring, first, count = 0, channels - 1, 0, bins
    if dist > radius * (1.0 + 1e-9) + 1e-12:  # else the lidar is inside: every beam
        # The centre's direction in the body frame (the rotation transposed).
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation
        ux = r00 * wx + r10 * wy + r20 * wz
        uy = r01 * wx + r11 * wy + r21 * wz
        uz = r02 * wx + r12 * wy + r22 * wz
        # The ball's angular radius asin(sine), bounded above without the trigonometry:
        # asin(s) <= s / sqrt(1 - s^2) (= tan(asin s)), within s^3 / 3 of it (~1e-3 rad
        # for the usual s ~ 0.15, against ~0.03 rad between beams); near s = 1 asin itself.
        sine = min(radius / dist, 1.0)
        if sine < 0.5:
            alpha = sine / math.sqrt(1.0 - sine * sine) + _WINDOW_MARGIN
        else:
            alpha = math.asin(sine) + _WINDOW_MARGIN
        elevation = math.asin(max(min(uz / dist, 1.0), -1.0))
        if channels > 1:
            # The rings are evenly spaced: floor and ceil widen the run.
            low = elevation - alpha - lowest
            first_ring = max(math.floor(low / spacing), 0)
            last_ring = min(math.ceil((low + 2.0 * alpha) / spacing), channels - 1)
            if first_ring > last_ring:
                return 0, -1, 0, 0
        elif abs(elevation) > alpha:
            return 0, -1, 0, 0
        if abs(elevation) + alpha < 0.5 * math.pi:  # else the cap holds a pole
            # sin(asin(sine) + margin) <= sine + margin, and cos(elevation) is the centre's
            # horizontal share of its distance: the spread without sin or cos, as wide or
            # wider (the margins cover the rounding).
            level = math.sqrt(ux * ux + uy * uy) / dist
            widest = sine + 2.0 * _WINDOW_MARGIN
            spread = math.asin(min(widest / level, 1.0)) + _WINDOW_MARGIN
            azimuth = math.atan2(uy, ux)
            step = 2.0 * math.pi / bins
            first = math.ceil((azimuth - spread) / step)
            count = min(math.floor((azimuth + spread) / step) - first + 1, bins)
    return first_ring, last_ring, first, count


@numba.njit(cache=True)
def _local_span(origin, reach, scene):
    """(2,) the lowest and highest terrain vertex of the cells within ``reach`` [m] of
    ``origin`` in x and y: a tighter band for one scan's terrain traversal than the whole
    terrain's (the whole terrain's span when no cell is within reach)."""
    heights, cell_top, corner, cell = scene.heights, scene.cell_top, scene.origin, scene.cell
    nx, ny = cell_top.shape
    span = scene.terrain_span.copy()
    if nx == 0:
        return span
    i0 = max(math.floor((origin[0] - reach - corner[0]) / cell), 0)
    i1 = min(math.floor((origin[0] + reach - corner[0]) / cell), nx - 1)
    j0 = max(math.floor((origin[1] - reach - corner[1]) / cell), 0)
    j1 = min(math.floor((origin[1] + reach - corner[1]) / cell), ny - 1)
    if i0 > i1 or j0 > j1:
        return span
    low, high = math.inf, -math.inf
    for i in range(i0, i1 + 2):
        for j in range(j0, j1 + 2):
            low = min(low, heights[i, j])
            high = max(high, heights[i, j])
    span[0], span[1] = low, high
    return span


@numba.njit(cache=True)
def scan_ranges(
    origin: np.ndarray,
    rotation: np.ndarray,
    body_directions: np.ndarray,
    elevations: np.ndarray,
    bins: int,
    cast_range: float,
    scene: Scene,
) -> np.ndarray:
    """(N,) float64 distance along each beam to its first surface within ``cast_range``
    [m]; ``inf`` or a value above ``cast_range`` where there is none (a shape met beyond
    the range may or may not be reported); 0 for a beam from inside a shape.

    Shapes are visited nearest first (by the near side of their bounding sphere), so a
    farther shape's beams are mostly rejected by one comparison (met beyond the range
    found); a capsule's window is the union of the windows of its pieces of at most
    ``_PIECE`` m (a long trunk's bounding sphere would cover half the field of view), a
    sphere's is its own. Each beam is ranged against a shape once (``stamp``).

    Args:
        origin: (3,) the lidar's position, world frame [m]; rotation: (3, 3) world from
            body; body_directions, elevations, bins: the fields of :class:`Beams`;
            cast_range: how far to look [m]; scene: the shapes and terrain.
    """
    world = _world_soa(rotation, body_directions)
    dx, dy, dz = world[0], world[1], world[2]
    n_rays = world.shape[1]
    best = np.full(n_rays, np.inf)
    stamp = np.full(n_rays, -1, dtype=np.int64)
    bounds = scene.bounds
    capsules = scene.capsules
    n_caps = capsules.shape[0]
    ox, oy, oz = origin[0], origin[1], origin[2]
    # The cull of geometry3d.cast: shapes whose bounding sphere reaches within range.
    near = np.empty(bounds.shape[0], dtype=np.int64)
    gap = np.empty(bounds.shape[0])
    count = 0
    for k in range(bounds.shape[0]):
        dist = math.sqrt(
            (bounds[k, 0] - ox) ** 2 + (bounds[k, 1] - oy) ** 2 + (bounds[k, 2] - oz) ** 2
        )
        if dist - bounds[k, 3] <= cast_range:
            near[count] = k
            gap[count] = dist - bounds[k, 3]
            count += 1
    order = np.argsort(gap[:count])
    channels = elevations.shape[0]
    spacing = (elevations[channels - 1] - elevations[0]) / (channels - 1) if channels > 1 else 0.0
    rings = (elevations[0], spacing, channels, bins)
    rot = (
        rotation[0, 0],
        rotation[0, 1],
        rotation[0, 2],
        rotation[1, 0],
        rotation[1, 1],
        rotation[1, 2],
        rotation[2, 0],
        rotation[2, 1],
        rotation[2, 2],
    )
    for n in range(count):
        k = near[order[n]]
        shape = shape_of(bounds, capsules, k)
        # The pieces whose balls cover the shape: a sphere whole, a capsule's axis cut
        # into pieces of at most _PIECE with its radius added.
        cx, cy, cz, radius = bounds[k, 0], bounds[k, 1], bounds[k, 2], bounds[k, 3]
        ax = ay = az = ex = ey = ez = 0.0
        pieces = 1
        if k < n_caps:
            ax, ay, az = capsules[k, 0], capsules[k, 1], capsules[k, 2]
            ex, ey, ez = capsules[k, 3] - ax, capsules[k, 4] - ay, capsules[k, 5] - az
            length = math.sqrt(ex * ex + ey * ey + ez * ez)
            pieces = max(1, math.ceil(length / _PIECE))
            radius = 0.5 * length / pieces + capsules[k, 6]
        for p in range(pieces):
            if k < n_caps:
                f = (p + 0.5) / pieces
                cx, cy, cz = ax + f * ex, ay + f * ey, az + f * ez
            wx, wy, wz = cx - ox, cy - oy, cz - oz
            window = _window((wx, wy, wz), radius, rot, rings, cast_range)
            first_ring, last_ring, first, width = window
            first %= bins  # once per window: an integer division per beam costs more
            # A beam that misses this piece's ball (or meets it beyond the range found)
            # cannot first enter the shape here; it is left unstamped, so another piece's
            # ball it does meet still tests it (the balls cover the shape; the margin
            # covers rounding).
            margin = radius * (1.0 + 1e-9) + 1e-9
            margin2 = margin * margin
            ww = wx * wx + wy * wy + wz * wz
            for ch in range(first_ring, last_ring + 1):
                row = ch * bins
                column = first
                for _ in range(width):
                    ray = row + column
                    column = column + 1 if column + 1 < bins else 0
                    along = wx * dx[ray] + wy * dy[ray] + wz * dz[ray]
                    # One branch, not four: about 60% of the beams of a window meet the
                    # ball, so each test of its own would be mispredicted often.
                    meets = (
                        (ww - along * along <= margin2)
                        & (along + margin >= 0.0)
                        & (along - margin <= best[ray])
                        & (stamp[ray] != k)
                    )
                    if meets:
                        stamp[ray] = k
                        ray_ = (ox, oy, oz, dx[ray], dy[ray], dz[ray])
                        t = ray_shape(ray_, shape[0], shape[1], shape[2], best[ray])
                        if t < best[ray]:
                            best[ray] = t
    span = _local_span(origin, cast_range, scene)
    grid = (scene.origin[0], scene.origin[1], scene.cell, span[0], span[1])
    heights, cell_top = scene.heights, scene.cell_top
    high = grid[4] + 1e-9
    for ray in range(n_rays):
        reach = min(best[ray], cast_range)
        # ray_terrain's own first test, here: most beams stay above the terrain, and a
        # call with arrays costs more than the test.
        if oz > high and oz + dz[ray] * reach > high:
            continue
        t = ray_terrain((ox, oy, oz, dx[ray], dy[ray], dz[ray]), reach, heights, cell_top, grid)
        if t < best[ray]:
            best[ray] = t
    return best


@numba.njit(cache=True)
def scan3d_into(
    position: np.ndarray,
    rotation: np.ndarray,
    scene: Scene,
    beams: Beams,
    faults: tuple,
    ranges: np.ndarray,
    points: np.ndarray,
    hits: np.ndarray,
) -> None:
    """One scan, written into caller-owned arrays, with an episode's lidar faults.

    Args:
        position: (3,) world frame [m]; rotation: (3, 3) world from body.
        scene: the shapes and terrain; beams: the lidar (:class:`Beams`).
        faults: the tuple ``(sensed_range, dead, clutter, clutter_low, clutter_high)``: how
            far the beams sense [m] (``beams.max_range`` without faults), (N,) bool beams
            that never return (all False without), and the spurious returns' uniforms (2 k,)
            and range [m] as :func:`uav_nav_gym.sensors.faulty_scan_into` adds them (empty
            without).
        ranges: (N,) float64 [m], points: (N, 3) float32 body frame [m], hits: (N,)
            float32: outputs; a lost or missing return reads ``max_range`` with hit 0.
    """
    body = beams.body_directions
    max_range = beams.max_range
    sensed_range, dead, clutter, clutter_low, clutter_high = faults
    best = scan_ranges(position, rotation, body, beams.elevations, beams.bins, sensed_range, scene)
    for i in range(body.shape[0]):
        t = best[i]
        hit = t <= sensed_range and not dead[i]
        if not hit:
            t = max_range
        ranges[i] = t
        points[i, 0] = t * body[i, 0]
        points[i, 1] = t * body[i, 1]
        points[i, 2] = t * body[i, 2]
        hits[i] = 1.0 if hit else 0.0
    if clutter.shape[0] > 0:
        add_clutter(
            ranges, hits, points, body, dead, sensed_range, clutter, clutter_low, clutter_high
        )


def scan3d(
    position: np.ndarray,
    rotation: np.ndarray,
    scene: Scene,
    lidar: LidarConfig,
    rng: np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One noisy scan from the vehicle's pose, as :func:`uav_nav_gym.sensors.scan` in the
    2D world.

    Args:
        position: (3,) world frame [m]; rotation: (3, 3) world from body.
        scene: the shapes and terrain (:func:`uav_nav_gym.geometry3d.make_scene`).
        lidar: the sensor (its noise model as :func:`uav_nav_gym.sensors.apply_noise`).
        rng: the noise's source; required when ``range_noise_std`` or ``dropout`` is
            non-zero, never touched otherwise.

    Returns:
        ``(points, hits)``: (N, 3) float32 body-frame points [m] (no return: the point at
        ``max_range`` along the beam) and (N,) float32 hit flags.
    """
    position = np.asarray(position, dtype=np.float64)
    rotation = np.asarray(rotation, dtype=np.float64)
    if position.shape != (3,) or rotation.shape != (3, 3):
        raise ValueError(
            f"position has shape {position.shape} and rotation {rotation.shape}: expected "
            "(3,) [m] and (3, 3) world-from-body."
        )
    geometry = beams(lidar)
    n = geometry.body_directions.shape[0]
    ranges = np.empty(n)
    points = np.empty((n, 3), dtype=np.float32)
    hits = np.empty(n, dtype=np.float32)
    no_dead = np.zeros(n, dtype=np.bool_)
    faults = (geometry.max_range, no_dead, np.empty(0), 0.0, 0.0)
    scan3d_into(position, rotation, scene, geometry, faults, ranges, points, hits)
    if lidar.range_noise_std == 0.0 and lidar.dropout == 0.0:
        return points, hits
    return apply_noise(ranges, hits, lidar, geometry.body_directions, rng)
