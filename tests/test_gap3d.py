"""The 3D narrowest gap (evaluation/measurement/gap3d.py) against independent answers:
hand-built scenes with a closed-form gap, the exact 2D narrowest gap on trunk-only
forests, and a brute-force search over chords checked with the exact clearance."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from evaluation.measurement.gap3d import FACING_ANGLE, narrowest_gap3d
from evaluation.measurement.optimal_path import optimal_path
from evaluation.measurement.optimal_path3d import optimal_path3d
from uav_nav_gym.config import Forest3DConfig
from uav_nav_gym.geometry3d import cast, clearance, make_scene
from uav_nav_gym.world3d import generate_forest3d

BOUNDS = np.array([[-2.0, -6.0, 0.0], [18.0, 6.0, 5.0]])
FLAT = np.zeros((21, 13))
PATH = np.array([[0.0, 0.0, 1.5], [16.0, 0.0, 1.5]])


def _scene(capsules=None, spheres=None):
    return make_scene(capsules, spheres, FLAT, origin=(-2.0, -6.0), cell=1.0)


def _gap(scene, path=PATH):
    return narrowest_gap3d(scene, path, BOUNDS, path[-1], 0.5)


@pytest.mark.parametrize("heading", [0.0, 0.3, 1.0])
def test_two_trunks_standing_on_the_ground_at_any_crossing_angle(heading) -> None:
    # Axes 1.3 m apart, radius 0.2: the gap is 0.9 m wherever and however the path
    # crosses it; the trunks' corners with the ground are not gaps.
    trunks = np.array([[8, 0.65, -0.5, 8, 0.65, 7, 0.2], [8, -0.65, -0.5, 8, -0.65, 7, 0.2]])
    d = np.array([math.cos(heading), math.sin(heading), 0.0])
    path = np.array([[8.0, 0.1, 1.2] - 7 * d, [8.0, 0.1, 1.2] + 7 * d])
    found = _gap(_scene(trunks), path)
    assert found.width == pytest.approx(0.9, abs=1e-6)
    assert np.allclose(np.sort(found.ends[:, 1]), [-0.45, 0.45], atol=1e-3)


def test_two_parallel_leaning_capsules_measure_across_their_axes() -> None:
    # Both lean 20 degrees towards +y: the axes are 1.2 m apart across them, so the gap is
    # 1.2 - 2 * 0.15 = 0.9 m, shorter than the horizontal chord 0.9 / cos(20 deg).
    lean = math.radians(20.0)
    along = np.array([0.0, math.sin(lean), math.cos(lean)])
    across = np.array([0.0, math.cos(lean), -math.sin(lean)])
    capsules = []
    for side in (-0.6, 0.6):
        base = np.array([8.0, 0.0, 1.5]) + side * across
        capsules.append([*(base - 3 * along), *(base + 3 * along), 0.15])
    found = _gap(_scene(np.array(capsules)))
    assert found.width == pytest.approx(0.9, abs=1e-6)


def test_the_gap_under_a_log() -> None:
    # A log across the whole volume, axis 2.0 m up, radius 0.25: the path under it flies
    # through 1.75 m between the ground and its underside.
    found = _gap(_scene(np.array([[8, -8, 2.0, 8, 8, 2.0, 0.25]])))
    assert found.width == pytest.approx(1.75, abs=1e-6)
    assert np.allclose(np.sort(found.ends[:, 2]), [0.0, 1.75], atol=1e-6)


def test_a_sphere_above_the_path() -> None:
    found = _gap(_scene(spheres=np.array([[8.0, 0.0, 3.0, 0.8]])))
    assert found.width == pytest.approx(2.2, abs=1e-6)  # its underside above the ground
    assert found.at[0] == pytest.approx(8.0, abs=1e-3)


def test_a_corner_is_not_a_gap() -> None:
    # One trunk beside the path: the chords from the ground across x to the trunk (2.3 m at
    # the shortest) cross the corner where the two meet; the narrowest gap is the
    # ceiling's height above the ground (the walls are 5.3 m from the trunk).
    found = _gap(_scene(np.array([[8, 0.5, -0.5, 8, 0.5, 7, 0.2]])))
    assert found.width == pytest.approx(5.0, abs=1e-9)


def test_no_path_no_gap() -> None:
    assert math.isnan(narrowest_gap3d(_scene(), np.zeros((0, 3)), BOUNDS, PATH[-1], 0.5).width)


def _facing(scene, end, direction) -> bool:
    """Whether the ray along ``direction`` ending at ``end`` meets the surface within the
    facing angle, the normal from the exact clearance's gradient (or a wall's plane)."""
    for axis, value, normal in ((1, BOUNDS[0, 1], (0, 1, 0)), (1, BOUNDS[1, 1], (0, -1, 0)),
                                (2, BOUNDS[1, 2], (0, 0, -1))):  # fmt: skip
        if abs(end[axis] - value) < 1e-9:
            return -np.dot(normal, direction) >= math.cos(FACING_ANGLE) - 1e-9
    p = end - 1e-4 * direction
    step = 1e-6
    grad = np.array([
        clearance(p + step * e, 1.0, scene) - clearance(p - step * e, 1.0, scene) for e in np.eye(3)
    ]) / (2 * step)  # fmt: skip
    return -np.dot(grad / np.linalg.norm(grad), direction) >= math.cos(FACING_ANGLE) - 1e-6


def _walls(origin, directions):
    """(B,) distance along each ray to the lateral sides and the ceiling [m]."""
    out = np.full(len(directions), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis, value in ((1, BOUNDS[0, 1]), (1, BOUNDS[1, 1]), (2, BOUNDS[1, 2])):
            t = (value - origin[axis]) / directions[:, axis]
            out = np.where(t > 0, np.minimum(out, t), out)
    return out


def test_it_finds_the_shortest_chord_a_brute_force_search_finds_on_random_scenes() -> None:
    rng = np.random.default_rng(3)
    directions = rng.normal(size=(6000, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    checked = 0
    for _ in range(6):
        capsules = [[*rng.uniform([4, -2, 0], [12, 2, 3]), *rng.uniform([4, -2, 0], [12, 2, 3]),
                     rng.uniform(0.1, 0.3)] for _ in range(4)]  # fmt: skip
        spheres = [[*rng.uniform([4, -2, 2], [12, 2, 4]), rng.uniform(0.3, 0.8)] for _ in range(3)]
        heights = rng.uniform(0.0, 0.6, size=FLAT.shape)
        scene = make_scene(np.array(capsules), np.array(spheres), heights, (-2.0, -6.0), 1.0)
        path = np.array([[0.0, 0.0, 1.2], [6.0, rng.uniform(-3, 3), 1.6], [16.0, 0.0, 1.2]])
        samples = np.concatenate([np.linspace(a, b, 300) for a, b in itertools.pairwise(path)])
        if min(clearance(p, 1.0, scene) for p in samples) < 0.05:
            continue  # keep the path outside the shapes
        checked += 1
        found = _gap(scene, path)
        # The chord it reports is a real one: on two surfaces, free, through the path.
        a, b = found.ends
        assert abs(np.linalg.norm(a - b) - found.width) < 1e-9
        for t in np.linspace(0.001, 0.999, 400):
            assert clearance(a + t * (b - a), 1.0, scene) > -1e-9
        # Brute force: every direction of a dense random set at path points 5 cm apart;
        # the shortest facing chord it meets is no shorter than the one reported.
        brute = math.inf
        for k in range(len(path) - 1):
            for f in np.arange(0.0, 1.0, 0.05 / np.linalg.norm(path[k + 1] - path[k])):
                x = path[k] + f * (path[k + 1] - path[k])
                plus = np.minimum(cast(x, directions, 20.0, scene), _walls(x, directions))
                minus = np.minimum(cast(x, -directions, 20.0, scene), _walls(x, -directions))
                for i in np.argsort(plus + minus):
                    w = plus[i] + minus[i]
                    if w >= brute:
                        break
                    u = directions[i]
                    if _facing(scene, x + plus[i] * u, u) and _facing(scene, x - minus[i] * u, -u):
                        brute = w
                        break
        assert found.width <= brute + 1e-9
        assert found.width >= brute - 0.05  # the brute force's grid is 5 cm and ~2 degrees
    assert checked >= 2


def _trunks_only(seed: int):
    config = dataclasses.replace(
        Forest3DConfig(),
        clutter=0.0,
        max_lean=0.0,
        terrain_amplitude_range=(0.0, 0.0),
        trunk_height_range=(6.0, 8.0),
    )
    return config, generate_forest3d(config, np.random.default_rng(seed))


@pytest.mark.parametrize("seed", [5, 6])
def test_on_trunk_only_forests_it_is_the_exact_2d_narrowest_gap(seed) -> None:
    # benchmarks/bench_optimal_path3d.py --seeds 1000-1019 compares 20 more.
    config, forest = _trunks_only(seed)
    r = config.vehicle_radius + config.route_margin
    t = forest.trunks
    exact = optimal_path(
        np.c_[t[:, 0], t[:, 1], t[:, 6], t[:, 5]], forest.start, forest.goal, goal_radius=0.5,
        vehicle_radius=r, y_bounds=(forest.bounds[0, 1], forest.bounds[1, 1]),
    ).narrowest_gap  # fmt: skip
    found = optimal_path3d(
        forest.scene, forest.start, forest.goal, forest.bounds, goal_radius=0.5, inflated_radius=r
    ).narrowest_gap
    assert exact < forest.bounds[1, 2]  # a trunk gap, not the ceiling's height
    assert found == pytest.approx(exact, abs=1e-4)
