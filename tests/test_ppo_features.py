"""The PPO extractor's compiled encoding against an independent numpy/scipy reference, and
the encoded training buffer against the raw-observation path."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation
from stable_baselines3.common.utils import obs_as_tensor

from planners.ppo.features import (
    GOAL_DISTANCE_SCALE,
    GROUND_MARGIN,
    VELOCITY_SCALE,
    LidarGoalExtractor,
    ObservationEncoder,
)
from train.buffers import EncodedRolloutBuffer
from train.envs import make_training_vec_env, training_config
from train.hyperparameters import preset
from train.model import build_model
from uav_nav_gym.config import preset as env_preset
from uav_nav_gym.env import UAVForestEnv

ENV = UAVForestEnv(preset="default")
SPACE = ENV.observation_space
CHANNELS = ENV.config.lidar.channels
ENCODER = ObservationEncoder(SPACE, CHANNELS, GROUND_MARGIN)


def reference_encoding(obs: dict[str, np.ndarray]) -> np.ndarray:
    """One sample's encoding from its definition: rotate to the world, test heights, pool."""
    rotation = Rotation.from_quat(obs["attitude"].astype(np.float64), scalar_first=True)
    points = obs["points"].astype(np.float64)
    z = float(obs["position"][2])
    below = rotation.apply(points)[:, 2]
    ground = (below < 0) & (z + below <= GROUND_MARGIN)
    valid = (obs["hits"] > 0.5) & ~ground
    ranges = np.linalg.norm(points, axis=1)
    bins = ENCODER.azimuth_bins
    profile = np.zeros(bins)
    for k in range(bins):
        in_bin = valid[k::bins]
        if in_bin.any():
            nearest = ranges[k::bins][in_bin].min()
            profile[k] = np.clip(1 - nearest / ENCODER.max_range, 0, 1)

    yaw = rotation.as_euler("ZYX")[0]
    to_yaw = Rotation.from_euler("z", -yaw)
    offset = to_yaw.apply(obs["goal"].astype(np.float64) - obs["position"])
    distance = np.linalg.norm(offset)
    velocity = to_yaw.apply(obs["velocity"].astype(np.float64)) / VELOCITY_SCALE
    up_in_body = rotation.inv().apply([0.0, 0.0, 1.0])
    volume = (obs["position"] - ENCODER.volume_centre) / ENCODER.volume_half
    state = np.concatenate(
        [
            offset / distance,
            [min(distance / GOAL_DISTANCE_SCALE, 1.0)],
            np.clip(velocity, -3, 3),
            up_in_body,
            np.clip(volume, -1.5, 1.5),
            [np.cos(yaw), np.sin(yaw)],
        ]
    )
    if "target_speed" in obs:
        state = np.concatenate([state, obs["target_speed"] / VELOCITY_SCALE])
    return np.concatenate([profile, state])


def _flown_observations(
    count: int, seed: int, env: UAVForestEnv = ENV
) -> list[dict[str, np.ndarray]]:
    """``count`` observations of ``env`` under random actions from ``reset(seed)`` (with
    the resets' observations after episode ends); also used by test_ppo_features3d."""
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    observations = [obs]
    while len(observations) < count:
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-0.5, 0.5, 4).astype(np.float32))
        observations.append(obs)
        if terminated or truncated:
            observations.append(env.reset()[0])
    return observations[:count]


def _stack(observations: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {key: np.stack([o[key] for o in observations]) for key in observations[0]}


def test_encoding_of_flown_observations_matches_the_reference():
    observations = _flown_observations(300, seed=4)
    encoded = ENCODER.encode(_stack(observations))
    assert encoded.shape == (300, ENCODER.size) and encoded.dtype == np.float32
    for row, obs in zip(encoded, observations, strict=True):
        np.testing.assert_allclose(row, reference_encoding(obs), atol=2e-6)


def test_target_speed_is_an_input_exactly_when_the_space_has_it():
    # The current env observes target_speed: the encoding ends with it, scaled.
    assert ENCODER.speed_input and ENCODER.size == ENCODER.azimuth_bins + 16
    env = UAVForestEnv(config=ENV.config.__class__(target_speed=(0.5, 4.0)))
    speeds, encodings = [], []
    for seed in range(6):
        obs, _ = env.reset(seed=seed)
        speeds.append(float(obs["target_speed"][0]))
        encodings.append(ENCODER.encode(_stack([obs]))[0, -1])
    assert len(set(speeds)) == 6
    np.testing.assert_allclose(encodings, np.array(speeds) / VELOCITY_SCALE, rtol=1e-6)
    # A model trained before the key existed: its space lacks it, its encoding is unchanged.
    legacy_space = type(SPACE)({k: v for k, v in SPACE.spaces.items() if k != "target_speed"})
    legacy = ObservationEncoder(legacy_space, CHANNELS, GROUND_MARGIN)
    assert not legacy.speed_input and legacy.size == ENCODER.size - 1
    observations = _flown_observations(40, seed=2)
    np.testing.assert_array_equal(
        legacy.encode(_stack(observations)), ENCODER.encode(_stack(observations))[:, :-1]
    )


def test_encoding_of_tilted_random_scenes_matches_the_reference():
    # Strong tilts and low altitudes, where the ground test decides many returns.
    rng = np.random.default_rng(0)
    base = _flown_observations(1, seed=0)[0]
    observations = []
    for _ in range(200):
        obs = {key: value.copy() for key, value in base.items()}
        n = obs["hits"].shape[0]
        ranges = rng.uniform(0.2, ENCODER.max_range, n)
        directions = rng.normal(size=(n, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        obs["points"] = (directions * ranges[:, None]).astype(np.float32)
        obs["hits"] = (rng.random(n) < 0.6).astype(np.float32)
        obs["attitude"] = Rotation.random(rng=rng).as_quat(scalar_first=True).astype(np.float32)
        obs["position"][2] = rng.choice([0.05, 0.15, 0.5, 1.5, 3.0])
        obs["velocity"] = rng.uniform(-12, 12, 3).astype(np.float32)
        observations.append(obs)
    encoded = ENCODER.encode(_stack(observations))
    for row, obs in zip(encoded, observations, strict=True):
        # scipy normalises the float32 quaternion, the encoder does not: ~1e-7 in the yaw,
        # times velocities up to 12 m/s.
        np.testing.assert_allclose(row, reference_encoding(obs), atol=1e-5)


def test_hand_built_returns_give_the_expected_profile():
    obs = {key: value.copy() for key, value in _flown_observations(1, seed=0)[0].items()}
    obs["attitude"] = np.array([1, 0, 0, 0], np.float32)
    obs["position"][2] = 0.5
    obs["hits"][:] = 0.0
    bins = ENCODER.azimuth_bins
    # Ring 8, bin 0 (straight ahead, just above level): a trunk at half the range.
    ahead = ENCODER.max_range / 2
    obs["points"][8 * bins] = [ahead, 0.0, 0.1]
    obs["hits"][8 * bins] = 1.0
    # Ring 0 points down 15 degrees. Bin 5 at 2.7 m: 0.7 m below the vehicle, which is
    # 0.5 m up, so the ground. Bin 10 at 1 m: 0.26 m below, 0.24 m up: an obstacle.
    for k, reach in ((5, 2.7), (10, 1.0)):
        angle = 2 * np.pi * k / bins
        obs["points"][k] = reach * np.array([np.cos(angle) * 0.966, np.sin(angle) * 0.966, -0.259])
        obs["hits"][k] = 1.0
    profile = ENCODER.encode(_stack([obs]))[0, :bins]
    expected = np.zeros(bins)
    expected[0] = 1 - np.hypot(ahead, 0.1) / ENCODER.max_range
    expected[10] = 1 - np.linalg.norm(obs["points"][10]) / ENCODER.max_range
    np.testing.assert_allclose(profile, expected, atol=1e-6)


def test_channels_must_divide_the_rays():
    with pytest.raises(ValueError, match="does not divide the 1440 lidar rays"):
        ObservationEncoder(SPACE, 7, GROUND_MARGIN)


@pytest.fixture(scope="module")
def small_model():
    hp = preset("smoke").replace(num_envs=2, n_steps=128, batch_size=128)
    config = training_config(hp, env_preset("default"))
    vec_env = make_training_vec_env(hp, config)
    return build_model(hp, vec_env, config, None), vec_env


def test_policy_on_encoded_samples_equals_the_raw_observation_path(small_model):
    model, _ = small_model
    batch = _stack(_flown_observations(64, seed=2))
    actions = torch.as_tensor(np.random.default_rng(0).uniform(-1, 1, (64, 4)), dtype=torch.float32)
    extractor: LidarGoalExtractor = model.policy.features_extractor
    with torch.no_grad():
        raw = model.policy.evaluate_actions(obs_as_tensor(batch, "cpu"), actions)
        encoded = model.policy.evaluate_actions(
            extractor.encode(obs_as_tensor(batch, "cpu")), actions
        )
    for a, b in zip(raw, encoded, strict=True):
        assert torch.equal(a, b)


def test_training_buffer_stores_the_extractors_encoding(small_model):
    model, vec_env = small_model
    buffer = model.rollout_buffer
    assert isinstance(buffer, EncodedRolloutBuffer)
    obs = vec_env.reset()
    zeros = torch.zeros(vec_env.num_envs)
    buffer.reset()
    buffer.add(obs, np.zeros((vec_env.num_envs, 4)), np.zeros(2), np.ones(2), zeros, zeros)
    np.testing.assert_array_equal(buffer.observations[0], ENCODER.encode(obs))
