"""BatchedVecEnv against the independent answer: SB3's DummyVecEnv over the same envs."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numba
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from train.envs import DensityCurriculum
from uav_nav_gym import rewards
from uav_nav_gym.config import (
    EnvConfig,
    LidarConfig,
    MismatchConfig,
    RewardConfig,
    SensorFaultConfig,
    WindConfig,
    robust_training_config,
    with_forest,
)
from uav_nav_gym.config import preset as env_preset
from uav_nav_gym.env import UAVForestEnv
from uav_nav_gym.vec_env import BatchedVecEnv

DEFAULT = env_preset("default")
NOISY = dataclasses.replace(
    DEFAULT, lidar=dataclasses.replace(DEFAULT.lidar, range_noise_std=0.05, dropout=0.1)
)

WINDY = dataclasses.replace(
    DEFAULT, wind=WindConfig(speed_range=(1.0, 3.0), gust_std=(0.5, 0.5, 0.2))
)
FAULTY = dataclasses.replace(
    NOISY,
    sensor_faults=SensorFaultConfig(
        max_range_scale=(0.6, 0.9), dead_sector=1.0, clutter_probability=0.02
    ),
)
DELAYED = dataclasses.replace(DEFAULT, action_delay=0.13)
MISMATCHED = dataclasses.replace(
    DEFAULT, mismatch=MismatchConfig(mass=0.2, drag=0.2, thrust=0.2, attitude_time_constant=0.2)
)
EVERYTHING = dataclasses.replace(
    FAULTY,
    wind=WINDY.wind,
    action_delay=0.05,
    mismatch=MISMATCHED.mismatch,
    # Every reward term on, with commanded speeds drawn per episode.
    reward=RewardConfig(time=0.01, speed=2.0, energy=0.1),
    target_speed=(0.5, 4.0),
)
# The robust training distribution (each option on in half the episodes, severities drawn
# per episode) with the action-rate term on.
ROBUST = robust_training_config(
    dataclasses.replace(DEFAULT, reward=RewardConfig(action_rate=0.5), target_speed=(0.5, 4.0))
)
# The 3D world (UAVForest3D-v0's preset), plain and with every option on: its scan applies
# the lidar faults inside the compiled step, so they are compared there too.
FOREST3D = env_preset("forest3d")
EVERYTHING_3D = dataclasses.replace(
    FOREST3D,
    lidar=dataclasses.replace(FOREST3D.lidar, range_noise_std=0.05, dropout=0.1),
    sensor_faults=FAULTY.sensor_faults,
    wind=WINDY.wind,
    action_delay=0.05,
    mismatch=MISMATCHED.mismatch,
    reward=EVERYTHING.reward,
    target_speed=(0.5, 4.0),
)
ROBUST_3D = robust_training_config(
    dataclasses.replace(FOREST3D, reward=RewardConfig(action_rate=0.5), target_speed=(0.5, 4.0))
)


def _pair(
    config: EnvConfig, count: int, seed: int, threads: int = 1
) -> tuple[DummyVecEnv, BatchedVecEnv]:
    def build() -> gym.Env:
        return DensityCurriculum(UAVForestEnv(config=config))

    reference = DummyVecEnv([build] * count)
    batched = BatchedVecEnv([build] * count, threads=threads)
    reference.seed(seed)
    batched.seed(seed)
    return reference, batched


def _assert_same_step(expected: tuple, got: tuple, step: int) -> None:
    obs_a, rewards_a, dones_a, infos_a = expected
    obs_b, rewards_b, dones_b, infos_b = got
    for key in obs_a:
        assert np.array_equal(obs_a[key], obs_b[key]), f"step {step}: obs[{key!r}] differs"
    assert np.array_equal(dones_a, dones_b), f"step {step}: dones differ"
    assert np.array_equal(rewards_a, rewards_b), f"step {step}: rewards differ"
    for info_a, info_b in zip(infos_a, infos_b, strict=True):
        assert set(info_a) == set(info_b), f"step {step}: info keys {set(info_a) ^ set(info_b)}"
        for key, value in info_a.items():
            if key == "terminal_observation":
                for name, array in value.items():
                    assert np.array_equal(array, info_b[key][name]), f"step {step}: {name}"
            else:
                assert np.array_equal(value, info_b[key]), f"step {step}: info[{key!r}]"


@pytest.mark.parametrize(
    "config",
    [DEFAULT, NOISY, WINDY, FAULTY, DELAYED, MISMATCHED, EVERYTHING, ROBUST],
    ids=[
        "noiseless",
        "noisy-lidar",
        "wind",
        "sensor-faults",
        "delay",
        "mismatch",
        "all",
        "robust-training",
    ],
)
def test_batched_steps_equal_dummy_vec_env_bit_for_bit_across_episodes(config):
    _assert_same_episodes(config, count=5, steps=400)


@pytest.mark.parametrize(
    "config", [FOREST3D, EVERYTHING_3D, ROBUST_3D], ids=["3d", "3d-all", "3d-robust-training"]
)
def test_batched_3d_steps_equal_dummy_vec_env_bit_for_bit_across_episodes(config):
    _assert_same_episodes(config, count=4, steps=250)


def _assert_same_episodes(config: EnvConfig, count: int, steps: int) -> None:
    """Same seeds and actions through DummyVecEnv and BatchedVecEnv: every step equal,
    automatic resets (with the seeds SB3 derives) included."""
    reference, batched = _pair(config, count=count, seed=11)
    obs_a, obs_b = reference.reset(), batched.reset()
    for key in obs_a:
        assert np.array_equal(obs_a[key], obs_b[key])
    rng = np.random.default_rng(3)
    episodes_ended = 0
    for step in range(steps):
        # Aggressive enough that episodes end (collisions, leaving the volume) and reset.
        actions = rng.uniform(-0.7, 0.7, (count, 4)).astype(np.float32)
        actions[:, 0] += 0.05
        expected, got = reference.step(actions), batched.step(actions)
        _assert_same_step(expected, got, step)
        episodes_ended += int(expected[2].sum())
    assert episodes_ended >= count, "the comparison must cover automatic resets"


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
@pytest.mark.parametrize("config", [EVERYTHING, EVERYTHING_3D], ids=["2d", "3d"])
def test_two_threads_step_the_rows_exactly_as_one_and_restore_numbas_setting(config):
    reference, batched = _pair(config, count=6, seed=4, threads=2)
    reference.reset()
    batched.reset()
    before = numba.get_num_threads()
    rng = np.random.default_rng(8)
    for step in range(150):
        actions = rng.uniform(-0.6, 0.6, (6, 4)).astype(np.float32)
        _assert_same_step(reference.step(actions), batched.step(actions), step)
        assert numba.get_num_threads() == before


@pytest.mark.parametrize("threads", [0, 10_000, 1.5])
def test_a_thread_count_outside_numbas_pool_is_refused(threads):
    with pytest.raises(ValueError, match=r"threads=.* is invalid: expected an integer from 1"):
        BatchedVecEnv([lambda: UAVForestEnv(config=DEFAULT)], threads=threads)


def test_envs_with_different_forests_and_tree_counts_still_match():
    reference, batched = _pair(DEFAULT, count=3, seed=0)
    for vec_env in (reference, batched):
        vec_env.env_method("set_density", 0.02, indices=[0])
        vec_env.env_method("set_density", 0.25, indices=[2])
    reference.reset()
    batched.reset()
    counts = [len(env.unwrapped.forest.trees) for env in batched.envs]
    assert counts[0] < counts[1] < counts[2], counts
    rng = np.random.default_rng(0)
    for step in range(200):
        actions = rng.uniform(-0.3, 0.3, (3, 4)).astype(np.float32)
        _assert_same_step(reference.step(actions), batched.step(actions), step)


def test_bad_actions_raise_before_any_env_moves():
    reference, batched = _pair(DEFAULT, count=2, seed=0)
    reference.reset()
    batched.reset()
    hover = np.zeros((2, 4), np.float32)
    batched.step(hover)
    with pytest.raises(ValueError, match=r"expected \(2, 4\)"):
        batched.step(np.zeros((2, 3), np.float32))
    bad = np.zeros((2, 4), np.float32)
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"envs \[1\] contain NaN"):
        batched.step(bad)
    # The failed calls changed nothing: the next step is the reference's second step.
    reference.step(hover)
    _assert_same_step(reference.step(hover), batched.step(hover), step=2)


def test_mixed_sensors_or_foreign_envs_are_rejected_clearly():
    other = dataclasses.replace(DEFAULT, lidar=LidarConfig(channels=8, azimuth_bins=30))
    with pytest.raises(ValueError, match="only the forest may differ"):
        BatchedVecEnv([lambda: UAVForestEnv(config=DEFAULT), lambda: UAVForestEnv(config=other)])
    with pytest.raises(ValueError, match="steps only UAVForest-v0 envs"):
        BatchedVecEnv([lambda: gym.make("CartPole-v1")])
    # A 2D and a 3D env, even with the same lidar: refused, naming both worlds.
    flat_3d_lidar = dataclasses.replace(DEFAULT, lidar=FOREST3D.lidar)
    with pytest.raises(ValueError, match=r"env 0 flies the 2D world .* env 1 flies the 3D"):
        BatchedVecEnv(
            [lambda: UAVForestEnv(config=flat_3d_lidar), lambda: UAVForestEnv(config=FOREST3D)]
        )
    # Only the forest differs: accepted.
    BatchedVecEnv(
        [
            lambda: UAVForestEnv(config=DEFAULT),
            lambda: UAVForestEnv(config=with_forest(DEFAULT, density=0.2)),
        ]
    )


def test_rendering_is_refused_with_an_explanation():
    _, batched = _pair(DEFAULT, count=1, seed=0)
    batched.reset()
    with pytest.raises(NotImplementedError, match="does not render"):
        batched.get_images()


def test_batched_reward_terms_equal_the_single_env_terms_row_by_row():
    weights = RewardConfig(
        proximity=0.3, control_effort=0.05, speed=0.4, energy=0.3, action_rate=0.2
    )
    rng = np.random.default_rng(5)
    n = 200
    previous, now = rng.uniform(0, 30, n), rng.uniform(0, 30, n)
    reached, failed = rng.random(n) < 0.2, rng.random(n) < 0.2
    actions, clearance = rng.uniform(-1, 1, (n, 4)), rng.uniform(-0.5, 2.0, n)
    speed, target = rng.uniform(0, 6, n), rng.uniform(0.1, 5, n)
    rotor, before = rng.uniform(0, 8, n), rng.uniform(-1, 1, (n, 4))
    batch = rewards.reward_terms_batch(
        weights, previous, now, reached, failed, actions, clearance, speed, target, 0.1, rotor,
        before,
    )  # fmt: skip
    for b in range(n):
        single = rewards.reward_terms(
            weights,
            previous[b],
            now[b],
            bool(reached[b]),
            bool(failed[b]),
            actions[b],
            clearance[b],
            speed[b],
            target[b],
            0.1,
            rotor[b],
            before[b],
        )
        assert {name: batch[name][b] for name in single} == single


class _Scene(gym.Wrapper):
    """Resets into one hand-built scene: a 1 cm trunk 0.825 m ahead of the start."""

    def reset(self, *, seed=None, options=None):
        scene = {"trees": [[0.825, 0.0, 0.01, 10.0]], "start": [0, 0, 1.5], "goal": [20, 0, 1.5]}
        return self.env.reset(seed=seed, options=scene)


def test_tunnelling_and_the_ground_and_ceiling_within_a_step_match_the_single_env():
    """The three closed-form cases of tests/test_env.py, one per row, drag-free: through
    the thin trunk at 15 m/s (hover, level), a dip below the ground under full thrust, a
    hop over the ceiling without thrust; each ends its episode, and the batch equals the
    single envs bit for bit on that step."""
    vehicle = dataclasses.replace(DEFAULT.vehicle, drag=(0.0, 0.0, 0.0), radius=0.02)
    config = dataclasses.replace(DEFAULT, vehicle=vehicle)
    g, ceiling = vehicle.gravity, config.ceiling
    starts = [  # position, velocity
        ([0.0, 0.0, 1.5], [15.0, 0.0, 0.0]),
        ([0.0, 3.0, 0.025], [0.0, 0.0, -g / 20]),  # lowest 0.0127 m < radius 0.02 m
        ([0.0, -3.0, ceiling - 0.01], [0.0, 0.0, g / 20]),  # highest 2.3 mm over it
    ]

    def build() -> gym.Env:
        return _Scene(UAVForestEnv(config=config))

    reference, batched = DummyVecEnv([build] * 3), BatchedVecEnv([build] * 3)
    reference.reset()
    batched.reset()
    for index, (position, velocity) in enumerate(starts):
        state = np.concatenate([position, velocity, [0.0, 0.0, 0.0]])
        reference.envs[index].unwrapped._state = state.copy()
        batched._states[index] = state
    actions = np.array([[0, 0, 0, 0], [1, 0, 0, 0], [-1, 0, 0, 0]], dtype=np.float32)
    expected = reference.step(actions)
    _assert_same_step(expected, batched.step(actions), step=0)
    _, _, dones, infos = expected
    assert dones.all()
    assert infos[0]["collision"] and infos[1]["collision"]
    assert infos[2]["out_of_bounds"] and not infos[2]["collision"]
    assert infos[0]["clearance"] > 0.03 and infos[0]["min_clearance_step"] < 0.02
