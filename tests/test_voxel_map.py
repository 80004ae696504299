"""VoxelMap: cells, inflation and queries against hand-computed and brute-force answers."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from planners.mpc.jps import expand_path, jps_search
from planners.mpc.voxel_map import CellState, OccupancyParameters, VoxelMap, inflation_stencil


def brute_force_inflated(observed: np.ndarray, inflation_cells: float) -> np.ndarray:
    """Cells whose centre is within inflation_cells (in cell units) of an observed centre."""
    occupied = np.argwhere(observed)
    cells = np.argwhere(np.ones(observed.shape, dtype=bool))
    if len(occupied) == 0:
        return np.zeros(observed.shape, dtype=bool)
    d2 = ((cells[:, None, :] - occupied[None, :, :]) ** 2).sum(axis=2).min(axis=1)
    return (d2 <= inflation_cells**2).reshape(observed.shape)


def test_points_land_in_hand_computed_cells():
    vmap = VoxelMap((-1.0, 0.0, 2.0), (1.0, 2.0, 3.0), resolution=0.5, inflation=0.0)
    assert vmap.shape == (4, 4, 2)
    points = np.array(
        [
            [-1.0, 0.0, 2.0],  # the lower corner belongs to cell (0, 0, 0)
            [0.1, 0.6, 2.2],  # x: 1.1 / 0.5 -> 2, y: 0.6 / 0.5 -> 1, z: 0.2 / 0.5 -> 0
            [0.99, 1.99, 2.99],  # just inside the upper corner -> (3, 3, 1)
            [-0.51, 1.49, 2.5],  # (0.49 -> 0, 1.49 -> 2, 0.5 -> 1)
        ]
    )
    assert vmap.insert_points(points) == 4
    assert sorted(map(tuple, np.argwhere(vmap.observed).tolist())) == [
        (0, 0, 0),
        (0, 2, 1),
        (2, 1, 0),
        (3, 3, 1),
    ]
    assert vmap.world_to_index([0.1, 0.6, 2.2]).tolist() == [2, 1, 0]
    assert vmap.index_to_world([2, 1, 0]) == pytest.approx([0.25, 0.75, 2.25])


def test_upper_bound_is_rounded_up_to_whole_cells():
    vmap = VoxelMap((0, 0, 0), (1.0, 0.9, 0.31), resolution=0.3, inflation=0.0)
    assert vmap.shape == (4, 3, 2)
    assert vmap.upper == pytest.approx([1.2, 0.9, 0.6])


def test_points_outside_the_bounds_and_non_finite_points_are_ignored():
    vmap = VoxelMap((0, 0, 0), (2, 2, 2), resolution=0.5, inflation=0.6)
    outside = np.array(
        [[-0.01, 1, 1], [2.0, 1, 1], [1, 2.5, 1], [1, 1, -3], [np.nan, 1, 1], [1, np.inf, 1]]
    )
    assert vmap.insert_points(outside) == 0
    assert not vmap.observed.any() and not vmap.inflated.any()
    assert vmap.insert_points(np.empty((0, 3))) == 0


@pytest.mark.parametrize(("resolution", "inflation"), [(0.2, 0.45), (0.15, 0.35), (0.5, 0.3)])
def test_inflation_marks_exactly_the_cells_within_the_radius(resolution, inflation):
    rng = np.random.default_rng(1)
    low, high = np.array([-2.0, 1.0, 0.0]), np.array([1.0, 3.0, 1.5])
    vmap = VoxelMap(low, high, resolution=resolution, inflation=inflation)
    extent = vmap.upper - vmap.low
    points = low + rng.random((25, 3)) * extent
    first, second = points[:10], points[10:]
    vmap.insert_points(first)
    vmap.insert_points(second)  # incremental update
    observed = np.zeros(vmap.shape, dtype=bool)
    observed[tuple(np.floor((points - low) / resolution).astype(int).T)] = True
    assert np.array_equal(vmap.observed, observed)
    assert vmap.n_observed == observed.sum()
    assert np.array_equal(vmap.inflated, brute_force_inflated(observed, inflation / resolution))


def test_the_stencil_is_a_digital_ball():
    stencil = inflation_stencil(0.35, 0.15)
    ball = itertools.product(range(-3, 4), repeat=3)
    expected = {c for c in ball if np.linalg.norm(c) * 0.15 <= 0.35}
    assert set(map(tuple, stencil.tolist())) == expected
    assert inflation_stencil(0.0, 0.15).tolist() == [[0, 0, 0]]


def test_reinserting_known_cells_changes_nothing():
    vmap = VoxelMap((0, 0, 0), (3, 3, 3), resolution=0.25, inflation=0.3)
    points = np.array([[1.1, 1.1, 1.1], [1.2, 1.15, 1.05], [2.0, 0.3, 0.6]])
    assert vmap.insert_points(points) == 2  # the first two share a cell
    before = vmap.inflated.copy()
    assert vmap.insert_points(points) == 0
    assert np.array_equal(vmap.inflated, before)


def test_occupied_points_returns_the_observed_cell_centres_within_the_radius():
    rng = np.random.default_rng(4)
    vmap = VoxelMap((0, 0, 0), (4, 4, 2), resolution=0.2, inflation=0.5)
    points = rng.random((60, 3)) * [4, 4, 2]
    vmap.insert_points(points)
    centres = vmap.index_to_world(np.argwhere(vmap.observed))
    center, radius = np.array([2.0, 1.5, 1.0]), 1.3
    expected = centres[np.linalg.norm(centres - center, axis=1) <= radius]
    got = vmap.occupied_points(center, radius)
    assert got.shape == expected.shape
    assert {tuple(p) for p in np.round(got, 9)} == {tuple(p) for p in np.round(expected, 9)}
    # Only observed cells: the inflated ring around them is not reported.
    assert len(vmap.occupied_points(center, 10.0)) == vmap.n_observed
    assert vmap.occupied_points([50.0, 50.0, 50.0], 1.0).shape == (0, 3)


def test_occupied_columns_give_one_point_per_column_at_the_altitude():
    rng = np.random.default_rng(5)
    vmap = VoxelMap((-1.0, -2.0, 0.5), (3.0, 2.0, 2.5), resolution=0.1, inflation=0.3)
    vmap.insert_points(rng.random((300, 3)) * [4, 4, 2] + [-1.0, -2.0, 0.5])
    cells = np.argwhere(vmap.observed)
    centres = vmap.index_to_world(cells)
    for center, radius in (([1.0, 0.0, 1.4], 1.2), ([-0.9, 1.9, 0.6], 0.7), ([1.0, 0.0, 1.5], 9.0)):
        near = np.linalg.norm(centres - np.array(center), axis=1) <= radius
        # Brute force: the columns (i, j) of the cells in reach, in index order.
        columns = sorted({(int(i), int(j)) for i, j, _ in cells[near]})
        expected = np.array(
            [[*vmap.index_to_world([i, j, 0])[:2], 1.25] for i, j in columns]
        ).reshape(-1, 3)
        got = vmap.occupied_columns(center, radius, 1.25)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    assert vmap.occupied_columns([50.0, 50.0, 50.0], 1.0, 1.0).shape == (0, 3)
    with pytest.raises(ValueError, match="radius"):
        vmap.occupied_columns([1.0, 0.0, 1.0], -1.0, 1.0)


def test_nearest_free_leaves_the_inflated_region_by_the_shortest_way():
    vmap = VoxelMap((0, 0, 0), (3, 3, 3), resolution=0.1, inflation=0.25)
    vmap.insert_points([[1.55, 1.55, 1.55]])  # cell (15, 15, 15)
    assert vmap.nearest_free([2, 2, 2]).tolist() == [2, 2, 2]  # already free
    start = np.array([16, 15, 15])
    found = vmap.nearest_free(start)
    assert found is not None and vmap.is_free(found)
    # Brute force: the free cells at the smallest Chebyshev distance, then the nearest.
    free = np.argwhere(~vmap.inflated)
    cheb = np.abs(free - start).max(axis=1)
    ring = free[cheb == cheb.min()]
    assert cheb.min() == np.abs(found - start).max()
    assert ((found - start) ** 2).sum() == ((ring - start) ** 2).sum(axis=1).min()
    assert vmap.nearest_free(start, max_radius=1) is None  # the ball reaches 2 cells out


def test_nearest_free_does_not_tunnel_through_an_observed_wall():
    vmap = VoxelMap((0, 0, 0), (1.0, 1.0, 0.1), resolution=0.1, inflation=0.1)
    wall = [[0.55, y + 0.05, 0.05] for y in np.arange(0, 1.0, 0.1)]  # x cell 5, every y
    vmap.insert_points(wall)
    # Cell (6, 5, 0) is inflated; its nearest free cell lies on its own side, x = 7.
    found = vmap.nearest_free([6, 5, 0])
    assert found.tolist() == [7, 5, 0]
    # Boxed in by observed cells: the cell itself is free without inflation, and
    # unreachable-free (None) with it.
    shell = [c for c in itertools.product([0.05, 0.15, 0.25], repeat=3) if c != (0.15,) * 3]
    for inflation, expected in ((0.0, [1, 1, 1]), (0.1, None)):
        vmap = VoxelMap((0, 0, 0), (0.3, 0.3, 0.3), resolution=0.1, inflation=inflation)
        vmap.insert_points(shell)
        found = vmap.nearest_free([1, 1, 1])
        assert (found if found is None else found.tolist()) == expected


def test_memory_bound_is_enforced_with_a_suggested_resolution():
    with pytest.raises(ValueError, match=r"more than max_cells=20,000,000") as error:
        VoxelMap((0, 0, 0), (100, 100, 10), resolution=0.01, inflation=0.3)
    suggested = float(str(error.value).split("at least ")[1].split(" m")[0])
    assert 0.15 < suggested < 0.2
    VoxelMap((0, 0, 0), (100, 100, 10), resolution=suggested, inflation=0.3)  # fits
    with pytest.raises(ValueError, match="max_cells=1,000"):
        VoxelMap((0, 0, 0), (1, 1, 1), resolution=0.05, inflation=0.1, max_cells=1000)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"low": (0, 0, 0), "high": (1, 0, 1)}, "high must exceed low"),
        ({"low": (0, 0), "high": (1, 1, 1)}, "low must be 3 finite numbers"),
        ({"resolution": 0.0}, "resolution must be a finite cell size"),
        ({"inflation": -0.1}, "inflation must be a finite distance"),
    ],
)
def test_bad_arguments_are_rejected(kwargs, message):
    args = {"low": (0, 0, 0), "high": (1, 1, 1), "resolution": 0.1, "inflation": 0.2} | kwargs
    with pytest.raises(ValueError, match=message):
        VoxelMap(args["low"], args["high"], args["resolution"], inflation=args["inflation"])


def test_coordinates_round_trip_and_clip():
    vmap = VoxelMap((-2, -2, 0), (2, 2, 1), resolution=0.25, inflation=0.0)
    cells = np.array([[0, 0, 0], [15, 15, 3], [7, 3, 2]])
    assert np.array_equal(vmap.world_to_index(vmap.index_to_world(cells)), cells)
    assert vmap.contains([1.99, -2.0, 0.5]) and not vmap.contains([2.0, 0.0, 0.5])
    with pytest.raises(ValueError, match=r"outside the map.*clip=True"):
        vmap.world_to_index([5.0, 0.0, 0.5])
    assert vmap.world_to_index([5.0, -9.0, 0.5], clip=True).tolist() == [15, 0, 2]
    assert not vmap.is_free([16, 0, 0]) and not vmap.is_free([-1, 0, 0])
    with pytest.raises(ValueError, match=r"\(K, 3\)"):
        vmap.insert_points(np.zeros(3))


def test_layers_are_read_only_and_clear_resets_them():
    vmap = VoxelMap((0, 0, 0), (1, 1, 1), resolution=0.1, inflation=0.15)
    vmap.insert_points([[0.5, 0.5, 0.5]])
    with pytest.raises(ValueError, match="read-only"):
        vmap.inflated[0, 0, 0] = True
    assert vmap.inflated.any() and vmap.n_observed == 1
    vmap.clear()
    assert not vmap.observed.any() and not vmap.inflated.any() and vmap.n_observed == 0
    assert vmap.insert_points([[0.5, 0.5, 0.5]]) == 1


def test_the_inflated_layer_plans_around_an_observed_trunk():
    vmap = VoxelMap((0, -1, 0), (4, 1, 1), resolution=0.1, inflation=0.3)
    angles = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    heights = np.arange(0.05, 1.0, 0.1)
    trunk = [[2 + 0.2 * np.cos(a), 0.2 * np.sin(a), z] for a in angles for z in heights]
    vmap.insert_points(trunk)
    start, goal = vmap.world_to_index([0.25, 0.0, 0.45]), vmap.world_to_index([3.75, 0.0, 0.45])
    result = jps_search(vmap.inflated, start, goal)
    assert result.found and result.cost > (goal - start)[0]  # a detour
    cells = expand_path(result.path)
    assert all(vmap.is_free(c) for c in cells)
    centres = vmap.index_to_world(cells)
    assert np.all(np.hypot(centres[:, 0] - 2, centres[:, 1]) > 0.2 + 0.3 - 0.1)


# ---- the log-odds map (issue 23) -----------------------------------------------------


def _logit(p):
    return math.log(p / (1 - p))


def _beam_map():
    """A 0.1 m grid over [0, 4) x [0, 1) x [0, 1), sensor at (0.05, 0.55, 0.55)."""
    return VoxelMap(np.zeros(3), [4.0, 1.0, 1.0], resolution=0.1, inflation=0.0)


ORIGIN = np.array([0.05, 0.55, 0.55])


def _scan(vmap, x, hit=True):
    """One beam along +x ending at x [m]."""
    return vmap.integrate_scan(ORIGIN, [[x, 0.55, 0.55]], [hit])


def test_a_cell_never_seen_is_unknown_and_a_carved_one_free():
    vmap = _beam_map()
    assert (vmap.states() == CellState.UNKNOWN).all()
    _scan(vmap, 1.05)  # return in cell 10: cells 0..9 carved once
    states = vmap.states()[:, 5, 5]
    assert (states[:10] == CellState.FREE).all()
    assert states[10] == CellState.UNKNOWN  # one hit: L = logit 0.7 < logit 0.8
    assert (states[11:] == CellState.UNKNOWN).all()  # behind the return: never seen
    assert vmap.state((0, 0, 0)) == CellState.UNKNOWN


def test_a_spurious_return_inserted_once_is_free_after_the_implied_clear_scans():
    params = OccupancyParameters()
    # One hit, then n passes: L = l_hit + n l_miss < logit(p_free) first at
    # n = ceil(l_hit / -l_miss) = ceil(0.847 / 0.405) = 3.
    needed = math.ceil(_logit(params.p_hit) / -_logit(params.p_miss))
    assert needed == 3
    vmap = _beam_map()
    _scan(vmap, 1.05)
    assert not vmap.observed.any()  # a single return never blocks
    for n in range(1, needed + 1):
        _scan(vmap, 2.05)  # the beam now passes through cell 10
        expected = CellState.FREE if n == needed else CellState.UNKNOWN
        assert vmap.state((10, 5, 5)) == expected, n
        assert vmap.log_odds[10, 5, 5] == pytest.approx(_logit(0.7) + n * _logit(0.4), abs=1e-6)


@pytest.mark.parametrize("p_hit", [0.6, 0.7, 0.9])
def test_a_trunk_seen_by_k_scans_is_occupied_with_k_from_the_parameters(p_hit):
    params = OccupancyParameters(p_hit=p_hit)
    k = math.ceil(_logit(params.p_occupied) / _logit(p_hit) - 1e-9)
    vmap = VoxelMap(np.zeros(3), [4.0, 1.0, 1.0], resolution=0.1, inflation=0.0, occupancy=params)
    for scan in range(1, k + 1):
        vmap.integrate_scan(ORIGIN, [[1.05, 0.55, 0.55]], [True])
        assert vmap.observed[10, 5, 5] == (scan == k), scan
    assert vmap.state((10, 5, 5)) == CellState.OCCUPIED
    # Clamped: however many more hits, L stops at logit(p_max) ...
    for _ in range(50):
        vmap.integrate_scan(ORIGIN, [[1.05, 0.55, 0.55]], [True])
    assert vmap.log_odds[10, 5, 5] == pytest.approx(_logit(params.p_max), abs=1e-5)
    # ... so it is overturned in a bounded number of clear scans:
    # logit(p_max) + n logit(p_miss) < logit(p_occupied).
    n = math.floor((_logit(params.p_max) - _logit(params.p_occupied)) / -_logit(0.4)) + 1
    for scan in range(1, n + 1):
        vmap.integrate_scan(ORIGIN, [[2.05, 0.55, 0.55]], [True])
        assert vmap.observed[10, 5, 5] == (scan < n), scan


def test_each_cell_is_updated_once_per_scan_and_a_hit_wins_over_a_pass():
    vmap = _beam_map()
    # Three beams through cell 3..; one of them returns in cell 5, where another passes.
    vmap.integrate_scan(
        ORIGIN, [[0.55, 0.55, 0.55], [1.55, 0.55, 0.55], [1.55, 0.56, 0.54]], [True, True, True]
    )
    assert vmap.log_odds[3, 5, 5] == pytest.approx(_logit(0.4), abs=1e-6)  # one miss
    assert vmap.log_odds[5, 5, 5] == pytest.approx(_logit(0.7), abs=1e-6)  # the hit


def test_a_beam_without_return_carves_up_to_the_trusted_range():
    params = OccupancyParameters(free_range=1.0)
    vmap = VoxelMap(np.zeros(3), [4.0, 1.0, 1.0], resolution=0.1, inflation=0.0, occupancy=params)
    vmap.integrate_scan(ORIGIN, [[3.05, 0.55, 0.55]], [False])  # max-range point at 3 m
    states = vmap.states()[:, 5, 5]
    # The beam carves from x = 0.05 to 1.05: cells 0..10 (the end cell included).
    assert (states[:11] == CellState.FREE).all()
    assert (states[11:] == CellState.UNKNOWN).all()


def _slab_hits(a, b, cell, resolution):
    """Whether segment a -> b crosses the open box of ``cell`` (brute-force slab test)."""
    lo = np.asarray(cell) * resolution
    hi = lo + resolution
    t0, t1 = 0.0, 1.0
    d = b - a
    for axis in range(3):
        if abs(d[axis]) < 1e-15:
            if not lo[axis] < a[axis] < hi[axis]:
                return False
            continue
        u, v = (lo[axis] - a[axis]) / d[axis], (hi[axis] - a[axis]) / d[axis]
        t0, t1 = max(t0, min(u, v)), min(t1, max(u, v))
    return t1 - t0 > 1e-9


def test_the_traversal_is_exact_against_a_brute_force_slab_test():
    rng = np.random.default_rng(0)
    resolution = 0.1
    for _ in range(40):
        vmap = VoxelMap(np.zeros(3), [1.0, 1.0, 1.0], resolution=resolution, inflation=0.0)
        a = rng.uniform(0.0, 1.0, 3)
        b = rng.uniform(-0.3, 1.3, 3)  # may leave the grid: clipped
        vmap.integrate_scan(a, [b], [False])
        carved = vmap.states() == CellState.FREE
        for cell in np.ndindex(vmap.shape):
            expected = _slab_hits(a, b, cell, resolution)
            assert carved[cell] == expected, (a.tolist(), b.tolist(), cell)
        assert carved.any()


def test_derived_layers_follow_occupancy_as_it_comes_and_goes():
    # Brute force: after a random sequence of scans, the inflated layer is the dilation of
    # the occupied cells by the ball, and the blocked columns are its projection.
    rng = np.random.default_rng(1)
    vmap = VoxelMap(np.zeros(3), [2.0, 2.0, 0.6], resolution=0.1, inflation=0.25)
    origin = np.array([1.0, 1.0, 0.3])
    for _ in range(30):
        ends = origin + rng.uniform(-1.2, 1.2, (40, 3)) * [1, 1, 0.3]
        vmap.integrate_scan(origin, ends, rng.random(40) < 0.5)
    occupied = vmap.observed
    assert occupied.any()
    expected = np.zeros(vmap.shape, bool)
    for cell in np.argwhere(occupied):
        for offset in vmap.stencil:
            c = np.array(cell) + offset
            if np.all(c >= 0) and np.all(c < vmap.shape):
                expected[tuple(c)] = True
    np.testing.assert_array_equal(vmap.inflated, expected)
    np.testing.assert_array_equal(vmap.blocked_columns, expected.any(axis=2))
    assert vmap.n_observed == occupied.sum()
