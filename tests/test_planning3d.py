"""The MPC's 3D planning mode (planners/mpc/planning3d.py) against independent answers:
brute-force voxel lookups, numpy's interpolation, a marched ray, a brute-force nearest
free cell, and a hand-built wall the vehicle must climb over."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners import make_policy
from planners.mpc.planning3d import (
    clear_along_velocity,
    floor_and_ceiling_blocked,
    nearest_free_cell,
    obstacle_ahead,
    sample_polyline3d,
    sample_ray3d,
)
from planners.mpc.policy import MpcPolicy
from planners.mpc.voxel_map import VoxelMap
from uav_nav_gym.env import UAVForestEnv


def _random_map(rng: np.random.Generator) -> VoxelMap:
    voxels = VoxelMap(np.zeros(3), np.array([3.0, 2.0, 1.5]), resolution=0.1, inflation=0.15)
    voxels.insert_points(rng.uniform([0, 0, 0], [3, 2, 1.5], size=(15, 3)))
    origin = np.array([1.5, 1.0, 0.75])
    ends = origin + rng.normal(size=(200, 3)) * 0.8
    voxels.integrate_scan(origin, ends, rng.random(200) < 0.3)
    return voxels


def test_voxel_states_agree_with_the_layers_read_cell_by_cell() -> None:
    rng = np.random.default_rng(0)
    voxels = _random_map(rng)
    points = rng.uniform([-0.2, -0.2, -0.2], [3.2, 2.2, 1.7], size=(500, 3))
    blocked, seen = voxels.voxel_states(points)
    inflated = voxels.inflated
    stamp = voxels._layers.stamp
    nx, ny, nz = voxels.shape
    for n, p in enumerate(points):
        i, j, k = (math.floor(v) for v in (p - voxels.low) / voxels.resolution)
        if not (0 <= i < nx and 0 <= j < ny and 0 <= k < nz):
            assert blocked[n] and not seen[n]
            continue
        assert blocked[n] == inflated[i, j, k]
        near = stamp[max(i - 1, 0) : i + 2, max(j - 1, 0) : j + 2, max(k - 1, 0) : k + 2]
        assert seen[n] == bool((near != 0).any())
    assert blocked.any() and (~blocked).any() and seen.any() and (~seen).any()
    only_blocked, nothing = voxels.voxel_states(points, seen=False)
    assert np.array_equal(only_blocked, blocked) and not nothing.any()
    with pytest.raises(ValueError, match=r"\(K, 3\)"):
        voxels.voxel_states(points[:, :2])


def test_sample_polyline3d_matches_numpy_interpolation() -> None:
    path = np.array([[0.0, 0.0, 1.0], [2.0, 1.0, 1.5], [3.0, -1.0, 2.5], [5.0, 0.0, 2.0]])
    cumulative = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    offsets, samples = sample_polyline3d(path, cumulative, 0.7, cumulative[-1], 0.05)
    assert np.allclose(offsets, np.arange(len(offsets)) * 0.05)
    assert offsets[-1] < cumulative[-1] - 0.7 <= offsets[-1] + 0.05 + 1e-12
    expected = np.stack([np.interp(0.7 + offsets, cumulative, path[:, a]) for a in range(3)], 1)
    assert np.allclose(samples, expected, atol=1e-12)
    empty, none = sample_polyline3d(path, cumulative, 2.0, 1.0, 0.05)
    assert empty.shape == (0,) and none.shape == (0, 3)


def test_sample_ray3d_walks_the_line() -> None:
    direction = np.array([1.0, 2.0, -2.0]) / 3.0
    offsets, samples = sample_ray3d(np.array([1.0, 1.0, 1.0]), direction, 1.0, 0.25)
    assert np.allclose(offsets, [0.0, 0.25, 0.5, 0.75])
    assert np.allclose(samples, 1.0 + offsets[:, None] * direction)


def test_clear_along_velocity_matches_a_marched_sphere() -> None:
    rng = np.random.default_rng(2)
    for _ in range(30):
        obstacles = rng.uniform(-3, 3, size=(40, 3))
        velocity = rng.normal(size=3)
        position = np.zeros(3)
        reach = 0.3
        if np.min(np.linalg.norm(obstacles, axis=1)) < reach:
            continue
        found = clear_along_velocity(position, velocity, obstacles, reach)
        heading = velocity / np.linalg.norm(velocity)
        steps = np.arange(0.0, 10.0, 1e-4)
        # The squared distance from each step's point to each obstacle, by expansion.
        along = obstacles @ heading
        square = (
            np.sum(obstacles**2, axis=1)[None, :] - 2 * steps[:, None] * along + steps[:, None] ** 2
        )
        touching = np.flatnonzero((square < reach**2).any(axis=1))
        marched = steps[touching[0]] if len(touching) else math.inf
        if math.isinf(marched):
            assert math.isinf(found)
        else:
            assert found == pytest.approx(marched, abs=2e-4)
    assert clear_along_velocity(np.zeros(3), np.array([0.05, 0, 0]), obstacles, 0.3) == math.inf


def test_obstacle_ahead_looks_into_the_half_space_of_the_velocity() -> None:
    obstacles = np.array([[-1.0, 0.0, 0.5]])
    assert not obstacle_ahead(np.zeros(3), np.array([1.0, 0, 0]), obstacles, 3.0)
    assert obstacle_ahead(np.zeros(3), np.array([-1.0, 0, 0]), obstacles, 3.0)
    assert not obstacle_ahead(np.zeros(3), np.array([-1.0, 0, 0]), obstacles, 1.0)
    assert not obstacle_ahead(np.zeros(3), np.array([1.0, 0, 0]), np.zeros((0, 3)), 3.0)


def test_nearest_free_cell_is_the_nearest_by_brute_force() -> None:
    rng = np.random.default_rng(5)
    blocked = rng.random((9, 8, 7)) < 0.6
    free = np.argwhere(~blocked)
    for cell in rng.integers(0, [9, 8, 7], size=(20, 3)):
        found = nearest_free_cell(blocked, cell)
        assert found is not None and not blocked[found]
        best = np.min(np.linalg.norm(free - cell, axis=1))
        assert np.linalg.norm(np.array(found) - cell) == pytest.approx(best)
    assert nearest_free_cell(np.ones((2, 2, 2), dtype=bool), (0, 0, 0)) is None


def test_an_unknown_planning_mode_is_refused() -> None:
    spec = UAVForestEnv().vehicle_spec
    with pytest.raises(ValueError, match="planning='2d' is invalid"):
        make_policy("mpc", spec, planning="2d")


class _Wall(MpcPolicy):
    """Maps a wall across the whole flight volume's width, from the floor up to 2.4 m,
    at x = 10 m (the oracle's hook: known points instead of the lidar's)."""

    def _map_points(self, obs, position):
        ys = np.arange(-8.0, 8.0, 0.05)
        zs = np.arange(0.0, 2.4, 0.05)
        grid = np.array(np.meshgrid([10.0], ys, zs, indexing="ij")).reshape(3, -1).T
        return grid


@pytest.mark.parametrize("planning", ["columns", "3d"])
def test_a_wall_below_the_ceiling_is_climbed_over_only_in_3d(planning: str) -> None:
    env = UAVForestEnv()
    obs, _ = env.reset(seed=1)
    policy = _Wall(env.vehicle_spec, planning=planning)
    policy.reset(1)
    policy.act(obs)
    if planning == "columns":
        assert policy._path is None  # every column is blocked: no way at one altitude
        return
    path = policy._path
    assert path is not None
    assert np.allclose(path[0], obs["position"]) and np.allclose(path[-1], obs["goal"])
    # It climbs over the wall's top (2.4 m, plus the inflation) where it crosses x = 10.
    crossing = np.interp(10.0, path[:, 0], path[:, 2])
    assert crossing > 2.4 + policy.spec.radius
    assert path[:, 2].max() <= env.vehicle_spec.flight_volume_high[2]


def test_the_layers_along_the_floor_and_the_ceiling_are_blocked() -> None:
    spec = UAVForestEnv().vehicle_spec  # flight volume z from 0 to 5 m
    voxels = VoxelMap([0.0, 0.0, 0.2], [2.0, 2.0, 5.0], resolution=0.1, inflation=0.2)
    voxels.insert_points(np.array([[1.0, 1.0, 2.5]]))
    grid = floor_and_ceiling_blocked(voxels, spec, 0.4, ground_margin=0.2)
    centres = 0.2 + (np.arange(voxels.shape[2]) + 0.5) * 0.1
    near = (centres < 0.6) | (centres > 4.6)
    assert near.sum() == 8  # 0.25, 0.35, 0.45, 0.55 and 4.65, 4.75, 4.85, 4.95
    assert grid[:, :, near].all()
    assert np.array_equal(grid[:, :, ~near], voxels.inflated[:, :, ~near])
    assert grid[:, :, ~near].any() and not grid[:, :, ~near].all()
