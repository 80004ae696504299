"""The attitude/thrust controller flown in the env."""

import numpy as np
import pytest

from planners.control import AttitudeThrustController, Reference
from uav_nav_gym.config import EnvConfig, ForestConfig
from uav_nav_gym.dynamics import rotation_matrix
from uav_nav_gym.env import UAVForestEnv

EMPTY = {"trees": np.zeros((0, 4)), "start": [0.0, 0.0, 1.5], "goal": [25.0, 0.0, 1.5]}


def _env():
    return UAVForestEnv(config=EnvConfig(forest=ForestConfig(density=0.0)))


def test_hover_holds_position_for_ten_seconds():
    env = _env()
    obs, info = env.reset(seed=0, options=EMPTY)
    controller = AttitudeThrustController(env.vehicle_spec)
    hold = Reference(np.array([0.0, 0.0, 1.5]), np.zeros(3), np.zeros(3), yaw=0.0)
    worst = 0.0
    for _ in range(100):
        action = controller.action(obs, hold)
        assert env.action_space.contains(action)
        obs, _, terminated, truncated, info = env.step(action)
        assert not (terminated or truncated)
        worst = max(worst, float(np.linalg.norm(info["position"] - hold.position)))
    assert worst < 0.01


def test_constant_velocity_reference_is_tracked_with_bounded_error():
    env = _env()
    obs, info = env.reset(seed=0, options=EMPTY)
    controller = AttitudeThrustController(env.vehicle_spec)
    velocity = np.array([1.5, 0.5, 0.2])
    errors = []
    for k in range(100):
        t = k * env.config.control_period
        reference = Reference(
            np.array([0.0, 0.0, 1.5]) + velocity * t, velocity, np.zeros(3), yaw=0.0
        )
        action = controller.action(obs, reference)
        assert np.all(np.abs(action) <= 1.0) and action.dtype == np.float32
        obs, _, terminated, _, info = env.step(action)
        assert not terminated
        expected = reference.position + velocity * env.config.control_period
        errors.append(np.linalg.norm(info["position"] - expected))
    # Transient from rest, then steady tracking including drag compensation.
    assert max(errors) < 0.5
    assert np.mean(errors[-30:]) < 0.1
    np.testing.assert_allclose(info["velocity"], velocity, atol=0.05)


def test_commands_never_leave_the_limits_under_wild_references():
    env = _env()
    obs, _ = env.reset(seed=0, options=EMPTY)
    controller = AttitudeThrustController(env.vehicle_spec)
    rng = np.random.default_rng(0)
    for _ in range(200):
        reference = Reference(
            rng.normal(0, 50, 3), rng.normal(0, 20, 3), rng.normal(0, 100, 3), rng.uniform(-9, 9)
        )
        action = controller.action(obs, reference)
        assert action.shape == (4,) and np.all(np.isfinite(action))
        assert np.all(np.abs(action) <= 1.0)


def test_tilt_limit_keeps_vertical_authority():
    env = _env()
    obs, _ = env.reset(seed=0, options=EMPTY)
    controller = AttitudeThrustController(env.vehicle_spec)
    command = controller.command_for_acceleration(obs, np.array([100.0, 0.0, 0.0]), yaw=0.0)
    vehicle = env.config.vehicle
    assert command.pitch == pytest.approx(vehicle.max_tilt)
    assert command.thrust * np.cos(command.pitch) == pytest.approx(vehicle.hover_thrust)


def test_while_the_yaw_turns_the_thrust_points_where_asked_not_mirrored():
    # Roll and pitch act in the frame of the vehicle's actual yaw; commanding them in the
    # frame of a held yaw 170 degrees away (a blind-sector turn) once mirrored the thrust.
    env = _env()
    obs, _ = env.reset(seed=0, options=EMPTY)
    controller = AttitudeThrustController(env.vehicle_spec)
    wanted = np.array([2.0, -1.0, 0.0])
    command = controller.command_for_acceleration(obs, wanted, yaw=np.radians(170.0))
    assert command.yaw_rate > 0
    # Over the period the yaw advances by at most max_yaw_rate * tau; half of it on average.
    heading = 0.5 * env.config.control_period * env.config.vehicle.max_yaw_rate
    thrust = rotation_matrix(command.roll, command.pitch, heading) @ np.array([0.0, 0.0, 1.0])
    expected = wanted + np.array([0.0, 0.0, env.config.vehicle.gravity])
    assert thrust @ expected / np.linalg.norm(expected) > 0.999
    # The vehicle, flown with it while its yaw swings, accelerates the way it was asked.
    start = obs["velocity"].copy()
    for _ in range(5):
        action = controller.action(
            obs,
            Reference(obs["position"], np.zeros(3), wanted, yaw=np.radians(170.0)),
        )
        obs, *_ = env.step(action)
    assert (obs["velocity"] - start)[:2] @ wanted[:2] > 0
