"""The accelerated 3D scan and the broad phase of the collision check against the
unaccelerated exact answers (issue 25: UAVForest3D-v0's throughput).

:func:`uav_nav_gym.lidar3d.scan_ranges` culls shapes by their angular window, by the
balls of a capsule's pieces and by the terrain's band; :func:`uav_nav_gym.geometry3d.cast`
tests every beam against every shape within range and ranges the terrain by its full
traversal. On 24 random scenes (seeded forests of every clutter level and hand-built
scenes with random capsules, spheres and terrain) the two must agree within 1e-5 m on
every beam (they are in fact equal bit for bit) and flag the same beams as hits.
:func:`uav_nav_gym.simulation3d.path_clearance3d` leaves out the shapes that cannot be
nearest; against the clearance to the whole scene at the same samples, it must give the
same values and so the same collisions. :func:`uav_nav_gym.simulation3d.step3d` (the env's
one compiled call per step) must return what :func:`~uav_nav_gym.simulation3d.advance3d`
and then :func:`~uav_nav_gym.simulation3d.observe3d` return, bit for bit.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uav_nav_gym import dynamics, lidar3d
from uav_nav_gym.config import LIDAR_3D, Forest3DConfig
from uav_nav_gym.geometry3d import cast, clearance, make_scene, terrain_height
from uav_nav_gym.simulation3d import FAR, advance3d, observe3d, path_clearance3d, step3d
from uav_nav_gym.world3d import generate_forest3d

RANGE = LIDAR_3D.max_range
SPACING = 0.05  # the env's COLLISION_SAMPLE_SPACING [m]
RADIUS = 0.25  # a vehicle radius [m]


def _forest_scene(seed: int):
    """A seeded forest of a clutter level and density that vary with the seed."""
    config = dataclasses.replace(
        Forest3DConfig(), clutter=(0.0, 0.5, 1.0)[seed % 3], density=(0.08, 0.1, 0.12)[seed % 3]
    )
    forest = generate_forest3d(config, np.random.default_rng(seed), check_route=False)
    return forest.scene, (2.0, 28.0), (-4.0, 4.0)


def _random_scene(seed: int):
    """Random capsules (any tilt, some lying, some tiny), spheres and a rough terrain over
    a 12 m x 8 m patch."""
    rng = np.random.default_rng(1000 + seed)
    n_caps, n_spheres = rng.integers(20, 120), rng.integers(5, 60)
    a = np.c_[rng.uniform(0, 12, n_caps), rng.uniform(-4, 4, n_caps), rng.uniform(0, 4, n_caps)]
    b = a + rng.normal(0, 1.5, (n_caps, 3)) * rng.uniform(0, 1, (n_caps, 1))
    capsules = np.c_[a, b, rng.uniform(0.01, 0.4, n_caps)]
    spheres = np.c_[
        rng.uniform(0, 12, n_spheres),
        rng.uniform(-4, 4, n_spheres),
        rng.uniform(0, 5, n_spheres),
        rng.uniform(0.05, 1.0, n_spheres),
    ]
    heights = np.cumsum(np.cumsum(rng.normal(0, 0.02, (49, 33)), axis=0), axis=1)
    heights -= heights.min()
    scene = make_scene(capsules, spheres, heights, origin=(0.0, -4.0), cell=0.25)
    return scene, (0.5, 11.5), (-3.5, 3.5)


SCENES = [("forest", seed) for seed in range(12)] + [("random", seed) for seed in range(12)]


def _scene(kind: str, seed: int):
    return _forest_scene(seed) if kind == "forest" else _random_scene(seed)


def _poses(scene, xs, ys, rng, count):
    """Lidar poses 0.3-3 m above the terrain, rolled and pitched up to 0.5 rad."""
    for _ in range(count):
        x, y = rng.uniform(*xs), rng.uniform(*ys)
        z = terrain_height(x, y, scene) + rng.uniform(0.3, 3.0)
        euler = np.r_[rng.uniform(-0.5, 0.5, 2), rng.uniform(-np.pi, np.pi)]
        yield np.array([x, y, z]), dynamics.rotation_matrix(*euler)


@pytest.mark.parametrize(("kind", "seed"), SCENES)
def test_accelerated_scan_equals_the_unaccelerated_cast(kind, seed):
    scene, xs, ys = _scene(kind, seed)
    beams = lidar3d.beams(LIDAR_3D)
    rng = np.random.default_rng(seed)
    worst, hits = 0.0, 0
    for origin, rotation in _poses(scene, xs, ys, rng, 6):
        fast = lidar3d.scan_ranges(
            origin, rotation, beams.body_directions, beams.elevations, beams.bins, RANGE, scene
        )
        directions = lidar3d.world_directions(rotation, beams.body_directions)
        exact = cast(origin, directions, RANGE, scene)
        fast = np.minimum(fast, RANGE)
        worst = max(worst, float(np.abs(fast - exact).max()))
        assert np.array_equal(fast < RANGE, exact < RANGE)  # the same hit flags
        hits += int((exact < RANGE).sum())
    assert worst <= 1e-5
    assert worst == 0.0  # bit for bit: the same intersectors on the same directions
    assert hits > 500  # the scans meet the scene


def _brute_path_clearance(scene, path, spacing):
    """(end, least) clearance along the polyline as path_clearance3d samples it, each
    sample's clearance to the whole scene (no shape left out)."""
    values = [clearance(path[0], FAR, scene)]
    for k in range(len(path) - 1):
        segment = float(np.linalg.norm(path[k + 1] - path[k]))
        samples = max(1, int(np.ceil(segment / spacing)))
        for j in range(1, samples + 1):
            point = path[k] + (path[k + 1] - path[k]) * (j / samples)
            values.append(clearance(point, FAR, scene))
    return values[-1], min(values)


@pytest.mark.parametrize(("kind", "seed"), SCENES)
def test_collision_along_the_substeps_matches_the_whole_scene(kind, seed):
    scene, xs, ys = _scene(kind, seed)
    rng = np.random.default_rng(50 + seed)
    collisions = 0
    for _ in range(30):
        x, y = rng.uniform(*xs), rng.uniform(*ys)
        start = np.array([x, y, terrain_height(x, y, scene) + rng.uniform(0.1, 2.5)])
        # Ten substeps of a step at up to 3 m/s in a random direction, curving.
        velocity = rng.normal(0, 1.5, 3)
        path = start + np.cumsum(
            np.r_[[np.zeros(3)], (velocity + rng.normal(0, 0.5, (10, 3))) * 0.01], axis=0
        )
        end, least = path_clearance3d(scene, path, SPACING)
        brute_end, brute_least = _brute_path_clearance(scene, path, SPACING)
        if brute_least < FAR:
            assert least == brute_least
        if brute_end < FAR:
            assert end == brute_end
        assert (least < RADIUS) == (brute_least < RADIUS)  # the same collision
        collisions += brute_least < RADIUS
    assert collisions > 0 or kind == "forest"


def test_the_windows_angular_radius_bound_is_never_below_asin():
    # The window takes s / sqrt(1 - s^2) for asin(s) below s = 0.5 (then asin itself),
    # and sine + margin for sin(asin(s) + margin): both must bound from above.
    sine = np.r_[np.linspace(0.0, 0.5, 200_001), np.geomspace(1e-12, 0.5, 2_001)]
    assert (sine / np.sqrt(1.0 - sine * sine) >= np.arcsin(sine)).all()
    margin = 1e-6
    assert (sine + 2.0 * margin >= np.sin(np.arcsin(sine) + margin)).all()


@pytest.mark.parametrize("seed", range(3))
def test_step3d_is_advance3d_then_observe3d_bit_for_bit(seed):
    scene, xs, ys = _forest_scene(seed)
    beams = lidar3d.beams(LIDAR_3D)
    rng = np.random.default_rng(seed)
    n = beams.body_directions.shape[0]
    low, high = np.array([-1.0, -6.0, -1.0]), np.array([31.0, 6.0, 6.0])
    for origin, _ in _poses(scene, xs, ys, rng, 4):
        state = np.r_[origin, rng.normal(0, 1.0, 3), rng.uniform(-0.4, 0.4, 3)]
        commands = np.c_[rng.uniform(8.0, 12.0, 10), rng.uniform(-0.3, 0.3, (10, 3))]
        dynamic = (state, commands, rng.normal(0, 1, (10, 3)), 9.81, np.full(3, 0.3), 0.1, 0.01)
        # Faults on half of the poses: a shorter range, dead beams and spurious returns.
        if rng.uniform() < 0.5:
            faults = (RANGE, np.zeros(n, dtype=np.bool_), np.empty(0), 0.0, 0.0)
        else:
            faults = (0.8 * RANGE, rng.uniform(size=n) < 0.1, rng.uniform(size=40), 0.3, 3.0)
        lidar = (beams, low, high, 20.0, faults)
        advanced = advance3d(*dynamic, scene, SPACING)
        observed = observe3d(advanced[0], scene, *lidar)
        stepped = step3d(*dynamic[:3], dynamic[3:], scene, SPACING, lidar)
        assert len(stepped) == len(advanced) + len(observed)
        for got, expected in zip(stepped, (*advanced, *observed), strict=True):
            assert np.array_equal(np.asarray(got), np.asarray(expected))
