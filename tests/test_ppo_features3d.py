"""The PPO's 3D encoding (planners/ppo/features3d.py) against an independent numpy/scipy
reference, hand-built returns, and the 3D training model's extractor and buffer."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation
from test_ppo_features import _flown_observations, _stack

from planners.ppo.features import GROUND_MARGIN, ObservationEncoder, make_encoder
from planners.ppo.features3d import (
    BELOW_REACH,
    BELOW_SCALE,
    HEIGHT_EDGES,
    SECTOR_BINS,
    ObservationEncoder3D,
)
from train.buffers import EncodedRolloutBuffer
from train.envs import make_training_vec_env, training_config
from train.hyperparameters import preset
from train.model import build_model
from uav_nav_gym.env import UAVForestEnv

ENV = UAVForestEnv(preset="forest3d")
SPACE = ENV.observation_space
CHANNELS = ENV.config.lidar.channels
ENCODER = ObservationEncoder3D(SPACE, CHANNELS)
# The 2D encoder on the same space: its state part is the reference for the 3D one's.
STATE_REFERENCE = ObservationEncoder(SPACE, CHANNELS, GROUND_MARGIN)


def reference_lidar(obs: dict[str, np.ndarray]) -> np.ndarray:
    """One sample's lidar part from the definition: rotate to the world, band by height,
    pool by sector (centred ahead), and the gap below within the reach."""
    rotation = Rotation.from_quat(obs["attitude"].astype(np.float64), scalar_first=True)
    points = obs["points"].astype(np.float64)
    heights = rotation.apply(points)[:, 2]
    ranges = np.linalg.norm(points, axis=1)
    bins = ENCODER.azimuth_bins
    sectors = bins // SECTOR_BINS
    beam_bin = np.arange(points.shape[0]) % bins
    sector = ((beam_bin + SECTOR_BINS // 2) // SECTOR_BINS) % sectors
    band = np.searchsorted(np.array(HEIGHT_EDGES), heights, side="right")
    hit = obs["hits"] > 0.5
    grid = np.zeros((len(HEIGHT_EDGES) + 1, sectors))
    for j in range(grid.shape[0]):
        for k in range(sectors):
            chosen = hit & (band == j) & (sector == k)
            if chosen.any():
                grid[j, k] = np.clip(1 - ranges[chosen].min() / ENCODER.max_range, 0, 1)
    horizontal = np.sqrt(np.maximum(ranges**2 - heights**2, 0.0))
    under = hit & (heights < 0) & (horizontal <= BELOW_REACH)
    gap = min(float((-heights[under]).min()), BELOW_SCALE) if under.any() else BELOW_SCALE
    return np.concatenate([grid.ravel(), [gap / BELOW_SCALE]])


def _flown(count: int, seed: int) -> list[dict[str, np.ndarray]]:
    return _flown_observations(count, seed, ENV)


def test_the_default_3d_lidar_gives_30_sectors_by_4_bands_and_the_gap_below():
    assert (ENCODER.sectors, ENCODER.bands) == (30, 4)
    assert ENCODER.lidar_size == 121 and ENCODER.size == 121 + 16
    assert isinstance(make_encoder(SPACE, CHANNELS, GROUND_MARGIN, "3d"), ObservationEncoder3D)
    with pytest.raises(ValueError, match="encoding='4d' is invalid"):
        make_encoder(SPACE, CHANNELS, GROUND_MARGIN, "4d")


def test_encoding_of_flown_3d_observations_matches_the_reference():
    observations = _flown(120, seed=3)
    encoded = ENCODER.encode(_stack(observations))
    state = STATE_REFERENCE.encode(_stack(observations))[:, STATE_REFERENCE.lidar_size :]
    for row, obs in zip(encoded, observations, strict=True):
        np.testing.assert_allclose(row[: ENCODER.lidar_size], reference_lidar(obs), atol=2e-6)
    # The state part is the 2D encoding's, bit for bit.
    np.testing.assert_array_equal(encoded[:, ENCODER.lidar_size :], state)


def test_encoding_of_tilted_random_scenes_matches_the_reference():
    rng = np.random.default_rng(1)
    base = _flown(1, seed=0)[0]
    observations = []
    for _ in range(100):
        obs = {key: value.copy() for key, value in base.items()}
        n = obs["hits"].shape[0]
        directions = rng.normal(size=(n, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        ranges = rng.uniform(0.2, ENCODER.max_range, n)
        obs["points"] = (directions * ranges[:, None]).astype(np.float32)
        obs["hits"] = (rng.random(n) < 0.3).astype(np.float32)
        obs["attitude"] = Rotation.random(rng=rng).as_quat(scalar_first=True).astype(np.float32)
        observations.append(obs)
    encoded = ENCODER.encode(_stack(observations))
    for row, obs in zip(encoded, observations, strict=True):
        # A return within ~1e-6 m of a band edge may fall either side between float32 and
        # float64; none of 100 x 2,880 random ones does here.
        np.testing.assert_allclose(row[: ENCODER.lidar_size], reference_lidar(obs), atol=1e-5)


def test_hand_built_returns_land_in_their_sector_and_band():
    obs = {key: value.copy() for key, value in _flown(1, seed=0)[0].items()}
    obs["attitude"] = np.array([1, 0, 0, 0], np.float32)  # level: body heights are world
    obs["hits"][:] = 0.0
    bins, sectors = ENCODER.azimuth_bins, ENCODER.sectors
    cases = [  # (beam, point [m], band, sector)
        (16 * bins + 0, (2.5, 0.0, 0.0), 1, 0),  # ahead, level: half the range
        (20 * bins + 1, (3.0, 0.2, 1.0), 2, 0),  # bin 1 is sector 0 too; 1 m up: above
        (31 * bins + 89, (2.0, -0.1, 2.0), 3, 0),  # bin 89 wraps into sector 0; high
        (0 * bins + 45, (-2.0, 0.0, -1.2), 0, 15),  # behind, 1.2 m down: below
    ]
    lidar = np.zeros((4, sectors))
    for beam, point, band, sector in cases:
        obs["points"][beam] = point
        obs["hits"][beam] = 1.0
        lidar[band, sector] = 1 - np.linalg.norm(point) / ENCODER.max_range
    encoded = ENCODER.encode(_stack([obs]))[0]
    np.testing.assert_allclose(encoded[: 4 * sectors], lidar.ravel(), atol=1e-6)
    # The gap below: the 1.2 m-down return is 2 m away horizontally, inside the reach.
    assert encoded[4 * sectors] == pytest.approx(1.2 / BELOW_SCALE)
    obs["points"][45] = (-3.5, 0.0, -1.2)  # beyond the reach: nothing near below
    assert ENCODER.encode(_stack([obs]))[0, 4 * sectors] == 1.0


def test_bins_that_do_not_fill_sectors_are_refused():
    from gymnasium import spaces

    points = spaces.Box(-5, 5, (32 * 20, 3), np.float32)
    space = spaces.Dict({**SPACE.spaces, "points": points})
    with pytest.raises(ValueError, match="20 azimuth bins do not fill sectors of 3"):
        ObservationEncoder3D(space, 32)


def test_the_3d_training_model_encodes_in_3d_and_its_buffer_stores_that_encoding():
    hp = preset("smoke").replace(world="3d", num_envs=2, n_steps=128, batch_size=128)
    config = training_config(hp)
    assert config.forest3d is not None and config.forest3d.density == hp.density_start
    vec_env = make_training_vec_env(hp, config)
    model = build_model(hp, vec_env, config, None)
    extractor = model.policy.features_extractor
    assert extractor.encoding == "3d" and extractor.lidar_size == 121
    assert model.policy_kwargs["features_extractor_kwargs"]["encoding"] == "3d"
    buffer = model.rollout_buffer
    assert isinstance(buffer, EncodedRolloutBuffer)
    obs = vec_env.reset()
    buffer.reset()
    buffer.add(obs, np.zeros((2, 4)), np.zeros(2), np.ones(2), torch.zeros(2), torch.zeros(2))
    np.testing.assert_array_equal(buffer.observations[0], ENCODER.encode(obs))
    # The curriculum moves the 3D forest's trunk density.
    vec_env.env_method("set_density", 0.08)
    assert vec_env.env_method("get_density") == [0.08, 0.08]
