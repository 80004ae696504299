"""The PPO pilot's memory (planners/ppo/memory.py, train/memory.py): its values against a
hand computation from the raw env steps, the training wrapper against the pilot's own
memory, the encoding's memory part, the CAPS mask, and a trained model flying with it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnvWrapper

from planners.ppo.features import make_encoder
from planners.ppo.memory import (
    MEMORY_KEYS,
    VELOCITY_CHANGE_CLIP,
    VELOCITY_CHANGE_SCALE,
    PilotMemory,
    has_memory,
    with_memory_space,
)
from planners.ppo.policy import PpoPolicy
from train.caps import spatial_noise_mask
from train.hyperparameters import preset
from train.memory import MemoryVecEnv
from train.validation import fly
from uav_nav_gym.config import preset as env_preset
from uav_nav_gym.env import UAVForestEnv

SHORT = dataclasses.replace(env_preset("default"), time_limit=2.0)


class _Recorder(VecEnvWrapper):
    """Keeps what the wrapped env returned, untouched, to compute the memory by hand."""

    def __init__(self, venv):
        super().__init__(venv)
        self.steps: list[tuple] = []

    def reset(self):
        obs = self.venv.reset()
        self.first = {k: v.copy() for k, v in obs.items()}
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.steps.append(({k: v.copy() for k, v in obs.items()}, dones.copy(), infos))
        return obs, rewards, dones, infos


def test_pilot_memory_is_the_last_action_and_velocity_change():
    memory = PilotMemory()
    first = memory.augment({"velocity": np.array([1.0, 2.0, 3.0], np.float32), "x": 1})
    assert first["x"] == 1 and not first["previous_action"].any()
    assert not first["velocity_change"].any()
    memory.record(np.array([0.5, -2.0, 0.25, 1.5]))
    second = memory.augment({"velocity": np.array([1.5, 1.0, 3.0], np.float32)})
    assert second["previous_action"].tolist() == [0.5, -1.0, 0.25, 1.0]  # clipped as applied
    assert second["velocity_change"].tolist() == [0.5, -1.0, 0.0]
    memory.reset()
    again = memory.augment({"velocity": np.array([9.0, 9.0, 9.0], np.float32)})
    assert not again["previous_action"].any() and not again["velocity_change"].any()


def test_the_wrapper_matches_a_hand_computation_through_episode_ends():
    rng = np.random.default_rng(0)
    recorder = _Recorder(DummyVecEnv([lambda: UAVForestEnv(config=SHORT)] * 3))
    venv = MemoryVecEnv(recorder)
    venv.seed(7)
    assert has_memory(venv.observation_space)
    obs = venv.reset()
    assert not obs["previous_action"].any() and not obs["velocity_change"].any()
    last_velocity = recorder.first["velocity"].copy()
    ends = 0
    for _ in range(60):  # the 2 s episodes end (timeouts, crashes) on the way
        actions = rng.uniform(-1.3, 1.3, (3, 4)).astype(np.float32)
        obs, _, dones, infos = venv.step(actions)
        raw, raw_dones, _ = recorder.steps[-1]
        assert np.array_equal(raw_dones, dones)
        for i in range(3):
            if dones[i]:
                ends += 1
                terminal = infos[i]["terminal_observation"]
                assert np.array_equal(terminal["previous_action"], np.clip(actions[i], -1, 1))
                expected = terminal["velocity"].astype(np.float32) - last_velocity[i]
                assert np.array_equal(terminal["velocity_change"], expected)
                assert not obs["previous_action"][i].any()
                assert not obs["velocity_change"][i].any()
            else:
                assert np.array_equal(obs["previous_action"][i], np.clip(actions[i], -1, 1))
                expected = raw["velocity"][i] - last_velocity[i]
                assert np.array_equal(obs["velocity_change"][i], expected)
        last_velocity = raw["velocity"].copy()
        assert venv.observation_space.contains({k: v[0] for k, v in obs.items()})
    assert ends >= 3


def test_the_wrapper_and_the_pilot_keep_the_same_memory():
    rng = np.random.default_rng(1)
    venv = MemoryVecEnv(DummyVecEnv([lambda: UAVForestEnv(config=SHORT)]))
    venv.seed(3)
    single = UAVForestEnv(config=SHORT)
    memory = PilotMemory()
    batched = venv.reset()
    obs, _ = single.reset(seed=3)
    alone = memory.augment(obs)
    for _ in range(30):
        for key in (*MEMORY_KEYS, "velocity"):
            assert np.array_equal(batched[key][0], alone[key])
        action = rng.uniform(-0.3, 0.3, 4).astype(np.float32)
        batched, _, dones, _ = venv.step(action[None])
        memory.record(action)
        obs, _, terminated, truncated, _ = single.step(action)
        if dones[0]:
            assert terminated or truncated
            break
        alone = memory.augment(obs)


def test_the_encoding_appends_the_memory_in_the_yaw_frame():
    env = UAVForestEnv(config=SHORT)
    space = with_memory_space(env.observation_space)
    plain = make_encoder(env.observation_space, 16, 0.15)
    encoder = make_encoder(space, 16, 0.15)
    assert encoder.memory_input and encoder.size == plain.size + 7
    obs, _ = env.reset(seed=0)
    yaw = math.radians(90.0)  # the vehicle faces world +y
    obs["attitude"] = np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)], np.float32)
    batch = {k: np.asarray(v)[None] for k, v in obs.items()}
    batch["previous_action"] = np.array([[0.1, -0.2, 0.3, -0.4]], np.float32)
    batch["velocity_change"] = np.array([[0.05, 0.1, -2.0]], np.float32)
    encoded = encoder.encode(batch)[0]
    assert np.array_equal(encoded[: plain.size], plain.encode(batch)[0])
    memory = encoded[plain.size :]
    assert np.allclose(memory[:4], [0.1, -0.2, 0.3, -0.4])
    # World +y is ahead, world +x to the right (left = -x); -2 m/s down clips.
    forward, left = 0.1 / VELOCITY_CHANGE_SCALE, -0.05 / VELOCITY_CHANGE_SCALE
    assert np.allclose(memory[4:], [forward, left, -VELOCITY_CHANGE_CLIP], atol=1e-6)


def test_caps_spares_the_speed_and_with_the_velocity_the_velocity_change():
    env = UAVForestEnv(config=SHORT)
    encoder = make_encoder(with_memory_space(env.observation_space), 16, 0.15)
    obs, _ = env.reset(seed=0)
    batch = {k: np.asarray(v)[None] for k, v in obs.items()}
    batch["previous_action"] = np.zeros((1, 4), np.float32)
    batch["velocity_change"] = np.array([[0.1, 0.0, 0.0]], np.float32)
    mask = spatial_noise_mask(encoder)
    speed = encoder.lidar_size + 15
    assert mask[speed] == 0 and mask.eq(1).sum() == encoder.size - 1
    # The independent answer: the entries that move when only the velocity change moves.
    moved = batch | {"velocity_change": batch["velocity_change"] + np.float32(0.2)}
    changed = encoder.encode(moved)[0] != encoder.encode(batch)[0]
    spared = spatial_noise_mask(encoder, spare_velocity=True)
    assert changed.sum() == 3 and (spared[torch.from_numpy(changed)] == 0).all()
    assert spared.eq(1).sum() == encoder.size - 7


@pytest.fixture(scope="module")
def memory_model(tmp_path_factory):
    from train.envs import make_training_vec_env, training_config
    from train.model import build_model

    hp = preset("smoke").replace(pilot_memory=True)
    config = training_config(hp, SHORT)
    vec_env = make_training_vec_env(hp, config)
    assert isinstance(vec_env, MemoryVecEnv)
    model = build_model(hp, vec_env, config, None)
    model.learn(256)
    path = tmp_path_factory.mktemp("memory") / "model.zip"
    model.save(path)
    return model, path


def test_a_memory_model_trains_flies_in_validation_and_as_a_pilot(memory_model):
    model, path = memory_model
    assert has_memory(model.observation_space)
    assert not has_memory(UAVForestEnv(config=SHORT).observation_space)  # env unchanged
    env = UAVForestEnv(config=SHORT)
    pilot = PpoPolicy(env.vehicle_spec, model=path)
    seen = []
    original = pilot.model.policy._predict

    def spy(batch, deterministic):
        seen.append({k: v.numpy()[0].copy() for k, v in batch.items()})
        return original(batch, deterministic=deterministic)

    pilot.model.policy._predict = spy
    obs, _ = env.reset(seed=5)
    pilot.reset()
    actions = []
    for _ in range(5):
        action = pilot.act(obs)
        actions.append(action)
        obs, *_ = env.step(action)
    assert not seen[0]["previous_action"].any()
    for k in range(1, 5):
        assert np.array_equal(seen[k]["previous_action"], actions[k - 1])
        assert np.array_equal(
            seen[k]["velocity_change"], seen[k]["velocity"] - seen[k - 1]["velocity"]
        )
    pilot.reset()
    pilot.act(obs)
    assert not seen[-1]["previous_action"].any()
    # The validation path flies the same deterministic policy as the pilot.
    from evaluation.cells import Cell

    (episode,) = fly(model, [(Cell("default"), SHORT, 5)], parallel=1)
    assert episode.metrics.steps >= 1
