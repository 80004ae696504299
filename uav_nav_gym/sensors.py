"""The lidar: beam geometry and ray casting against the forest's trunks and the ground.

Frames and units: the lidar sits at the vehicle's centre; beam directions are fixed in
the body frame (x forward, y left, z up) and rotated into the world frame (x along the
course, z up) by the vehicle's attitude. Ranges and points are in metres.

A ray returns at the nearest of: a trunk's side (vertical cylinder, ``0 <= z <= height``),
a trunk's top (the disk at ``z = height``, seen from above), and the ground ``z = 0``
(downward rays only). A ray with nothing within ``max_range`` reports ``max_range`` and
``hit = False``, so "no return" is never mistaken for a return at full range.

Speed: :func:`scan` runs the rotation, culling and casting in one compiled call
(``benchmarks/bench_lidar.py`` compares it with a vectorised numpy caster).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import NamedTuple

import numba
import numpy as np

from uav_nav_gym.config import LidarConfig, SensorFaultConfig, severity_range
from uav_nav_gym.randomization import draw_severity

__all__ = [
    "FaultParameters",
    "LidarFaults",
    "LidarGeometry",
    "apply_noise",
    "beam_directions",
    "cast_rays",
    "draw_faults",
    "faulty_scan_into",
    "scan",
    "scan_into",
]


class LidarGeometry(NamedTuple):
    """The beams the compiled scans cast, as one argument.

    Attributes:
        body_directions: (N, 3) float64 C-contiguous unit beams, body frame
            (:func:`beam_directions`).
        max_range: the nominal range [m]; a ray with no return reads it.
    """

    body_directions: np.ndarray
    max_range: float


class FaultParameters(NamedTuple):
    """One episode's fixed lidar faults as the compiled scans take them (built once per
    episode by :class:`LidarFaults`; the per-scan clutter draws are passed beside it).

    Attributes:
        sensed_range: the episode's true sensing range [m] (<= the nominal max range).
        dead: (N,) bool, beams that never return.
        clutter_low, clutter_high: range of a spurious return [m].
    """

    sensed_range: float
    dead: np.ndarray
    clutter_low: float
    clutter_high: float


def beam_directions(lidar: LidarConfig) -> np.ndarray:
    """Unit beam directions in the body frame.

    Beam ``i = channel * azimuth_bins + bin`` has elevation
    ``linspace(-elevation_fov, +elevation_fov, channels)[channel]`` (0 when there is one
    channel) and azimuth ``2 pi bin / azimuth_bins``, measured from body x
    counter-clockwise about body z.

    Returns:
        (channels * azimuth_bins, 3) float64, body frame, unit norm, C-contiguous.
    """
    if lidar.channels == 1:
        elevation = np.zeros(1)
    else:
        elevation = np.linspace(-lidar.elevation_fov, lidar.elevation_fov, lidar.channels)
    azimuth = 2.0 * np.pi * np.arange(lidar.azimuth_bins) / lidar.azimuth_bins
    el = np.repeat(elevation, lidar.azimuth_bins)  # channel-major ordering
    az = np.tile(azimuth, lidar.channels)
    directions = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
    return np.ascontiguousarray(directions)


# Per culled trunk, the scan-constant terms of the ray tests (origin relative to axis).
_PX, _PY, _CC, _R2, _H = range(5)


@numba.njit(cache=True)
def _cull(origin: np.ndarray, trees: np.ndarray, max_range: float) -> tuple[np.ndarray, int, bool]:
    """Trunks a ray from ``origin`` can reach within ``max_range``, pre-digested.

    Returns ``(culled, n, inside)``: rows ``[px, py, cc, r^2, h]`` for the first ``n``
    rows of ``culled``, where ``(px, py)`` is the origin relative to the trunk axis and
    ``cc = px^2 + py^2 - r^2``; ``inside`` is True when the origin lies inside a trunk or
    below the ground.
    """
    ox, oy, oz = origin[0], origin[1], origin[2]
    culled = np.empty((trees.shape[0], 5), dtype=np.float64)
    n = 0
    inside = oz < 0.0
    for i in range(trees.shape[0]):
        px = ox - trees[i, 0]
        py = oy - trees[i, 1]
        r = trees[i, 2]
        h = trees[i, 3]
        d2 = px * px + py * py
        reach = max_range + r
        if d2 > reach * reach:
            continue
        cc = d2 - r * r
        if cc < 0.0 and 0.0 <= oz <= h:
            inside = True
        culled[n, _PX] = px
        culled[n, _PY] = py
        culled[n, _CC] = cc
        culled[n, _R2] = r * r
        culled[n, _H] = h
        n += 1
    return culled, n, inside


@numba.njit(cache=True)
def _cast_into(
    oz: float, culled: np.ndarray, n: int, directions: np.ndarray, best: np.ndarray
) -> None:
    """Distance along each ray to its first surface, ``inf`` for none, into ``best``.

    ``directions`` is (3, N), world frame (structure of arrays, so the ray loops stream).
    The loop runs trunks outside, rays inside: per trunk the scan-constant terms stay in
    registers and most rays are rejected by the first sign test (about 1.5x faster than
    rays outside at the presets' densities). The origin must not be inside a trunk.
    """
    dxs = directions[0]
    dys = directions[1]
    dzs = directions[2]
    for i in range(best.shape[0]):
        # Ground, for downward rays only.
        best[i] = -oz / dzs[i] if dzs[i] < 0.0 else np.inf
    for k in range(n):
        px = culled[k, _PX]
        py = culled[k, _PY]
        cc = culled[k, _CC]
        r2 = culled[k, _R2]
        h = culled[k, _H]
        # Side: entry into the infinite cylinder, kept when it lies on the trunk's height.
        # Moving away (b >= 0) or passing by (disc < 0) is the common case, rejected first.
        # An origin above the top but within the radius (cc < 0) can only meet the top.
        if cc >= 0.0:
            for i in range(best.shape[0]):
                dx = dxs[i]
                dy = dys[i]
                b = px * dx + py * dy
                if b < 0.0:
                    a = dx * dx + dy * dy
                    disc = b * b - a * cc
                    if disc >= 0.0:
                        t = (-b - math.sqrt(disc)) / a
                        if t < best[i]:
                            z = oz + t * dzs[i]
                            if 0.0 <= z <= h:
                                best[i] = t
        # Top: the disk at z = h, reached from above. A side entry at z <= h comes first
        # whenever both exist, so testing it after the side keeps the nearest.
        if oz > h:
            for i in range(best.shape[0]):
                dz = dzs[i]
                if dz < 0.0:
                    t = (h - oz) / dz
                    if t < best[i]:
                        qx = px + t * dxs[i]
                        qy = py + t * dys[i]
                        if qx * qx + qy * qy <= r2:
                            best[i] = t


@numba.njit(cache=True)
def _cast_kernel(
    origin: np.ndarray,
    directions: np.ndarray,
    trees: np.ndarray,
    max_range: float,
    ranges: np.ndarray,
    hits: np.ndarray,
) -> None:
    n_rays = directions.shape[0]
    culled, n, inside = _cull(origin, trees, max_range)
    if inside:
        ranges[:] = 0.0
        hits[:] = True
        return
    soa = np.empty((3, n_rays), dtype=np.float64)
    for i in range(n_rays):
        for c in range(3):
            soa[c, i] = directions[i, c]
    _cast_into(origin[2], culled, n, soa, ranges)
    for i in range(n_rays):
        hits[i] = ranges[i] <= max_range
        if not hits[i]:
            ranges[i] = max_range


@numba.njit(cache=True)
def _cast_scan(
    position: np.ndarray,
    rotation: np.ndarray,
    trees: np.ndarray,
    body_directions: np.ndarray,
    max_range: float,
    ranges: np.ndarray,
) -> None:
    """Rotate the beams, cull the trunks within ``max_range`` and cast: (N,) ``ranges``
    to the first surface, ``inf`` for none, all 0 when the origin is buried."""
    n_rays = body_directions.shape[0]
    culled, n, inside = _cull(position, trees, max_range)
    if inside:
        ranges[:] = 0.0
    else:
        world = np.empty((3, n_rays), dtype=np.float64)
        for i in range(n_rays):
            bx = body_directions[i, 0]
            by = body_directions[i, 1]
            bz = body_directions[i, 2]
            for c in range(3):
                world[c, i] = rotation[c, 0] * bx + rotation[c, 1] * by + rotation[c, 2] * bz
        _cast_into(position[2], culled, n, world, ranges)


@numba.njit(cache=True)
def scan_into(
    position: np.ndarray,
    rotation: np.ndarray,
    trees: np.ndarray,
    lidar: LidarGeometry,
    ranges: np.ndarray,
    points: np.ndarray,
    hits: np.ndarray,
) -> None:
    """Rotate, cull, cast and express the returns in the body frame, in one compiled call.

    Args:
        position: (3,) lidar origin, world frame [m]; rotation: (3, 3) world from body.
        trees: (M, 4) ``[x, y, radius, height]`` world frame [m].
        lidar: the beams and the nominal range.
        ranges, points, hits: outputs the caller allocates (cheaper than boxing arrays
            returned by numba): (N,) float64 ranges [m] (``max_range`` for no return),
            (N, 3) float32 body-frame points [m], (N,) float32 hit flags.
    """
    lidar = LidarGeometry(*lidar)  # or a plain tuple of its fields, as scan() passes
    body_directions, max_range = lidar.body_directions, lidar.max_range
    _cast_scan(position, rotation, trees, body_directions, max_range, ranges)
    for i in range(body_directions.shape[0]):
        t = ranges[i]
        hit = t <= max_range
        if not hit:
            t = max_range
            ranges[i] = t
        points[i, 0] = t * body_directions[i, 0]
        points[i, 1] = t * body_directions[i, 1]
        points[i, 2] = t * body_directions[i, 2]
        hits[i] = 1.0 if hit else 0.0


@numba.njit(cache=True)
def faulty_scan_into(
    position: np.ndarray,
    rotation: np.ndarray,
    trees: np.ndarray,
    lidar: LidarGeometry,
    faults: FaultParameters,
    clutter_uniforms: np.ndarray,
    ranges: np.ndarray,
    points: np.ndarray,
    hits: np.ndarray,
) -> None:
    """:func:`scan_into` with faults in the same pass: cast within ``sensed_range``
    only (fewer trunks in reach), dead beams lost, lost returns placed at the nominal
    ``max_range``; then the spurious returns of ``clutter_uniforms`` (2 k,)
    (:meth:`LidarFaults.clutter_draws`). Bit-equal to :func:`scan_into` followed by
    :func:`_fault_kernel` (what ``BatchedVecEnv`` runs)."""
    body_directions, max_range = lidar.body_directions, lidar.max_range
    sensed_range, dead = faults.sensed_range, faults.dead
    _cast_scan(position, rotation, trees, body_directions, sensed_range, ranges)
    for i in range(body_directions.shape[0]):
        t = ranges[i]
        hit = t <= sensed_range and not dead[i]
        if not hit:
            t = max_range
            ranges[i] = t
        points[i, 0] = t * body_directions[i, 0]
        points[i, 1] = t * body_directions[i, 1]
        points[i, 2] = t * body_directions[i, 2]
        hits[i] = 1.0 if hit else 0.0
    add_clutter(
        ranges, hits, points, body_directions, dead, sensed_range, clutter_uniforms,
        faults.clutter_low, faults.clutter_high,
    )  # fmt: skip


def _as_float64(array: np.ndarray) -> np.ndarray:
    """``array`` as float64 without a copy when it already is one (the per-step case)."""
    if type(array) is np.ndarray and array.dtype == np.float64:
        return array
    return np.asarray(array, dtype=np.float64)


def cast_rays(
    origin: np.ndarray, directions: np.ndarray, trees: np.ndarray, max_range: float
) -> tuple[np.ndarray, np.ndarray]:
    """Cast rays from one origin against the trunks and the ground.

    Args:
        origin: (3,) world frame [m].
        directions: (N, 3) world-frame unit vectors.
        trees: (M, 4) ``[x, y, radius, height]`` world frame [m]; M may be 0.
        max_range: the farthest return [m].

    Returns:
        ``(ranges, hit)``: (N,) float64 distance to the first surface along each ray [m]
        (``max_range`` when nothing is within range) and (N,) bool hit flags. A hit exactly
        at ``max_range`` counts. An origin inside a trunk (or below the ground) sees
        everything at range 0 with ``hit = True``: the sensor is buried, and the collision
        check ends the episode anyway.
    """
    directions = _as_float64(directions)
    if directions.ndim != 2 or directions.shape[1] != 3:
        raise ValueError(
            f"directions has shape {directions.shape}: expected (N, 3) world-frame unit vectors."
        )
    ranges = np.empty(directions.shape[0], dtype=np.float64)
    hits = np.empty(directions.shape[0], dtype=np.bool_)
    _cast_kernel(
        _as_float64(origin), directions, _as_float64(trees), float(max_range), ranges, hits
    )
    return ranges, hits


def scan(
    position: np.ndarray,
    rotation: np.ndarray,
    trees: np.ndarray,
    lidar: LidarConfig,
    body_directions: np.ndarray,
    rng: np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One lidar sweep from the vehicle's pose.

    Args:
        position: (3,) lidar origin (vehicle centre), world frame [m].
        rotation: (3, 3) world-from-body rotation matrix.
        trees: (M, 4) ``[x, y, radius, height]`` world frame [m].
        lidar: the sensor; ``max_range``, ``range_noise_std`` and ``dropout`` are used.
        body_directions: ``beam_directions(lidar)``, (num_rays, 3) float64 body frame;
            passed in so it is computed once per env, not once per step.
        rng: source of the sensor noise. Required when ``range_noise_std`` or ``dropout``
            is non-zero and never touched otherwise. Noise: every return's range gets
            N(0, range_noise_std^2) added and is clipped to [0, max_range] (it stays a
            return); then each return is lost with probability ``dropout`` (range becomes
            ``max_range``, hit 0). Draws are made for all rays, so the rng advances by the
            same amount whatever the scene.

    Returns:
        ``(points, hits)``: (num_rays, 3) float32 body-frame points ``range * direction``
        [m] (a no-return ray gives the point at ``max_range`` along its beam) and
        (num_rays,) float32 hit flags, 1.0 for a return, 0.0 for none.

    Raises:
        ValueError: ``body_directions`` does not match the lidar, or noise is enabled
            without an ``rng``.
    """
    if body_directions.shape != (lidar.num_rays, 3):
        raise ValueError(
            f"body_directions has shape {body_directions.shape}: expected "
            f"({lidar.num_rays}, 3) for this lidar; pass beam_directions(lidar)."
        )
    max_range = lidar.max_range
    n_rays = body_directions.shape[0]
    ranges = np.empty(n_rays, dtype=np.float64)
    points = np.empty((n_rays, 3), dtype=np.float32)
    hits = np.empty(n_rays, dtype=np.float32)
    scan_into(
        _as_float64(position),
        _as_float64(rotation),
        _as_float64(trees),
        # As a plain tuple, numba's fast form (uav_nav_gym.simulation's docstring).
        tuple(LidarGeometry(_as_float64(body_directions), max_range)),
        ranges,
        points,
        hits,
    )
    if lidar.range_noise_std == 0.0 and lidar.dropout == 0.0:
        return points, hits
    return apply_noise(ranges, hits, lidar, body_directions, rng)


def apply_noise(
    ranges: np.ndarray,
    hits: np.ndarray,
    lidar: LidarConfig,
    body_directions: np.ndarray,
    rng: np.random.Generator | None,
) -> tuple[np.ndarray, np.ndarray]:
    """The noisy ``(points, hits)`` of a noiseless scan (see :func:`scan` for the model).

    Args:
        ranges: (N,) float64 noiseless ranges [m] (``max_range`` for no return).
        hits: (N,) float32 noiseless hit flags.
        lidar: ``range_noise_std``, ``dropout`` and ``max_range`` are used.
        body_directions: (N, 3) beam directions, body frame.
        rng: the env's ``np_random``; N normals (if range noise is on), then N uniforms
            (if dropout is on) are drawn.
    """
    if rng is None:
        raise ValueError(
            f"lidar noise is enabled (range_noise_std={lidar.range_noise_std}, "
            f"dropout={lidar.dropout}) but rng is None: pass the env's np_random so the "
            f"noise is seeded, or set both to 0."
        )
    max_range = lidar.max_range
    returned = hits > 0.5
    if lidar.range_noise_std > 0.0:
        noise = rng.normal(0.0, lidar.range_noise_std, size=ranges.shape[0])
        ranges = np.where(returned, np.clip(ranges + noise, 0.0, max_range), ranges)
    if lidar.dropout > 0.0:
        lost = returned & (rng.random(ranges.shape[0]) < lidar.dropout)
        ranges = np.where(lost, max_range, ranges)
        hits = np.where(lost, np.float32(0.0), hits).astype(np.float32)
    points = (ranges[:, None] * body_directions).astype(np.float32)
    return points, hits


CLUTTER_BLOCK = 64
"""Scans whose spurious returns are drawn at once."""


class LidarFaults:
    """One episode's lidar faults (see :class:`~uav_nav_gym.config.SensorFaultConfig`);
    mutable (the stream of spurious returns), owned by one env. Built by :func:`draw_faults`.

    Attributes:
        dead: (N,) bool, beams that never return.
        sensed_range: the episode's true sensing range [m] (<= the nominal max range).
        clutter_probability: chance per beam per scan of a spurious return.
        clutter_range: (low, high) range of a spurious return [m].
        dead_sector: the episode's dead sector width [rad] (0: none).
        range_noise_std: the episode's extra range noise std [m], on top of the lidar's.
        dropout: the episode's extra dropout, on top of the lidar's.
        parameters: the fixed faults as :func:`faulty_scan_into` takes them
            (``kernel_parameters``: the same as a plain tuple).
    """

    def __init__(
        self,
        dead: np.ndarray,
        sensed_range: float,
        clutter_probability: float,
        clutter_range: tuple[float, float],
        dead_sector: float = 0.0,
        range_noise_std: float = 0.0,
        dropout: float = 0.0,
    ) -> None:
        self.dead = dead
        self.sensed_range = sensed_range
        self.clutter_probability = clutter_probability
        self.clutter_range = clutter_range
        self.dead_sector = dead_sector
        self.range_noise_std = range_noise_std
        self.dropout = dropout
        self.parameters = FaultParameters(
            sensed_range=float(sensed_range),
            dead=dead,
            clutter_low=float(clutter_range[0]),
            clutter_high=float(clutter_range[1]),
        )
        # The same as a plain tuple, for the per-step call (uav_nav_gym.simulation's
        # docstring: numba types it faster than the NamedTuple).
        self.kernel_parameters = tuple(self.parameters)
        self._counts = np.zeros(CLUTTER_BLOCK, dtype=np.int64)
        self._starts = np.zeros(CLUTTER_BLOCK + 1, dtype=np.int64)
        self._uniforms = np.empty(0)
        self._next = CLUTTER_BLOCK

    def clutter_draws(self, n_rays: int, rng: np.random.Generator) -> np.ndarray:
        """The ``2 k`` uniforms of the coming scan's ``k`` spurious returns (beam, range).

        With clutter on, at the first scan of every block of ``CLUTTER_BLOCK`` scans the
        block's counts ``k ~ Binomial(n_rays, p)`` are drawn from ``rng``, then all their
        uniforms, in one call each (per block rather than per scan keeps the env's
        throughput). Nothing is drawn otherwise.
        """
        if self.clutter_probability == 0:
            return self._uniforms
        if self._next == CLUTTER_BLOCK:
            self._counts = rng.binomial(n_rays, self.clutter_probability, CLUTTER_BLOCK)
            np.cumsum(2 * self._counts, out=self._starts[1:])
            self._uniforms = rng.random(int(self._starts[-1]))
            self._next = 0
        index = self._next
        self._next += 1
        return self._uniforms[self._starts[index] : self._starts[index + 1]]

    def apply(
        self,
        ranges: np.ndarray,
        hits: np.ndarray,
        points: np.ndarray,
        lidar: LidarConfig,
        body_directions: np.ndarray,
        rng: np.random.Generator,
    ) -> None:
        """Apply the faults to a noiseless scan at the nominal range, in place.

        Args:
            ranges: (N,) float64 [m], hits: (N,) float32, points: (N, 3) float32 body
                frame, as the scan wrote them (no return: ``max_range`` along the beam).
            lidar: the nominal sensor (``max_range`` places a lost return).
            body_directions: (N, 3) float64 beam directions.
            rng: the env's ``np_random``, for :meth:`clutter_draws`.
        """
        low, high = self.clutter_range
        _fault_kernel(
            ranges,
            hits,
            points,
            body_directions,
            self.dead,
            self.sensed_range,
            lidar.max_range,
            self.clutter_draws(ranges.shape[0], rng),
            low,
            high,
        )


def draw_faults(
    faults: SensorFaultConfig,
    lidar: LidarConfig,
    body_directions: np.ndarray,
    rng: np.random.Generator,
) -> LidarFaults:
    """The faults of one episode, drawn at reset: the range scale (only if its low <
    high), each severity given as a range (dead sector width, clutter probability, range
    noise, dropout; :func:`uav_nav_gym.randomization.draw_severity`), then the dead
    sector's centre azimuth (only if the dead sector can be wider than 0). Whether the
    episode has faults at all (``faults.probability``) is the caller's draw."""
    low, high = faults.max_range_scale
    scale = float(rng.uniform(low, high)) if low < high else low
    width, clutter, noise, dropout = (
        draw_severity(value, rng)
        for value in (
            faults.dead_sector, faults.clutter_probability, faults.range_noise_std,
            faults.dropout,
        )
    )  # fmt: skip
    dead = np.zeros(body_directions.shape[0], dtype=np.bool_)
    if severity_range(faults.dead_sector)[1] > 0:
        centre = float(rng.uniform(0.0, 2.0 * math.pi))
        azimuth = np.arctan2(body_directions[:, 1], body_directions[:, 0])
        # Angular distance to the centre, wrapped to [0, pi].
        offset = np.abs((azimuth - centre + math.pi) % (2.0 * math.pi) - math.pi)
        dead = offset <= width / 2
    return LidarFaults(
        dead=dead,
        sensed_range=scale * lidar.max_range,
        clutter_probability=clutter,
        clutter_range=faults.clutter_range,
        dead_sector=width,
        range_noise_std=noise,
        dropout=dropout,
    )


def episode_noise(lidar: LidarConfig, faults: LidarFaults | None) -> LidarConfig | None:
    """The sensor whose range noise and dropout an episode's scans get (:func:`apply_noise`):
    ``lidar`` itself, or, when the episode's faults add noise or dropout, ``lidar`` with
    the two combined (std ``hypot(lidar's, faults')``, dropout ``1 - (1 - lidar's)
    (1 - faults')``); None when the scans are noiseless (then nothing is drawn per scan).
    """
    if faults is not None and (faults.range_noise_std > 0 or faults.dropout > 0):
        lidar = replace(
            lidar,
            range_noise_std=math.hypot(lidar.range_noise_std, faults.range_noise_std),
            # 1 - (1 - a)(1 - b), written so that b = 0 gives a and a = 0 gives b exactly.
            dropout=lidar.dropout + faults.dropout - lidar.dropout * faults.dropout,
        )
    return lidar if lidar.range_noise_std > 0 or lidar.dropout > 0 else None


@numba.njit(cache=True)
def _fault_kernel(
    ranges: np.ndarray,
    hits: np.ndarray,
    points: np.ndarray,
    body_directions: np.ndarray,
    dead: np.ndarray,
    sensed_range: float,
    max_range: float,
    uniforms: np.ndarray,
    clutter_low: float,
    clutter_high: float,
) -> None:
    """The faults on a scan cast at the nominal range, in place: lost returns (beyond
    the sensing range, dead beams), then the spurious ones (:func:`add_clutter`)."""
    for i in range(ranges.shape[0]):
        if hits[i] > 0.5 and (dead[i] or ranges[i] > sensed_range):
            ranges[i] = max_range
            hits[i] = 0.0
            for c in range(3):
                points[i, c] = max_range * body_directions[i, c]
    add_clutter(
        ranges, hits, points, body_directions, dead, sensed_range, uniforms, clutter_low,
        clutter_high,
    )  # fmt: skip


@numba.njit(cache=True)
def add_clutter(
    ranges: np.ndarray,
    hits: np.ndarray,
    points: np.ndarray,
    body_directions: np.ndarray,
    dead: np.ndarray,
    sensed_range: float,
    uniforms: np.ndarray,
    clutter_low: float,
    clutter_high: float,
) -> None:
    """The ``k = len(uniforms) / 2`` spurious returns: beam ``floor(u_j N)`` sees range
    ``low + (high - low) u_{k+j}`` when it is alive, within the sensing range and nearer
    than the beam's reading."""
    n = ranges.shape[0]
    count = uniforms.shape[0] // 2
    for j in range(count):
        i = min(int(uniforms[j] * n), n - 1)
        r = clutter_low + (clutter_high - clutter_low) * uniforms[count + j]
        if not dead[i] and r <= sensed_range and r < ranges[i]:
            ranges[i] = r
            hits[i] = 1.0
            for c in range(3):
                points[i, c] = r * body_directions[i, c]
