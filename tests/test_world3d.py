"""The 3D forest generator (uav_nav_gym.world3d) against independent answers.

Shapes are checked against the ranges their config documents, from the arrays alone
(lean from the capsule axis, a branch's root found on some trunk's axis, heights against
the terrain). The route check is checked on hand-built walls whose answer is known (a
closed wall, a hole wider or narrower than the inflated vehicle, holes at two heights),
its free voxels against a per-voxel brute force (numpy segment distances, or one exact
``geometry3d.clearance`` per voxel with no tiles or strides), and its compiled flood fill
against a plain-Python breadth-first search on the same grid.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque

import numpy as np
import pytest

from uav_nav_gym.config import Forest3DConfig
from uav_nav_gym.geometry3d import clearance, make_scene, terrain_height
from uav_nav_gym.world3d import (
    KINDS,
    column_route_exists,
    find_routes,
    free_voxels,
    generate_forest3d,
    reachable,
)

CONFIG = Forest3DConfig()
# A small forest, so that per-voxel Python references stay quick.
SMALL = Forest3DConfig(
    length=8.0,
    width=5.0,
    lateral_spread=1.5,
    end_margin=1.0,
    log_length_range=(1.0, 2.5),
    route_resolution=0.2,
)
SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def forests():
    return [generate_forest3d(CONFIG, np.random.default_rng(seed)) for seed in SEEDS]


# --------------------------------------------------------------------------------------
# Seeding
# --------------------------------------------------------------------------------------


def _arrays(forest) -> dict[str, np.ndarray]:
    out = {kind: getattr(forest, kind) for kind in KINDS}
    out.update(start=forest.start, goal=forest.goal, bounds=forest.bounds)
    out.update(
        {f"scene.{name}": np.asarray(value) for name, value in forest.scene._asdict().items()}
    )
    return out


def test_the_same_seed_gives_the_same_forest_bit_for_bit() -> None:
    one = _arrays(generate_forest3d(CONFIG, np.random.default_rng(11)))
    two = _arrays(generate_forest3d(CONFIG, np.random.default_rng(11)))
    assert one.keys() == two.keys()
    for name in one:
        assert one[name].dtype == two[name].dtype, name
        assert one[name].tobytes() == two[name].tobytes(), name


def test_different_seeds_give_different_forests() -> None:
    one = generate_forest3d(CONFIG, np.random.default_rng(11))
    two = generate_forest3d(CONFIG, np.random.default_rng(12))
    for kind in ("trunks", "branches", "canopy", "bushes"):
        a, b = getattr(one, kind), getattr(two, kind)
        assert a.shape != b.shape or not np.array_equal(a, b), kind
    assert not np.array_equal(one.scene.heights, two.scene.heights)
    assert not np.array_equal(one.start, two.start)


# --------------------------------------------------------------------------------------
# Shapes within their documented ranges
# --------------------------------------------------------------------------------------


def _within(values: np.ndarray, bounds: tuple[float, float], tol: float = 1e-9) -> bool:
    values = np.asarray(values)
    return bool(np.all(values >= bounds[0] - tol) and np.all(values <= bounds[1] + tol))


def _ground(forest, xy: np.ndarray) -> np.ndarray:
    return np.array([terrain_height(float(x), float(y), forest.scene) for x, y in xy])


def _segment_point_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(N,) distances from the point p (3,) to the segments a-b (N, 3) (closest point by
    the clamped projection)."""
    ab = b - a
    t = np.clip(((p - a) * ab).sum(axis=1) / (ab * ab).sum(axis=1), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def _owner(forest, point: np.ndarray) -> int:
    """The trunk whose axis passes through ``point``."""
    trunks = forest.trunks
    distance = _segment_point_distance(trunks[:, :3], trunks[:, 3:6], point)
    assert distance.min() < 1e-9, f"{point} lies on no trunk's axis ({distance.min()} m)"
    return int(np.argmin(distance))


def test_every_kind_is_generated(forests) -> None:
    for forest in forests:
        assert all(count > 0 for count in forest.counts.values()), forest.counts
        assert forest.scene.capsules.shape[0] == sum(forest.counts[k] for k in KINDS[:4])
        assert forest.scene.spheres.shape[0] == sum(forest.counts[k] for k in KINDS[4:])


def test_trunks_lean_within_the_range_and_stand_on_the_terrain(forests) -> None:
    c = CONFIG
    leans = []
    for forest in forests:
        trunks = forest.trunks
        axis = trunks[:, 3:6] - trunks[:, :3]
        length = np.linalg.norm(axis, axis=1)
        lean = np.arccos(axis[:, 2] / length)
        leans.append(lean)
        assert _within(lean, (0.0, c.max_lean))
        assert _within(length, c.trunk_height_range)
        assert _within(trunks[:, 6], c.trunk_radius_range)
        assert _within(trunks[:, 0], (0.0, c.length)) and _within(trunks[:, 1], (-6.0, 6.0))
        np.testing.assert_allclose(trunks[:, 2], _ground(forest, trunks[:, :2]), atol=1e-12)
        # Bases keep min_gap between surfaces.
        xy, r = trunks[:, :2], trunks[:, 6]
        gaps = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1)) - r[:, None] - r[None]
        assert gaps[~np.eye(len(r), dtype=bool)].min() >= c.min_gap - 1e-9
    leans = np.concatenate(leans)
    assert leans.max() > 0.8 * c.max_lean  # they do lean, to near the limit
    short = np.concatenate(
        [np.linalg.norm(f.trunks[:, 3:6] - f.trunks[:, :3], axis=1) for f in forests]
    )
    assert 0.2 < np.mean(short < 4.5) < 0.6  # some shorter than the flight band's top


def test_branches_leave_a_trunk_axis_at_their_height_and_pitch(forests) -> None:
    c = CONFIG
    for forest in forests:
        per_trunk = np.zeros(forest.trunks.shape[0], dtype=int)
        for row in forest.branches:
            t = _owner(forest, row[:3])
            per_trunk[t] += 1
            trunk = forest.trunks[t]
            along = np.linalg.norm(row[:3] - trunk[:3])
            top = np.linalg.norm(trunk[3:6] - trunk[:3])
            assert _within(along, (c.branch_height_range[0], c.branch_height_range[1])) or (
                abs(along - top) < 1e-9 and top < c.branch_height_range[1]
            )
            direction = row[3:6] - row[:3]
            length = np.linalg.norm(direction)
            assert _within(length, c.branch_length_range)
            assert _within(math.asin(direction[2] / length), c.branch_pitch_range)
            assert _within(row[6], c.branch_radius_range)
        assert per_trunk.max() <= c.branches_per_tree


def test_limbs_hang_from_a_trunk_into_the_flight_band(forests) -> None:
    c = CONFIG
    for forest in forests:
        for row in forest.limbs:
            trunk = forest.trunks[_owner(forest, row[:3])]
            assert row[2] <= trunk[5] + 1e-9  # attached below the trunk's top
            assert _within(row[5] - trunk[2], c.limb_tip_range)
            assert _within(row[2] - row[5], c.limb_drop_range)
            assert _within(np.hypot(*(row[3:5] - row[:2])), c.limb_reach_range)
            assert _within(row[6], c.branch_radius_range)


def test_canopy_sits_on_a_tall_trunk_above_three_metres(forests) -> None:
    c = CONFIG
    for forest in forests:
        trunks = forest.trunks
        for x, y, z, r in forest.canopy:
            assert _within(r, c.canopy_radius_range)
            underside = z - r - trunks[:, 2]
            owners = (
                (np.hypot(trunks[:, 3] - x, trunks[:, 4] - y) <= c.canopy_spread + 1e-9)
                & (underside >= c.canopy_underside_range[0] - 1e-9)
                & (underside <= c.canopy_underside_range[1] + 1e-9)
                & (z - r < trunks[:, 5])
            )
            assert owners.any(), (x, y, z, r)
            assert z - r >= 3.0 - 1e-9  # above 3 m over the terrain's lowest point


def test_bushes_and_logs_lie_near_the_ground(forests) -> None:
    c = CONFIG
    for forest in forests:
        bushes = forest.bushes
        assert _within(bushes[:, 3], c.bush_radius_range)
        lift = bushes[:, 2] - _ground(forest, bushes[:, :2])
        assert np.all(lift >= -1e-12) and np.all(lift <= bushes[:, 3] + 1e-12)
        logs = forest.logs
        r = logs[:, 6]
        assert _within(r, c.log_radius_range)
        np.testing.assert_allclose(logs[:, 2] - _ground(forest, logs[:, :2]), r, atol=1e-12)
        raised = logs[:, 5] - _ground(forest, logs[:, 3:5]) - r
        assert _within(raised, c.log_raise_range)
        assert _within(np.hypot(*(logs[:, 3:5] - logs[:, :2]).T), c.log_length_range)
        for ends in (logs[:, :2], logs[:, 3:5]):
            assert _within(ends[:, 0], (0.0, c.length)) and _within(ends[:, 1], (-6.0, 6.0))


def test_the_terrain_spans_its_drawn_amplitude_from_zero() -> None:
    for seed in range(5):
        forest = generate_forest3d(CONFIG, np.random.default_rng(seed), check_route=False)
        heights = forest.scene.heights
        assert _within(forest.terrain_amplitude, CONFIG.terrain_amplitude_range)
        assert heights.min() == 0.0
        assert heights.max() == pytest.approx(forest.terrain_amplitude, abs=1e-12)
        # The grid covers the flight volume's footprint.
        low, high = forest.bounds
        assert forest.scene.origin.tolist() == low[:2].tolist()
        extent = np.array(heights.shape) - 1
        assert np.all(extent * CONFIG.terrain_cell >= high[:2] - low[:2] - 1e-9)
    flat = dataclasses.replace(CONFIG, terrain_amplitude_range=(0.0, 0.0))
    assert not generate_forest3d(flat, np.random.default_rng(0)).scene.heights.any()


def test_start_and_goal_are_free_and_at_altitude_over_the_terrain(forests) -> None:
    c = CONFIG
    inflated = c.vehicle_radius + c.route_margin
    for forest in forests:
        shapes = make_scene(forest.scene.capsules, forest.scene.spheres)
        for point, x in ((forest.start, -c.start_offset), (forest.goal, c.length + c.start_offset)):
            assert point[0] == x and abs(point[1]) <= c.lateral_spread
            ground = terrain_height(point[0], point[1], forest.scene)
            assert point[2] - ground == pytest.approx(c.altitude, abs=1e-12)
            assert clearance(point, 10.0, forest.scene) >= inflated
            assert clearance(point, 10.0, shapes) >= c.clear_radius
            assert forest.bounds[0, 2] < point[2] < forest.bounds[1, 2] - inflated


# --------------------------------------------------------------------------------------
# The route check on hand-built walls
# --------------------------------------------------------------------------------------

BOUNDS = np.array([[0.0, -1.5, 0.0], [4.0, 1.5, 3.0]])
INFLATED, H = 0.3, 0.1
START, GOAL = np.array([0.6, 0.02, 1.0]), np.array([3.4, -0.03, 1.0])
WALL_R = 0.13
LAYERS = 0.013 + 0.25 * np.arange(14)  # capsule axes' heights: 0.013 .. 3.263 m


def _wall(x: float, hole: tuple[float, float] | None = None) -> np.ndarray:
    """Horizontal capsules along y at ``x``, stacked 0.25 m apart (they overlap: a closed
    wall), less the ones whose axis height lies inside ``hole``."""
    layers = LAYERS
    z = layers if hole is None else layers[(layers < hole[0]) | (layers > hole[1])]
    n = z.size
    return np.c_[
        np.full(n, x), np.full(n, -2.0), z, np.full(n, x), np.full(n, 2.0), z, np.full(n, WALL_R)
    ]


def _flat_scene(capsules: np.ndarray):
    return make_scene(capsules, None, np.zeros((17, 13)), (0.0, -1.5), 0.25)


def _brute_free(capsules: np.ndarray) -> np.ndarray:
    """The free voxels by their definition, with numpy segment distances and the flat
    ground z = 0."""
    shape = np.ceil((BOUNDS[1] - BOUNDS[0]) / H - 1e-9).astype(int)
    axes = [BOUNDS[0, a] + (np.arange(shape[a]) + 0.5) * H for a in range(3)]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    points = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    distance = points[:, 2].copy()
    for row in capsules:
        a, b = row[:3], row[3:6]
        ab = b - a
        t = np.clip((points - a) @ ab / (ab @ ab), 0.0, 1.0)
        gap = np.linalg.norm(points - (a + t[:, None] * ab), axis=1) - row[6]
        distance = np.minimum(distance, gap)
    inside = (
        (points[:, 0] >= BOUNDS[0, 0] + INFLATED)
        & (points[:, 0] <= BOUNDS[1, 0] - INFLATED)
        & (points[:, 1] >= BOUNDS[0, 1] + INFLATED)
        & (points[:, 1] <= BOUNDS[1, 1] - INFLATED)
        & (points[:, 2] <= BOUNDS[1, 2] - INFLATED)
    )
    return (inside & (distance >= INFLATED + H / 2)).reshape(shape)


def _python_bfs(free: np.ndarray, start: tuple[int, int, int], vertical=None) -> np.ndarray:
    """Breadth-first search over face neighbours, vertical steps only where ``vertical``
    (nx, ny) allows them (everywhere when None)."""
    reached = np.zeros(free.shape, dtype=bool)
    if not free[start]:
        return reached
    reached[start] = True
    queue = deque([start])
    while queue:
        i, j, k = queue.popleft()
        steps = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)]
        if vertical is None or vertical[i, j]:
            steps += [(0, 0, 1), (0, 0, -1)]
        for di, dj, dk in steps:
            n = (i + di, j + dj, k + dk)
            if all(0 <= n[a] < free.shape[a] for a in range(3)) and free[n] and not reached[n]:
                reached[n] = True
                queue.append(n)
    return reached


def _index(point: np.ndarray) -> tuple[int, int, int]:
    return tuple(int(v) for v in np.floor((point - BOUNDS[0]) / H))


WALLS = {
    "closed wall": (_wall(2.003), (False, False, False)),
    "hole at 1.5-2.3 m": (_wall(2.003, (1.5, 2.3)), (True, False, True)),
    "hole at the start's height": (_wall(2.003, (0.6, 1.55)), (True, True, True)),
    "hole narrower than the vehicle": (_wall(2.003, (1.7, 2.1)), (False, False, False)),
    "holes at two heights": (
        np.r_[_wall(1.203, (0.4, 1.45)), _wall(2.803, (1.7, 2.6))],
        (True, False, False),
    ),
}


@pytest.mark.parametrize("name", WALLS)
def test_the_route_check_answers_walls_as_a_brute_force_does(name: str) -> None:
    capsules, (route, at_start, at_one) = WALLS[name]
    scene = _flat_scene(capsules)
    grid = free_voxels(scene, BOUNDS, INFLATED, H)
    expected_free = _brute_free(capsules)
    np.testing.assert_array_equal(grid.free, expected_free)
    assert grid.index_of(START) == _index(START)
    reached = _python_bfs(expected_free, _index(START))
    assert bool(reached[_index(GOAL)]) == route
    np.testing.assert_array_equal(reachable(grid, _index(START)), reached)
    assert find_routes(scene, START, GOAL, BOUNDS, INFLATED, H) == (route, at_start, at_one)


def test_the_walls_holes_are_as_wide_as_their_names_say() -> None:
    # The known answers above rest on these openings between the capsules left.
    def opening(hole: tuple[float, float]) -> float:
        z = np.unique(_wall(2.003, hole)[:, 2])
        return float(np.max(np.diff(z))) - 2 * WALL_R

    assert opening((1.5, 2.3)) > 2 * INFLATED + 2 * H  # wide enough for the voxels' slack
    assert opening((1.7, 2.1)) < 2 * INFLATED  # no sphere of the inflated radius passes
    assert opening((-1.0, -0.5)) < 0  # the wall itself is closed


def test_the_column_projection_sees_a_wall_with_a_hole_as_closed() -> None:
    args = (START, GOAL, BOUNDS, INFLATED, H)
    assert column_route_exists(_flat_scene(_wall(2.003, (1.5, 2.3))), *args) is False
    # Two trunks leave a passage between them in the projection.
    trunks = np.array([[2.0, -1.0, 0.0, 2.0, -1.0, 4.0, 0.2], [2.0, 1.0, 0.0, 2.0, 1.0, 4.0, 0.2]])
    assert column_route_exists(_flat_scene(trunks), *args) is True
    assert (
        column_route_exists(_flat_scene(np.r_[trunks, [[2.0, -2, 2.5, 2.0, 2, 2.5, 0.1]]]), *args)
        is False
    )


def test_start_or_goal_nearer_than_the_step_to_its_voxel_has_no_route() -> None:
    # A log 0.4 m below the start (it needs 0.3 + 1.5 * 0.1 m); the centre of the start's
    # voxel, 0.05 m higher and aside, is free: only the start's own check refuses it.
    log = np.array([[0.6, -2.0, 0.47, 0.6, 2.0, 0.47, WALL_R]])
    assert clearance(START, 1.0, _flat_scene(log)) == pytest.approx(0.4)
    assert free_voxels(_flat_scene(log), BOUNDS, INFLATED, H).free[_index(START)]
    assert find_routes(_flat_scene(log), START, GOAL, BOUNDS, INFLATED, H).route is False
    assert find_routes(_flat_scene(log), GOAL, START, BOUNDS, INFLATED, H).route is False
    assert find_routes(_flat_scene(log[:0]), START, GOAL, BOUNDS, INFLATED, H).route is True


# --------------------------------------------------------------------------------------
# The generator's route, against references on its own grid
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_generated_route_holds_on_a_reference_grid_and_search(seed: int) -> None:
    c = SMALL
    forest = generate_forest3d(c, np.random.default_rng(seed))
    inflated, h = c.vehicle_radius + c.route_margin, c.route_resolution
    grid = free_voxels(forest.scene, forest.bounds, inflated, h)
    # Free voxels by one exact clearance per voxel, no tiles, no strides.
    low, high = forest.bounds
    expected = np.zeros(grid.free.shape, dtype=bool)
    for index in np.ndindex(*expected.shape):
        p = low + (np.array(index) + 0.5) * h
        inside = np.all(p[:2] >= low[:2] + inflated) and np.all(p[:2] <= high[:2] - inflated)
        if inside and p[2] <= high[2] - inflated:
            expected[index] = clearance(p, 1.0, forest.scene) >= inflated + h / 2
    np.testing.assert_array_equal(grid.free, expected)
    s, g = grid.index_of(forest.start), grid.index_of(forest.goal)
    reached = _python_bfs(expected, s)
    assert reached[g]  # the route the generator claims
    np.testing.assert_array_equal(reachable(grid, s), reached)
    columns = np.zeros(expected.shape[:2], dtype=bool)
    columns[g[:2]] = True
    at_start = _python_bfs(expected, s, columns)
    np.testing.assert_array_equal(reachable(grid, s, columns), at_start)
    columns[s[:2]] = True
    at_one = _python_bfs(expected, s, columns)
    assert forest.routes == (True, bool(at_start[g]), bool(at_one[g]))
    assert forest.needs_altitude_change == (not at_start[g])


def test_a_forest_without_a_route_is_redrawn_then_refused() -> None:
    # A 1 m wide strip: any upright trunk taller than the ceiling closes it.
    closed = dataclasses.replace(
        SMALL,
        width=1.0,
        lateral_spread=0.1,
        log_length_range=(0.2, 0.5),
        density=0.5,
        min_gap=0.0,
        trunk_height_range=(6.0, 8.0),
        clutter=0.0,
        max_lean=0.0,
        max_attempts=3,
    )
    with pytest.raises(RuntimeError, match=r"max_attempts=3 draws.*lower density"):
        generate_forest3d(closed, np.random.default_rng(0))
    # A crowded forest is often redrawn before one has a route, and says so.
    crowded = dataclasses.replace(
        SMALL,
        density=0.5,
        min_gap=0.0,
        trunk_height_range=(6.0, 8.0),
        trunk_radius_range=(0.4, 0.4),
        clutter=0.0,
    )
    forests = [generate_forest3d(crowded, np.random.default_rng(s)) for s in range(4)]
    assert max(f.attempts for f in forests) > 1
    assert all(f.routes.route for f in forests)


# --------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value", "hint"),
    [
        ("density", -0.1, "[0, 0.5]"),
        ("clutter", 1.5, "[0, 1]"),
        ("max_lean", math.radians(60.0), "pi/4"),
        ("trunk_radius_range", (0.4, 0.1), "min <= max"),
        ("branch_pitch_range", (-2.0, 0.5), "<= min <= max <="),
        ("branch_height_range", (1.0, 6.0), "up to the ceiling"),
        ("terrain_amplitude_range", (0.0, 3.0), "<= 2"),
        ("route_resolution", 0.5, "[0.05, 0.3]"),
        ("ceiling", 2.0, "highest start"),
        ("clear_radius", 0.3, "inflated radius"),
        ("log_length_range", (2.0, 7.0), "inside the forest"),
        ("branches_per_tree", 2.5, "integer"),
        ("lateral_spread", 6.0, "width/2"),
        ("terrain_roughness", 0.95, "[0.1, 0.9]"),
        ("max_attempts", 0, "integer >= 1"),
        ("length", float("nan"), "> 0"),
    ],
)
def test_a_bad_config_names_the_field_and_what_is_valid(field: str, value, hint: str) -> None:
    with pytest.raises(ValueError) as error:
        Forest3DConfig(**{field: value})
    message = str(error.value)
    assert message.startswith(f"{field}=") and "expected" in message and hint in message


def test_the_forests_arrays_are_read_only(forests) -> None:
    forest = forests[0]
    for name in (*KINDS, "start", "goal", "bounds"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(forest, name)[..., 0] = 1.0
