"""The normalised action <-> physical command map."""

import math

import numpy as np
import pytest

from uav_nav_gym.actions import (
    AttitudeCommand,
    action_to_command,
    actions_to_commands,
    command_to_action,
    validate_action,
)
from uav_nav_gym.config import VehicleConfig


def test_zero_action_is_hover_level_no_yaw():
    vehicle = VehicleConfig(mass=1.3)
    command = action_to_command(np.zeros(4), vehicle)
    assert command == AttitudeCommand(1.3 * vehicle.gravity, 0.0, 0.0, 0.0)


def test_extremes_map_to_the_limits():
    vehicle = VehicleConfig()
    high = action_to_command(np.ones(4), vehicle)
    low = action_to_command(-np.ones(4), vehicle)
    assert high.thrust == pytest.approx(vehicle.max_thrust)
    assert low.thrust == pytest.approx(vehicle.min_thrust)
    assert high.roll == pytest.approx(vehicle.max_tilt)
    assert low.yaw_rate == pytest.approx(-vehicle.max_yaw_rate)


def test_round_trip_and_saturation():
    vehicle = VehicleConfig()
    rng = np.random.default_rng(1)
    for action in rng.uniform(-1, 1, size=(50, 4)):
        back = command_to_action(action_to_command(action, vehicle), vehicle)
        np.testing.assert_allclose(back, action, atol=1e-6)
    saturated = command_to_action(AttitudeCommand(1e3, 3.0, -3.0, 9.0), vehicle)
    np.testing.assert_array_equal(saturated, np.array([1, 1, -1, 1], dtype=np.float32))


def test_validate_action_errors_name_shape_and_indices():
    with pytest.raises(ValueError, match=r"shape \(3,\), expected \(4,\)"):
        validate_action(np.zeros(3))
    with pytest.raises(ValueError, match=r"indices 1 \(roll\), 3 \(yaw_rate\)"):
        validate_action(np.array([0.0, math.nan, 0.0, math.inf]))
    np.testing.assert_array_equal(validate_action([5, -5, 0.5, 0]), [1, -1, 0.5, 0])


def test_batch_map_equals_the_single_map_row_by_row():
    vehicle = VehicleConfig()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.5, 1.5, (200, 4))
    batch = actions_to_commands(actions, vehicle)
    for row, action in zip(batch, actions, strict=True):
        assert tuple(row) == tuple(action_to_command(action, vehicle))
