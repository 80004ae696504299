"""The MPC's compiled look-ahead (planners/mpc/lookahead.py) and the map's column lookup,
against the numpy expressions they replaced and against brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners.mpc import lookahead
from planners.mpc.voxel_map import VoxelMap


def _numpy_projection(path: np.ndarray, cumulative: np.ndarray, point: np.ndarray) -> float:
    """The planner's projection as it was written in numpy."""
    starts, ends = path[:-1], path[1:]
    segments = ends - starts
    squared = np.maximum(np.einsum("ij,ij->i", segments, segments), 1e-12)
    fraction = np.clip(np.einsum("ij,ij->i", point - starts, segments) / squared, 0.0, 1.0)
    closest = starts + fraction[:, None] * segments
    best = int(np.argmin(np.linalg.norm(closest - point, axis=1)))
    return float(cumulative[best] + fraction[best] * math.sqrt(squared[best]))


def _random_path(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    count = int(rng.integers(2, 9))
    path = np.cumsum(rng.normal(size=(count, 3)) * rng.choice([0.01, 1.0, 5.0]), axis=0)
    if rng.random() < 0.2:  # a zero-length segment
        path[1] = path[0]
    lengths = np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1)
    return path, np.concatenate([[0.0], np.cumsum(lengths)])


@pytest.mark.parametrize("seed", range(4))
def test_projection_and_samples_match_numpy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(300):
        path, cumulative = _random_path(rng)
        point = path[rng.integers(len(path))] + rng.normal(size=3) * rng.choice([0.0, 0.1, 2.0])
        start = lookahead.arc_length_of_projection(path, cumulative, point)
        assert start == pytest.approx(_numpy_projection(path, cumulative, point), abs=1e-12)
        step = float(rng.choice([0.05, 0.1, 0.37]))
        end = min(start + float(rng.uniform(0.0, 6.0)), cumulative[-1])
        offsets, samples = lookahead.sample_polyline(path, cumulative, start, end, step)
        want = np.arange(0.0, max(end - start, 0.0), step)
        assert np.array_equal(offsets, want)
        expected = np.stack([np.interp(start + want, cumulative, path[:, i]) for i in range(2)], 1)
        np.testing.assert_allclose(samples, expected, rtol=0, atol=1e-12)


def test_projection_is_the_nearest_point_by_brute_force() -> None:
    """Against a dense sampling of the polyline: no sampled point is nearer than the one at
    the returned arc length (up to the sampling's own spacing)."""
    rng = np.random.default_rng(11)
    for _ in range(50):
        path, _ = _random_path(rng)
        lengths3 = np.linalg.norm(np.diff(path, axis=0), axis=1)
        cumulative3 = np.concatenate([[0.0], np.cumsum(lengths3)])
        point = rng.normal(size=3) * 3.0
        at = lookahead.arc_length_of_projection(path, cumulative3, point)
        dense = np.linspace(0.0, cumulative3[-1], 20_001)
        points = np.stack([np.interp(dense, cumulative3, path[:, i]) for i in range(3)], 1)
        nearest = np.min(np.linalg.norm(points - point, axis=1))
        here = np.array([np.interp(at, cumulative3, path[:, i]) for i in range(3)])
        spacing = cumulative3[-1] / 20_000
        assert np.linalg.norm(here - point) <= nearest + spacing + 1e-9


def test_ray_samples() -> None:
    offsets, samples = lookahead.sample_ray(
        np.array([1.0, 2.0, 3.0]), np.array([0.6, 0.8]), 1.0, 0.3
    )
    np.testing.assert_allclose(offsets, [0.0, 0.3, 0.6, 0.9])
    np.testing.assert_allclose(samples, [[1.0, 2.0], [1.18, 2.24], [1.36, 2.48], [1.54, 2.72]])
    assert lookahead.sample_ray(np.zeros(3), np.array([1.0, 0.0]), 0.0, 0.1)[0].shape == (0,)


def _brute_first_unsafe(offsets, blocked, seen, blocking, radius) -> float:
    if len(offsets) < 2:
        return math.inf
    inside = [n for n in range(len(blocked)) if not blocked[n]]
    start = max(inside[0] if inside else len(blocked), 1)
    for n in range(start, len(offsets)):
        if not seen[n] or (blocking and blocked[n]):
            return offsets[n] - (0.0 if blocking and blocked[n] else radius)
    return math.inf


def test_first_unsafe_and_blocked_runs_against_brute_force() -> None:
    rng = np.random.default_rng(3)
    for _ in range(2000):
        count = int(rng.integers(0, 12))
        offsets = np.arange(count) * 0.05
        blocked = rng.random(count) < 0.3
        seen = rng.random(count) < 0.8
        blocking = bool(rng.random() < 0.5)
        got = lookahead.first_unsafe(offsets, blocked, seen, blocking, 0.2)
        want = _brute_first_unsafe(offsets, blocked, seen, blocking, 0.2)
        assert got == want or (math.isinf(got) and math.isinf(want))
        free = np.flatnonzero(~blocked)
        between = len(free) > 0 and bool(blocked[free[0] : free[-1] + 1].any())
        assert lookahead.blocked_between_free(blocked) == between


def test_column_states_match_their_definition_from_the_stamps() -> None:
    """Seen: the column or one of its in-grid 8 neighbours holds a cell some scan (or a
    certain insert) updated; blocked: the column lies in ``blocked_columns``; outside the
    grid or not finite: blocked and unseen."""
    rng = np.random.default_rng(5)
    voxels = VoxelMap((-1.0, -2.0, 0.2), (3.0, 2.0, 2.0), resolution=0.1, inflation=0.3)
    for _ in range(6):
        origin = np.array([rng.uniform(-0.5, 2.5), rng.uniform(-1.5, 1.5), 1.0])
        ends = origin + rng.normal(size=(60, 3)) * [1.0, 1.0, 0.2]
        voxels.integrate_scan(origin, ends, rng.random(60) < 0.5)
    voxels.insert_points(np.array([[2.0, 1.0, 1.0]]))
    points = rng.uniform((-1.5, -2.5), (3.5, 2.5), size=(3000, 2))
    points[:5] = [[np.nan, 0.0], [0.0, np.inf], [-1.0, -2.0], [2.999, 1.999], [3.0, 0.0]]
    blocked, seen = voxels.column_states(points)
    stamped = (voxels._layers.stamp != 0).any(axis=2)
    nx, ny = stamped.shape
    for n, (x, y) in enumerate(points):
        if not (np.isfinite(x) and np.isfinite(y)):
            assert blocked[n] and not seen[n]
            continue
        i = math.floor((x - voxels.low[0]) / voxels.resolution)
        j = math.floor((y - voxels.low[1]) / voxels.resolution)
        if not (0 <= i < nx and 0 <= j < ny):
            assert blocked[n] and not seen[n]
            continue
        assert blocked[n] == voxels.blocked_columns[i, j]
        around = stamped[max(i - 1, 0) : i + 2, max(j - 1, 0) : j + 2]
        assert seen[n] == around.any()
    assert seen.any() and not seen.all() and blocked.any() and not blocked.all()
    np.testing.assert_array_equal(voxels.columns_blocked(points), blocked)
    np.testing.assert_array_equal(voxels.columns_seen(points), seen)
