"""The compact view (uav_nav_gym.wrappers): checkers, closed-form ranges, frames, size."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import uav_nav_gym  # noqa: F401  (registers the env)
from uav_nav_gym.config import EnvConfig, LidarConfig
from uav_nav_gym.wrappers import CompactObservation, compact_observation, observation_bytes

# Gymnasium's checker prints this for every wrapped env, whatever the wrapper does.
WRAPPED_NOTE = "is different from the unwrapped version"
START = np.array([0.0, 0.0, 1.5])


def _messages(caught) -> list[str]:
    return [str(w.message) for w in caught if WRAPPED_NOTE not in str(w.message)]


@pytest.mark.parametrize("layout", ["flat", "image"])
def test_gymnasium_env_checker_passes(layout):
    env = CompactObservation(gym.make("UAVForest-v0"), lidar_layout=layout)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env, skip_render_check=True)
    assert _messages(caught) == []


def test_stable_baselines3_env_checker_passes_without_warnings():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = CompactObservation(gym.make("UAVForest-v0"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env, warn=True)
    assert _messages(caught) == []


def test_one_compact_observation_fits_in_8_kilobytes():
    env = CompactObservation(gym.make("UAVForest-v0"))
    obs, _ = env.reset(seed=0)
    # 16 x 90 ranges + 15 state numbers, float32: counted by hand.
    assert observation_bytes(env.observation_space) == 4 * (16 * 90 + 3 + 3 + 3 + 2 + 3 + 1)
    assert sum(v.nbytes for v in obs.values()) <= 8 * 1024
    assert all(v.dtype == np.float32 for v in obs.values())


def test_range_image_matches_the_closed_form_distance_to_a_trunk_ahead():
    # A tall trunk of radius r centred d ahead on the body x axis: the azimuth-0 beam of
    # ring c (elevation e_c) meets its side after a horizontal run of d - r, so its range
    # is (d - r) / cos(e_c). Beams pointing elsewhere see nothing within 3 m.
    d, r = 2.0, 0.3
    env = CompactObservation(gym.make("UAVForest-v0"), lidar_layout="image")
    obs, _ = env.reset(
        seed=0,
        options={"trees": np.array([[d, 0.0, r, 8.0]]), "start": START, "goal": [20, 0, 1.5]},
    )
    elevations = np.radians(np.linspace(-15.0, 15.0, 16))
    np.testing.assert_allclose(obs["lidar"][:, 0], (d - r) / np.cos(elevations), rtol=1e-5)
    assert obs["lidar"].shape == (16, 90)
    np.testing.assert_array_equal(obs["lidar"][:, 30:60], 3.0)  # behind: no return


def test_state_is_in_the_yaw_frame():
    # Facing the goal straight up the y axis: yaw = 90 deg, so the goal is dead ahead.
    env = CompactObservation(gym.make("UAVForest-v0"))
    trees = np.zeros((0, 4))
    obs, _ = env.reset(seed=0, options={"trees": trees, "start": START, "goal": [0, 6, 1.5]})
    np.testing.assert_allclose(obs["goal"], [6.0, 0.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(obs["heading"], [0.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(obs["up"], [0.0, 0.0, 1.0], atol=1e-6)
    # Pitch forward: the vehicle accelerates along body x = world +y, i.e. yaw-frame +x.
    for _ in range(10):
        obs, *_, info = env.step(np.array([0.1, 0.0, 0.3, 0.0], dtype=np.float32))
    yaw = info["euler"][2]
    vx, vy, vz = info["velocity"]
    expected = [
        math.cos(yaw) * vx + math.sin(yaw) * vy,
        -math.sin(yaw) * vx + math.cos(yaw) * vy,
        vz,
    ]
    np.testing.assert_allclose(obs["velocity"], expected, atol=1e-5)
    assert obs["velocity"][0] > 0.3 and abs(obs["velocity"][1]) < 0.05


def test_the_commanded_speed_is_carried():
    env = CompactObservation(gym.make("UAVForest-v0", config=EnvConfig(target_speed=(0.5, 3.0))))
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        assert obs["target_speed"][0] == pytest.approx(env.unwrapped.target_speed)


def test_lidar_dropout_reaches_the_compact_view_as_no_return():
    config = EnvConfig(lidar=LidarConfig(dropout=0.5))
    raw = gym.make("UAVForest-v0", config=config)
    env = CompactObservation(gym.make("UAVForest-v0", config=config))
    options = {"trees": np.array([[2.0, 0.0, 0.3, 8.0]]), "start": START, "goal": [20, 0, 1.5]}
    raw_obs, _ = raw.reset(seed=4, options=options)
    obs, _ = env.reset(seed=4, options=options)
    lost = raw_obs["hits"] < 0.5
    assert 0 < lost[np.arange(16) * 90].sum() < 16  # some azimuth-0 beams dropped
    np.testing.assert_array_equal(obs["lidar"][lost], 3.0)


class _AddWind(gym.ObservationWrapper):
    """A later env version's extra observation key, simulated."""

    def __init__(self, env):
        super().__init__(env)
        spaces = dict(env.observation_space.spaces)
        spaces["wind"] = gym.spaces.Box(-10.0, 10.0, shape=(3,), dtype=np.float32)
        self.observation_space = gym.spaces.Dict(spaces)

    def observation(self, observation):
        return {**observation, "wind": np.array([1.0, -2.0, 0.0], dtype=np.float32)}


def test_keys_it_does_not_know_pass_through():
    env = CompactObservation(_AddWind(gym.make("UAVForest-v0")))
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs["wind"], [1.0, -2.0, 0.0])
    assert env.observation_space.contains(obs)


def test_a_pilot_gets_the_same_view_from_obs_and_spec():
    env = CompactObservation(gym.make("UAVForest-v0"))
    obs, _ = env.reset(seed=1)
    raw = env.unwrapped._last_obs
    direct = compact_observation(raw, env.unwrapped.vehicle_spec.lidar)
    assert direct.keys() == obs.keys()
    for key in obs:
        np.testing.assert_allclose(direct[key], obs[key], atol=1e-6)


def test_observations_stay_in_the_space_over_random_flight():
    env = CompactObservation(gym.make("UAVForest-v0"), lidar_layout="image")
    env.reset(seed=2)
    env.action_space.seed(2)
    for _ in range(120):
        obs, _r, terminated, truncated, _ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        if terminated or truncated:
            env.reset()


def test_bad_arguments_are_explained():
    with pytest.raises(ValueError, match="lidar_layout='square'"):
        CompactObservation(gym.make("UAVForest-v0"), lidar_layout="square")
    with pytest.raises(ValueError, match="CompactObservation wraps UAVForest-v0"):
        CompactObservation(gym.make("CartPole-v1"))


@pytest.mark.parametrize("layout", ["flat", "image"])
def test_the_batch_view_is_the_wrappers_view_of_each_row(layout):
    """compact_observation_batch against the per-env wrapper (tested above against closed
    forms), on states of random flight with ends of episodes in them."""
    from uav_nav_gym.wrappers import compact_observation_batch

    env = CompactObservation(gym.make("UAVForest-v0"), lidar_layout=layout)
    env.reset(seed=4)
    env.action_space.seed(4)
    raws, views = [], []
    for _ in range(40):
        view, _r, terminated, truncated, _ = env.step(env.action_space.sample())
        raws.append(env.unwrapped._last_obs)
        views.append(view)
        if terminated or truncated:
            env.reset()
    batch = {key: np.stack([raw[key] for raw in raws]) for key in raws[0]}
    out = compact_observation_batch(batch, env.observation_space, env.lidar)
    assert out.keys() == env.observation_space.spaces.keys()
    for key, value in out.items():
        expected = np.stack([view[key] for view in views])
        assert value.dtype == expected.dtype and value.shape == expected.shape, key
        np.testing.assert_allclose(value, expected, rtol=1e-6, atol=1e-6, err_msg=key)
