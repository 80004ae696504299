"""d* in 3D (evaluation/measurement/optimal_path3d.py) against independent answers: dense
brute-force clearance along segments, the closed-form geodesic around a sphere, the
straight line, and the exact 2D tangent-graph d* on trunk-only forests."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from evaluation.measurement.optimal_path import optimal_path, traversability
from evaluation.measurement.optimal_path3d import optimal_path3d, segment_clear, traversability3d
from uav_nav_gym.config import Forest3DConfig
from uav_nav_gym.geometry3d import clearance, make_scene
from uav_nav_gym.world3d import generate_forest3d

BOUNDS = np.array([[-2.0, -3.0, 0.0], [8.0, 3.0, 4.0]])


def _random_scene(rng: np.random.Generator):
    capsules = []
    for _ in range(6):
        p0 = rng.uniform([0, -2.5, 0], [6, 2.5, 3])
        p1 = p0 + rng.normal(size=3) * 1.2
        capsules.append([*p0, *p1, rng.uniform(0.05, 0.4)])
    spheres = [
        [*rng.uniform([0, -2.5, 0.5], [6, 2.5, 3.5]), rng.uniform(0.1, 0.6)] for _ in range(5)
    ]
    heights = rng.uniform(0.0, 0.8, size=(11, 7))
    return make_scene(np.array(capsules), np.array(spheres), heights, origin=(-2.0, -3.0), cell=1.0)


def _brute_least(scene, a, b, step=1e-3) -> float:
    n = max(int(np.linalg.norm(b - a) / step), 1)
    return min(clearance(a + (b - a) * (t / n), 10.0, scene) for t in range(n + 1))


def test_segment_clear_agrees_with_dense_brute_force_sampling() -> None:
    rng = np.random.default_rng(7)
    checked = {True: 0, False: 0}
    for _ in range(12):
        scene = _random_scene(rng)
        for _ in range(15):
            a = rng.uniform([-1, -2.5, 0.5], [7, 2.5, 3.5])
            b = a + rng.normal(size=3) * 1.5
            radius = 0.2
            clear, _ = segment_clear(scene, a, b, radius)
            least = _brute_least(scene, a, b)
            # Dense samples 1 mm apart miss at most 0.5 mm of depth (1-Lipschitz).
            if least < radius - 1e-3:
                assert not clear, (a, b, least)
                checked[False] += 1
            elif least > radius + 1e-3:
                assert clear, (a, b, least)
                checked[True] += 1
    assert checked[True] > 20 and checked[False] > 20, checked


def test_an_empty_volume_gives_the_straight_line() -> None:
    scene = make_scene()
    start, goal = np.array([0.0, -1.0, 1.0]), np.array([6.0, 1.5, 2.5])
    result = optimal_path3d(scene, start, goal, BOUNDS, goal_radius=0.5, inflated_radius=0.3)
    straight = np.linalg.norm(goal - start) - 0.5
    assert result.d_star == pytest.approx(straight, abs=1e-9)
    assert result.tortuosity == pytest.approx(1.0, abs=1e-12)
    assert len(result.waypoints) == 2


def _geodesic_around_sphere(a, b, centre, rho) -> float:
    """Shortest path from a to b outside the ball (centre, rho), both outside it: the two
    tangents and the great-circle arc between their tangent points, if the chord cuts it."""
    da, db = np.linalg.norm(a - centre), np.linalg.norm(b - centre)
    angle = math.acos(float(np.clip(np.dot(a - centre, b - centre) / (da * db), -1.0, 1.0)))
    wrap = angle - math.acos(rho / da) - math.acos(rho / db)
    if wrap <= 0:
        return float(np.linalg.norm(b - a))
    return math.sqrt(da * da - rho * rho) + math.sqrt(db * db - rho * rho) + rho * wrap


@pytest.mark.parametrize(
    "start, goal, within",
    [
        ([0.0, 0.0, 2.0], [6.0, 0.0, 2.0], 2e-3),  # head-on: every great circle is one
        ([0.0, 0.9, 2.0], [6.0, 0.5, 2.3], 2e-3),  # the chord passes 0.7 m from the centre
        # Climbing past it: the search's wrap lies off the geodesic's plane and the local
        # shortening does not turn it all the way (0.4% above; the docstring says so).
        ([0.5, -0.6, 1.2], [5.5, 0.1, 2.9], 6e-3),
    ],
)
def test_the_path_round_a_sphere_matches_the_closed_form_geodesic(start, goal, within) -> None:
    centre, radius, r = np.array([3.0, 0.0, 2.0]), 0.8, 0.3
    scene = make_scene(spheres=np.array([[*centre, radius]]))
    start, goal = np.array(start), np.array(goal)
    result = optimal_path3d(scene, start, goal, BOUNDS, goal_radius=0.5, inflated_radius=r)
    # The path ends at the goal's centre; d_star stops goal_radius before it.
    exact = _geodesic_around_sphere(start, goal, centre, radius + r) - 0.5
    assert result.d_star >= exact - 1e-6 * (radius + r)  # a real path: never shorter
    assert result.d_star == pytest.approx(exact, rel=within)
    assert result.min_clearance >= r - 1e-5


def test_the_path_is_a_flight_checked_by_brute_force() -> None:
    config = Forest3DConfig()
    forest = generate_forest3d(config, np.random.default_rng(11))
    r = config.vehicle_radius + config.route_margin
    result = optimal_path3d(
        forest.scene, forest.start, forest.goal, forest.bounds, goal_radius=0.5, inflated_radius=r
    )
    assert math.isfinite(result.d_star)
    points = result.waypoints
    assert np.allclose(points[0], forest.start) and np.allclose(points[-1], forest.goal)
    least = min(_brute_least(forest.scene, a, b, step=5e-3) for a, b in itertools.pairwise(points))
    # 5 mm samples miss at most 2.5 mm of depth.
    assert least >= r - 2.6e-3
    assert result.min_clearance == pytest.approx(least, abs=3e-3)
    inset = forest.bounds + np.array([[r, r, 0.0], [-r, -r, -r]])
    assert np.all(points[1:-1] >= inset[0] - 1e-9) and np.all(points[1:-1] <= inset[1] + 1e-9)
    assert result.d_star >= result.straight


def _trunks_only(seed: int):
    config = dataclasses.replace(
        Forest3DConfig(),
        clutter=0.0,
        max_lean=0.0,
        terrain_amplitude_range=(0.0, 0.0),
        trunk_height_range=(6.0, 8.0),
    )
    return config, generate_forest3d(config, np.random.default_rng(seed))


def test_on_a_trunk_only_forest_it_matches_the_exact_2d_d_star() -> None:
    # benchmarks/bench_optimal_path3d.py flies 20 more.
    config, forest = _trunks_only(5)
    r = config.vehicle_radius + config.route_margin
    trunks = forest.trunks
    trees = np.c_[trunks[:, 0], trunks[:, 1], trunks[:, 6], trunks[:, 5]]
    exact = optimal_path(
        trees, forest.start, forest.goal, goal_radius=0.5, vehicle_radius=r,
        y_bounds=(forest.bounds[0, 1], forest.bounds[1, 1]),
    ).d_star  # fmt: skip
    found = optimal_path3d(
        forest.scene, forest.start, forest.goal, forest.bounds, goal_radius=0.5, inflated_radius=r
    ).d_star
    assert exact - 1e-6 <= found <= exact * 1.005


def test_same_inputs_same_answer() -> None:
    scene = _random_scene(np.random.default_rng(4))
    runs = [
        optimal_path3d(scene, [-1.0, 0.0, 2.5], [7.0, 0.5, 2.0], BOUNDS, goal_radius=0.5,
                       inflated_radius=0.2)
        for _ in range(2)
    ]  # fmt: skip
    assert math.isfinite(runs[0].d_star)
    assert runs[0].d_star == runs[1].d_star
    assert np.array_equal(runs[0].waypoints, runs[1].waypoints)


def test_a_start_inside_a_shape_has_no_path() -> None:
    scene = make_scene(spheres=np.array([[0.0, 0.0, 2.0, 0.5]]))
    result = optimal_path3d(
        scene, [0.1, 0.0, 2.0], [6.0, 0.0, 2.0], BOUNDS, goal_radius=0.5, inflated_radius=0.3
    )
    assert result.d_star == math.inf and len(result.waypoints) == 0


def test_a_wall_with_no_gap_has_no_path() -> None:
    # A row of spheres from side to side and floor to ceiling, overlapping.
    ys, zs = np.arange(-3.0, 3.01, 0.5), np.arange(0.0, 4.01, 0.5)
    wall = np.array([[3.0, y, z, 0.45] for y in ys for z in zs])
    result = optimal_path3d(
        make_scene(spheres=wall), [0.0, 0.0, 2.0], [6.0, 0.0, 2.0], BOUNDS, goal_radius=0.5,
        inflated_radius=0.3, resolution=0.2,
    )  # fmt: skip
    assert result.d_star == math.inf


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"goal_radius": 0.0}, "goal_radius"),
        ({"inflated_radius": -0.1}, "inflated_radius"),
        ({"resolution": float("nan")}, "resolution"),
        ({"bounds": np.zeros((2, 3))}, "bounds"),
        ({"start": [0.0, 0.0]}, "start"),
    ],
)
def test_bad_input_says_what_was_expected(kwargs: dict, message: str) -> None:
    arguments = {
        "scene": make_scene(),
        "start": [0.0, 0.0, 1.0],
        "goal": [5.0, 0.0, 1.0],
        "bounds": BOUNDS,
        "goal_radius": 0.5,
        "inflated_radius": 0.3,
    }
    arguments.update(kwargs)
    with pytest.raises(ValueError, match=message):
        optimal_path3d(**arguments)


def _to_side(x: float, u: float, high: float) -> float:
    if u > 1e-12:
        return (high - x) / u
    if u < -1e-12:
        return -x / u
    return math.inf


def test_traversability3d_of_an_empty_box_is_the_mean_distance_to_its_sides() -> None:
    box = np.array([[0.0, 0.0, 0.0], [4.0, 4.0, 2.0]])
    # AvoidBench's check points: x, y in {0.5, 1.5, 2.5} (n = 4 layers: n - 1 points from
    # (4 - 4 + 1) / 2 on), one layer at z = 0.5; 8 rays each, to the side.
    expected = []
    for x in (0.5, 1.5, 2.5):
        for y in (0.5, 1.5, 2.5):
            ranges = []
            for q in range(8):
                ux, uy = math.sin(q * math.pi / 4), math.cos(q * math.pi / 4)
                ranges.append(min(_to_side(x, ux, 4.0), _to_side(y, uy, 4.0)))
            expected.append(np.mean(ranges))
    assert traversability3d(make_scene(), box) == pytest.approx(np.mean(expected), rel=1e-9)


def test_traversability3d_of_vertical_trunks_equals_the_2d_one() -> None:
    rng = np.random.default_rng(3)
    trees = np.c_[rng.uniform(0, 10, 12), rng.uniform(-4, 4, 12), rng.uniform(0.1, 0.4, 12)]
    trees = np.c_[trees, np.full(12, 9.0)]
    capsules = np.c_[trees[:, 0], trees[:, 1], np.zeros(12), trees[:, 0], trees[:, 1], trees[:, 3],
                     trees[:, 2]]  # fmt: skip
    box = ((-1.0, -5.0, 0.0), (11.0, 5.0, 3.0))
    flat = traversability(trees, box)
    assert traversability3d(make_scene(capsules), np.array(box)) == pytest.approx(flat, rel=1e-9)
