"""Cost per scan of the MPC's map update: the log-odds scan against the additive insert.

A 1,440-beam scan (16 x 90 beams, +-15 deg, 3 m) every 0.1 m along a 1.5 m-high flight
through a synthetic forest of vertical trunks (0.3 trees/m^2, a clear corridor along
y = 0), into a map of the default flight volume at the MPC's settings (0.1 m cells,
0.4 m inflation, the band 0.9 - 2.1 m):

- ``integrate_scan``: the log-odds update of :mod:`planners.mpc.voxel_map` (hits raise,
  every beam carves by 3D DDA, no-return beams to 2 m), with the derived inflated layer
  and JPS columns;
- ``insert_points``: the additive map (returns only, never cleared), which the MPC used
  before the log-odds map and still uses with ``probabilistic_map=False``.

The log-odds update is also run through the kernel it replaced (commit 0d3cf0a: the same
DDA indexing each layer in 3D; ``_reference_voxel_map.py``), on a map of its own, the
updates taking turns scan by scan; the last line gives the per-scan ratio and checks that
every layer came out bit-identical.

Figures (2 cores, one other job running): integrate_scan 0.34 ms median, the 0d3cf0a
kernel 0.53 ms, per-scan ratio 0.63 (quartiles 0.61-0.66); insert_points 0.04 ms. (With
the hits updated through a call each, 6642db5: 0.66-0.68; before the walk was written out
in the scan's loop, 09a2ce9: 0.89-0.95.) What the update costs the MPC's whole decision,
against release 0.2 and the previous commit: ``bench_safe_speed.py --against PATH``
(docs/benchmarks.md).

Run: .venv/bin/python benchmarks/bench_voxel_map.py [--scans 300]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

try:
    from planners.mpc.voxel_map import VoxelMap
except ModuleNotFoundError:  # run from a checkout without an installed package
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from planners.mpc.voxel_map import VoxelMap
from _reference_voxel_map import integrate as reference_integrate

RESOLUTION = 0.1  # [m], the MPC's
INFLATION = 0.4  # vehicle radius 0.25 m + the MPC's 0.15 m margin
VOLUME = ((-4.0, -8.0, 0.9), (33.0, 8.0, 2.1))  # default flight volume, the MPC's band
ALTITUDE = 1.5  # [m]
MAX_RANGE = 3.0  # [m]


def _beams(channels: int = 16, bins: int = 90, fov: float = np.radians(15.0)) -> np.ndarray:
    elevation = np.repeat(np.linspace(-fov, fov, channels), bins)
    azimuth = np.tile(2 * np.pi * np.arange(bins) / bins, channels)
    horizontal = np.cos(elevation)
    return np.column_stack(
        [horizontal * np.cos(azimuth), horizontal * np.sin(azimuth), np.sin(elevation)]
    )


def _trunks(rng: np.random.Generator, density: float = 0.3) -> np.ndarray:
    n = int(density * 30 * 16)
    trunks = np.column_stack(
        [rng.uniform(0, 30, n), rng.uniform(-8, 8, n), rng.uniform(0.15, 0.4, n)]
    )
    return trunks[np.abs(trunks[:, 1]) > trunks[:, 2] + 0.4]


def _scan(origin: np.ndarray, beams: np.ndarray, trunks: np.ndarray):
    """(N, 3) world end points (returns, or the max-range point) and (N,) hit flags."""
    t = np.full(len(beams), np.inf)
    dxy = beams[:, :2]
    for cx, cy, r in trunks[np.hypot(*(trunks[:, :2] - origin[:2]).T) < MAX_RANGE + 0.4]:
        oc = origin[:2] - (cx, cy)
        a = (dxy**2).sum(axis=1)
        b = 2 * dxy @ oc
        c = oc @ oc - r * r
        disc = b * b - 4 * a * c
        hit = disc >= 0
        root = (-b[hit] - np.sqrt(disc[hit])) / (2 * a[hit])
        root[root < 0] = np.inf
        t[hit] = np.minimum(t[hit], root)
    hits = t <= MAX_RANGE
    ranges = np.where(hits, t, MAX_RANGE)
    return origin + beams * ranges[:, None], hits


def _ms(samples: list[float]) -> tuple[float, float]:
    values = np.asarray(samples) * 1e3
    return float(np.median(values)), float(np.percentile(values, 99))


def _reference_update(vmap: VoxelMap, origin, ends, hits) -> None:
    """The kernel of 0d3cf0a (3D-index walk) on ``vmap``'s layers, called as
    ``integrate_scan`` calls its own."""
    flags = np.asarray(hits, dtype=np.bool_)
    reference_integrate(
        np.asarray(origin, dtype=np.float64),
        np.ascontiguousarray(ends, dtype=np.float64),
        flags,
        np.ones(flags.shape[0], dtype=np.bool_),
        vmap._layers,
        vmap._geometry,
        vmap._model,
    )


UPDATES = (
    ("integrate_scan (log-odds, DDA)", lambda m, p, e, h: m.integrate_scan(p, e, h)),
    ("  the same, kernel of 0d3cf0a", _reference_update),
    ("insert_points (additive)", lambda m, p, e, h: m.insert_points(e[h])),
)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=int, default=300)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    trunks, beams = _trunks(rng), _beams()
    flight = [np.array([x, 0.0, ALTITUDE]) for x in -3.0 + 0.1 * np.arange(args.scans)]
    scans = [_scan(p, beams, trunks) for p in flight]
    maps = [VoxelMap(*VOLUME, resolution=RESOLUTION, inflation=INFLATION) for _ in UPDATES]
    for vmap, (_, update) in zip(maps, UPDATES, strict=True):
        update(vmap, flight[0], *scans[0])  # warm-up: loads the numba cache
        vmap.clear()
    # The updates take turns scan by scan, each on its own map, so all see the same load.
    samples: list[list[float]] = [[] for _ in UPDATES]
    for position, (ends, hits) in zip(flight, scans, strict=True):
        for vmap, (_, update), times in zip(maps, UPDATES, samples, strict=True):
            started = time.perf_counter()
            update(vmap, position, ends, hits)
            times.append(time.perf_counter() - started)
    returns = np.mean([h.sum() for _, h in scans])
    print(
        f"map {maps[0].shape} at {RESOLUTION} m, {args.scans} scans of {len(beams)} beams "
        f"({returns:.0f} returns/scan); the updates interleaved scan by scan"
    )
    print(f"{'update':34} {'median ms':>10} {'p99 ms':>8} {'occupied':>9}")
    for (name, _), vmap, times in zip(UPDATES, maps, samples, strict=True):
        median, p99 = _ms(times)
        print(f"{name:34} {median:10.3f} {p99:8.3f} {vmap.n_observed:9d}")
    ratio = np.asarray(samples[0]) / np.asarray(samples[1])
    print(
        f"integrate_scan / kernel of 0d3cf0a, per scan: median {np.median(ratio):.2f} "
        f"[{np.percentile(ratio, 25):.2f}, {np.percentile(ratio, 75):.2f}] (quartiles); "
        f"layers identical: {_same_layers(maps[0], maps[1])}"
    )


def _same_layers(a: VoxelMap, b: VoxelMap) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(a._layers, b._layers, strict=True))


if __name__ == "__main__":
    main()
