"""The privileged 3D oracle: its map against a brute-force point-in-shape check, and a
flight to the goal on a hand-built 3D scene."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import uav_nav_gym  # noqa: F401  (registers the envs)
from evaluation.measurement.oracle3d import OraclePilot3D, first_returns
from evaluation.measurement.shape_voxels import touched_voxels, voxel_centres
from uav_nav_gym.config import preset
from uav_nav_gym.geometry3d import clearance, make_scene

# Lattice intervals per voxel edge of the brute force ((S + 1)^3 points, corners included).
SAMPLES = 10


def _terrain_height(x, y, heights, origin, cell):
    """The heightfield's triangle plane under (x, y), written out independently."""
    u, v = (x - origin[0]) / cell, (y - origin[1]) / cell
    nx, ny = heights.shape[0] - 1, heights.shape[1] - 1
    inside = (u >= 0) & (v >= 0) & (u <= nx) & (v <= ny)
    i = np.clip(np.floor(u).astype(int), 0, nx - 1)
    j = np.clip(np.floor(v).astype(int), 0, ny - 1)
    fu, fv = u - i, v - j
    h00, h10 = heights[i, j], heights[i + 1, j]
    h01, h11 = heights[i, j + 1], heights[i + 1, j + 1]
    lower = h00 + fu * (h10 - h00) + fv * (h11 - h10)
    upper = h00 + fv * (h01 - h00) + fu * (h11 - h01)
    return np.where(inside, np.where(fu >= fv, lower, upper), -np.inf)


def _signed_distance(points, capsules, spheres):
    """(K,) least distance [m] from each point to a shape's surface (negative inside)."""
    best = np.full(len(points), np.inf)
    for x0, y0, z0, x1, y1, z1, r in capsules:
        a, b = np.array([x0, y0, z0]), np.array([x1, y1, z1])
        t = np.clip((points - a) @ (b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - a - t[:, None] * (b - a), axis=1) - r)
    for x, y, z, r in spheres:
        best = np.minimum(best, np.linalg.norm(points - [x, y, z], axis=1) - r)
    return best


def _brute_force(capsules, spheres, heights, origin, cell, low, shape, h, samples, where=None):
    """(touched, unsure): voxels on a shape's surface (a lattice point inside that shape or
    under the terrain, and one outside it or above), and voxels the lattice cannot decide
    (a point within its covering radius of a surface it did not find crossed); only the
    voxels of ``where``, if given."""
    offsets = np.stack(
        np.meshgrid(*[np.linspace(0.0, h, samples + 1)] * 3, indexing="ij"), -1
    ).reshape(-1, 3)
    cover = math.sqrt(3.0) * h / samples / 2
    touched = np.zeros(shape, dtype=bool)
    unsure = np.zeros(shape, dtype=bool)
    for index in np.ndindex(*shape) if where is None else map(tuple, np.argwhere(where)):
        points = low + np.array(index) * h + offsets
        ground = points[:, 2] - _terrain_height(points[:, 0], points[:, 1], heights, origin, cell)
        signed = [ground]  # one signed distance per shape: <= 0 inside (ground: below)
        signed += [_signed_distance(points, [c], np.zeros((0, 4))) for c in capsules]
        signed += [_signed_distance(points, np.zeros((0, 7)), [s]) for s in spheres]
        crossed = [bool((d <= 0).any() and (d > 0).any()) for d in signed]
        near = [bool((np.abs(d) <= cover).any()) for d in signed]
        touched[index] = any(crossed)
        unsure[index] = not touched[index] and any(near)
    return touched, unsure


def test_touched_voxels_match_a_brute_force_point_in_shape_check():
    # Every shape's surface, from the lattice of points in each voxel: a voxel with points
    # inside a shape and outside it is on its surface.
    capsules = np.array(
        [
            [0.53, 0.41, -0.2, 0.77, 0.62, 1.9, 0.17],  # a leaning trunk
            [0.12, 1.33, 0.93, 1.41, 1.04, 1.21, 0.052],  # a thin branch
        ]
    )
    spheres = np.array([[1.07, 0.32, 1.43, 0.33]])
    heights = np.array([[0.0, 0.12, 0.05], [0.21, 0.33, 0.08], [0.04, 0.27, 0.31]])
    origin, cell = (-0.13, -0.21), 0.83
    scene = make_scene(capsules, spheres, heights, origin, cell)
    low, h, shape = np.array([-0.05, -0.05, 0.02]), 0.1, (17, 17, 21)
    args = (capsules, spheres, heights, origin, cell, low, shape, h)
    expected, unsure = _brute_force(*args, SAMPLES)
    # The voxels a shape only grazes (within the lattice's covering radius) again, on a
    # lattice four times finer.
    finer, still_unsure = _brute_force(*args, 4 * SAMPLES, where=unsure)
    expected |= finer
    decided = ~still_unsure
    got = touched_voxels(scene, low, shape, h)
    assert expected.sum() > 200 and (~expected & decided).sum() > 2000  # not a trivial scene
    np.testing.assert_array_equal(got[decided], expected[decided])
    assert still_unsure.sum() <= 0.05 * expected.sum()


def test_touched_voxels_rejects_bad_grids():
    scene = make_scene()
    with pytest.raises(ValueError, match="resolution"):
        touched_voxels(scene, np.zeros(3), (2, 2, 2), 0.0)
    with pytest.raises(ValueError, match="shape"):
        touched_voxels(scene, np.zeros(3), (2, 0, 2), 0.1)


def _hand_built_env():
    config = preset("forest3d")
    env = gym.make("UAVForest3D-v0", config=config, max_episode_steps=600)
    # A wall of three trunks across the course with a low branch in the gap, and a bush.
    capsules = np.array(
        [
            [6.0, -1.2, 0.0, 6.0, -1.2, 6.0, 0.3],
            [6.0, 0.0, 0.0, 6.0, 0.0, 6.0, 0.3],
            [6.0, 1.2, 0.0, 6.2, 1.2, 6.0, 0.3],
            [6.0, -1.2, 1.5, 6.0, 1.2, 1.5, 0.08],
        ]
    )
    spheres = np.array([[3.0, 0.3, 0.4, 0.5]])
    heights = np.zeros((41, 17))
    heights[20:, :] = 0.3  # a step in the ground (two planes joined by a slope)
    scene = make_scene(capsules, spheres, heights, origin=(-2.0, -6.0), cell=1.0)
    options = {
        "scene": scene,
        "start": np.array([0.0, 0.2, 1.5]),
        "goal": np.array([12.0, 0.0, 1.8]),
    }
    return env, scene, options


def test_oracle3d_maps_the_touched_voxels_and_reaches_the_goal():
    env, scene, options = _hand_built_env()
    policy = OraclePilot3D(env.unwrapped.vehicle_spec)
    obs, info = env.reset(seed=0, options=options)
    policy.reset(0)
    forest = env.unwrapped.forest3d
    policy.set_forest3d(forest.scene, forest.start, forest.goal)
    obs, _, terminated, truncated, info = env.step(policy.act(obs))
    grid = policy._map
    expected = touched_voxels(scene, grid.low, grid.shape, grid.resolution)
    np.testing.assert_array_equal(np.asarray(grid.observed), expected)
    centres = voxel_centres(expected, grid.low, grid.resolution)
    seen = 0
    for step in range(599):
        if terminated or truncated:
            break
        position = np.asarray(obs["position"], dtype=np.float64)
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        if step % 50 == 0:
            # The map stays the whole truth; the cost reads the true voxels near the
            # vehicle that an ideal lidar there fills (checked by brute force below).
            np.testing.assert_array_equal(np.asarray(grid.observed), expected)
            near = centres[np.linalg.norm(centres - position, axis=1) <= 2.5]
            wanted = first_returns(scene, position, near, expected, grid.low, grid.resolution)
            got = policy.diagnostics["occupied"]
            seen += len(got)
            assert sorted(map(tuple, got)) == sorted(map(tuple, wanted))
    assert seen > 0
    assert info["is_success"], info


def test_first_returns_are_the_voxels_of_each_beams_first_surface_point():
    # Brute force: march each beam on the exact clearance in 1 mm steps to its first point
    # inside a shape (or under the terrain) and take that point's voxel.
    rng = np.random.default_rng(11)
    capsules = np.array(
        [[1.0, -1.0, 0.0, 1.2, 1.0, 2.5, 0.3], [-1.0, 0.5, 0.5, 0.5, 1.5, 1.8, 0.1]]
    )
    spheres = np.array([[0.2, -1.2, 1.6, 0.6]])
    heights = rng.uniform(0.0, 0.4, size=(6, 6))
    scene = make_scene(capsules, spheres, heights, origin=(-2.5, -2.5), cell=1.0)
    low, h, shape = np.array([-2.5, -2.5, 0.0]), 0.1, (50, 50, 30)
    occupied = touched_voxels(scene, low, shape, h)
    centres = voxel_centres(occupied, low, h)
    eye = np.array([-0.8, -0.3, 1.3])
    near = centres[np.linalg.norm(centres - eye, axis=1) <= 2.5]
    beams = near[rng.choice(len(near), 400, replace=False)]
    got = {tuple(np.round(p, 6)) for p in first_returns(scene, eye, beams, occupied, low, h)}
    expected, graze = set(), 0
    for centre in beams:
        reach = np.linalg.norm(centre - eye) + math.sqrt(3.0) * h / 2
        u = (centre - eye) / np.linalg.norm(centre - eye)
        steps = np.arange(0.0, reach, 1e-3)
        inside = [clearance(eye + t * u, 1.0, scene) <= 0 for t in steps]
        if not any(inside):
            continue  # the beam meets no surface before the voxel's far side
        t = steps[inside.index(True)]  # the surface lies in [t - 1 mm, t]
        cell = np.floor((eye + t * u - low) / h).astype(int)
        before = np.floor((eye + (t - 1e-3) * u - low) / h).astype(int)
        if (cell != before).any() or not occupied[tuple(cell)] or abs(reach - t) < 2e-3:
            graze += 1  # a voxel face within the bracket, or a hit at the beam's end
            continue
        expected.add(tuple(np.round(low + (cell + 0.5) * h, 6)))
    assert len(expected) > 100 and graze < 20
    assert expected <= got
    assert len(got - expected) <= graze
