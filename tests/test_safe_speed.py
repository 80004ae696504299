"""The safe speed (issue 24): stopping distances in closed form, seen and unseen space in
the MPC's map, and flights with known answers (a wall beyond sensing range, an empty
forest, a known free corridor)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from planners import make_policy
from planners.mpc.voxel_map import VoxelMap
from planners.stopping import StoppingModel, stopping_distances
from uav_nav_gym.config import preset
from uav_nav_gym.env import UAVForestEnv
from uav_nav_gym.rollout import run_episode

SPEEDS = np.array([0.0, 0.5, 1.0, 2.0, 3.0, 4.0])


# ---- the stopping model against closed forms -------------------------------------------


def test_without_drag_or_jerk_bound_a_stop_is_reaction_plus_v2_over_2a():
    got = stopping_distances(SPEEDS, reaction_time=0.15, braking=6.0, jerk=math.inf, drag=0.0)
    expected = SPEEDS * 0.15 + SPEEDS**2 / 12.0
    assert got == pytest.approx(expected, abs=SPEEDS.max() * 0.005 + 1e-12)


def test_with_quadratic_drag_a_stop_is_ln_1_plus_k_v2_over_a_over_2k():
    # dv/dx = -(a + k v^2) / v  =>  x = ln(1 + k v^2 / a) / (2 k)
    got = stopping_distances(SPEEDS, reaction_time=0.0, braking=6.0, jerk=math.inf, drag=0.5)
    expected = np.log1p(0.5 * SPEEDS**2 / 6.0) / (2 * 0.5)
    assert got == pytest.approx(expected, abs=SPEEDS.max() * 0.005 + 1e-12)
    assert np.all(got <= expected + SPEEDS * 0.005 + 1e-12)


def test_a_jerk_bound_that_never_saturates_stops_in_two_thirds_v_sqrt_2v_over_j():
    # a = j t until rest (j t* < a_b): v t* - j t*^3 / 6 with t* = sqrt(2 v / j)
    speeds = np.array([0.2, 0.5, 1.0])
    got = stopping_distances(speeds, reaction_time=0.0, braking=100.0, jerk=3.0, drag=0.0)
    expected = 2.0 / 3.0 * speeds * np.sqrt(2 * speeds / 3.0)
    assert got == pytest.approx(expected, abs=0.01)


def test_safe_speed_inverts_the_stopping_distance_on_the_safe_side():
    model = StoppingModel(reaction_time=0.15, braking=6.87, jerk=48.0, drag=0.5)
    for distance in (0.3, 0.8, 1.5, 2.5):
        speed = model.safe_speed(distance)
        assert model.distance(speed) <= distance + 1e-6
        assert model.distance(speed + 0.05) > distance
    assert model.safe_speed(0.0) == 0.0 == model.safe_speed(-1.0)
    # Holding against a disturbance leaves less authority: a lower safe speed.
    assert model.safe_speed(1.0, disturbance=3.0) < model.safe_speed(1.0)


def test_bad_arguments_say_what_was_expected():
    with pytest.raises(ValueError, match="braking"):
        stopping_distances(SPEEDS, reaction_time=0.1, braking=0.0, jerk=1.0, drag=0.0)
    with pytest.raises(ValueError, match="jerk"):
        stopping_distances(SPEEDS, reaction_time=0.1, braking=1.0, jerk=-1.0, drag=0.0)


# ---- seen and unseen columns of the map ------------------------------------------------


def test_a_column_is_seen_once_a_beam_passed_through_it_and_never_before():
    voxels = VoxelMap(np.zeros(3), np.array([6.0, 6.0, 2.0]), resolution=0.1, inflation=0.3)
    along = np.array([[x, 1.05] for x in (1.55, 2.5, 3.45)])
    off = np.array([[2.5, 1.6], [2.5, 0.5]])
    assert not voxels.columns_seen(along).any()
    voxels.integrate_scan([1.05, 1.05, 1.0], [[3.55, 1.05, 1.0]], [True])
    assert voxels.columns_seen(along).all()
    # One cell beside the beam counts (the gap between beams), half a metre does not.
    assert voxels.columns_seen([[2.5, 1.15]]).all()
    assert not voxels.columns_seen(off).any()
    # The return's own column is occupied after two scans, and blocked for planning.
    voxels.integrate_scan([1.05, 1.05, 1.0], [[3.55, 1.05, 1.0]], [True])
    assert voxels.columns_blocked([[3.55, 1.05]]).all()
    assert not voxels.columns_blocked(along[:2]).any()
    assert not voxels.columns_seen([[-1.0, 1.0]]).any()
    assert voxels.columns_blocked([[-1.0, 1.0]]).all()


# ---- flights with known answers --------------------------------------------------------


def _wall(x: float, half_width: float = 8.0) -> np.ndarray:
    """Trunks 0.3 m in radius every 0.8 m across ``|y| <= half_width``: gaps of 0.2 m, too
    narrow for the 0.5 m vehicle (8 m: the whole flight volume, no way through)."""
    ys = np.arange(-half_width, half_width + 0.01, 0.8)
    return np.stack([np.full(len(ys), x), ys, np.full(len(ys), 0.3), np.full(len(ys), 8.0)], 1)


def _wall_flight(pilot: str, half_width: float, time_limit: float):
    # The wall is 8 m ahead at take-off, far beyond the 3 m lidar.
    config = replace(preset("default"), target_speed=4.0, time_limit=time_limit)
    env = UAVForestEnv(config=config)
    scene = {"trees": _wall(8.0, half_width), "start": [0.0, 0.0, 1.5], "goal": [14.0, 0.0, 1.5]}
    record = run_episode(env, make_policy(pilot, env.vehicle_spec), seed=0, options=scene)
    positions = np.asarray(record.positions)
    front = 8.0 - 0.3 - config.vehicle.radius  # where the vehicle would touch the wall
    return record, positions, front


def test_at_4_m_s_the_mpc_turns_before_a_wall_beyond_sensing_range_and_goes_around():
    # 11.2 m wide, nearly four lidar ranges: the way around is out of sight at first.
    record, positions, _ = _wall_flight("mpc", 5.6, 20.0)
    assert record.metrics.success and not record.metrics.collision
    assert record.metrics.min_clearance > 0.1
    # Wherever it was level with the wall (within a radius of its plane), it was beyond
    # the wall's end: it went around, never through.
    level = np.abs(positions[:, 0] - 8.0) < 0.3 + 0.25
    assert np.all(np.abs(positions[level, 1]) > 5.6 + 0.3)
    # It did fly fast on the way (the rule does not just crawl).
    assert np.linalg.norm(np.asarray(record.velocities), axis=1).max() > 3.0


def test_at_4_m_s_the_apf_never_flies_through_a_wall_beyond_sensing_range():
    # The field stops in front of the wall; its vortex may then slide it into a trunk
    # while it is all but still (the potential field's own weakness at a wall, not speed).
    record, positions, front = _wall_flight("apf", 8.0, 8.0)
    assert not record.metrics.success
    assert positions[:, 0].max() < front + 0.05
    speeds = np.abs(np.asarray(record.velocities)[:, 0])
    assert speeds[positions[:, 0] > front - 0.3].max(initial=0.0) < 1.5


def _flight(speed: float, safe: bool, trees: np.ndarray) -> tuple[object, np.ndarray]:
    config = replace(preset("default"), target_speed=speed, time_limit=30.0)
    env = UAVForestEnv(config=config)
    scene = {"trees": trees, "start": [0.0, 0.0, 1.5], "goal": [25.0, 0.0, 1.5]}
    policy = make_policy("mpc", env.vehicle_spec, safe_speed=safe)
    record = run_episode(env, policy, seed=0, options=scene)
    speeds = np.linalg.norm(np.asarray(record.velocities)[1:], axis=1)
    return record, speeds


@pytest.mark.parametrize("speed", [2.0, 4.0])
def test_in_an_empty_forest_the_safe_speed_costs_nothing(speed):
    on, speeds_on = _flight(speed, True, np.zeros((0, 4)))
    off, speeds_off = _flight(speed, False, np.zeros((0, 4)))
    assert on.metrics.success and off.metrics.success
    error_on = float(np.mean(np.abs(speeds_on - speed)))
    error_off = float(np.mean(np.abs(speeds_off - speed)))
    assert error_on == pytest.approx(error_off, abs=0.02)


def test_a_known_free_corridor_is_flown_at_the_command():
    # Two rows of trunks 3 m apart: a straight lane, seen free as the vehicle goes.
    xs = np.arange(3.0, 21.0, 1.0)
    rows = [
        np.stack([xs, np.full(len(xs), y), np.full(len(xs), 0.2), np.full(len(xs), 8.0)], 1)
        for y in (-1.5, 1.5)
    ]
    corridor, speeds = _flight(3.0, True, np.concatenate(rows))
    empty, empty_speeds = _flight(3.0, True, np.zeros((0, 4)))
    assert corridor.metrics.success and not corridor.metrics.collision

    def in_lane(record, speeds):
        x = np.asarray(record.positions)[1:, 0]
        return speeds[(x > 6.0) & (x < 18.0)]

    lane = in_lane(corridor, speeds)
    assert len(lane) > 0
    assert lane.mean() >= 0.95 * in_lane(empty, empty_speeds).mean()
    assert np.mean(lane < 0.8 * 3.0) < 0.1
