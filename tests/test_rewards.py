"""The action-rate reward term against its closed form, in the env and the batched env."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from uav_nav_gym.config import EnvConfig, RewardConfig
from uav_nav_gym.env import UAVForestEnv
from uav_nav_gym.vec_env import BatchedVecEnv

EMPTY = {"trees": np.zeros((0, 4)), "start": [0.0, 0.0, 2.0], "goal": [25.0, 0.0, 2.0]}
WEIGHT = 0.7
# A hand-made sequence: a step from hover, holds, reversals, and entries beyond [-1, 1]
# that the env clips before the change is taken.
ACTIONS = np.array(
    [
        [0.2, 0.0, 0.0, 0.0],
        [0.2, 0.0, 0.0, 0.0],
        [0.1, 0.3, -0.2, 0.5],
        [-0.1, -0.3, 0.2, -0.5],
        [1.5, 0.0, -2.0, 0.0],
        [1.0, 0.0, -1.0, 0.0],
        [0.0, 0.0, 0.0, 0.0],
    ],
    dtype=np.float32,
)


def _closed_form(actions: np.ndarray, weight: float) -> np.ndarray:
    """-w |a_t - a_(t-1)|^2 per step, a_(-1) = 0, on the clipped float64 actions."""
    clipped = np.clip(actions.astype(np.float64), -1.0, 1.0)
    previous = np.vstack([np.zeros((1, 4)), clipped[:-1]])
    return -weight * ((clipped - previous) ** 2).sum(axis=1)


def _terms(env: UAVForestEnv, actions: np.ndarray) -> tuple[list[float], list[float]]:
    rates, totals = [], []
    for action in actions:
        _, reward, terminated, truncated, info = env.step(action)
        assert not (terminated or truncated)
        rates.append(info["reward_action_rate"])
        totals.append(reward - sum(v for k, v in info.items() if k.startswith("reward_")))
    return rates, totals


def test_the_action_rate_term_is_the_closed_form_for_a_hand_made_sequence():
    env = UAVForestEnv(config=EnvConfig(reward=RewardConfig(action_rate=WEIGHT)))
    _, reset_info = env.reset(seed=0, options=EMPTY)
    assert reset_info["reward_action_rate"] == 0.0
    rates, residuals = _terms(env, ACTIONS)
    expected = _closed_form(ACTIONS, WEIGHT)
    # By hand for the first three: 0.04, 0, 0.01 + 0.09 + 0.04 + 0.25 = 0.39 (times -w).
    np.testing.assert_allclose(expected[:3], [-0.028, 0.0, -0.273], rtol=1e-6)
    np.testing.assert_allclose(rates, expected, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(residuals, 0.0, atol=1e-12)  # the reward includes it
    assert rates[5] == pytest.approx(0.0, abs=1e-15)  # the clipped [1.5, ., -2] is [1, ., -1]


def test_each_episode_starts_again_from_hover():
    env = UAVForestEnv(config=EnvConfig(reward=RewardConfig(action_rate=WEIGHT)))
    for seed in (0, 1):
        env.reset(seed=seed, options=EMPTY)
        rates, _ = _terms(env, ACTIONS[2:4])
        np.testing.assert_allclose(rates, _closed_form(ACTIONS[2:4], WEIGHT), rtol=1e-12)


def test_an_action_array_changed_by_the_caller_after_the_step_does_not_change_the_term():
    # A policy may reuse one float64 buffer for its actions: the term must compare the
    # actions as given, not the buffer's later contents.
    env = UAVForestEnv(config=EnvConfig(reward=RewardConfig(action_rate=1.0)))
    env.reset(seed=0, options=EMPTY)
    buffer = np.zeros(4)
    rates = []
    for action in ACTIONS[:4].astype(np.float64):
        buffer[:] = action
        rates.append(env.step(buffer)[4]["reward_action_rate"])
    np.testing.assert_allclose(rates, _closed_form(ACTIONS[:4], 1.0), rtol=1e-12)


def test_weight_zero_leaves_every_reward_of_the_env_unchanged():
    # The default weight 0: rewards equal the sum of the other terms exactly, and a
    # weighted env's rewards differ from them by exactly its term.
    rng = np.random.default_rng(2)
    actions = rng.uniform(-0.3, 0.3, (200, 4)).astype(np.float32)
    runs = []
    for weight in (0.0, 0.3):
        env = UAVForestEnv(config=EnvConfig(reward=RewardConfig(action_rate=weight)))
        env.reset(seed=5)
        run = []
        for action in actions:
            _, reward, terminated, truncated, info = env.step(action)
            others = sum(
                v for k, v in info.items() if k.startswith("reward_") and k != "reward_action_rate"
            )
            run.append((reward, others, info["reward_action_rate"]))
            if terminated or truncated:
                break
        runs.append(run)
    assert len(runs[0]) == len(runs[1]) > 20
    for (plain, plain_others, zero), (weighted, others, term) in zip(*runs, strict=True):
        assert zero == 0.0 and plain == plain_others
        assert others == plain_others
        assert weighted == pytest.approx(plain + term, abs=1e-12)
    assert sum(term for *_, term in runs[1]) < 0.0


def test_the_batched_env_gives_the_same_term_row_by_row_across_resets():
    config = EnvConfig(reward=RewardConfig(action_rate=WEIGHT))

    def build() -> UAVForestEnv:
        return UAVForestEnv(config=config)

    reference, batched = DummyVecEnv([build] * 3), BatchedVecEnv([build] * 3)
    reference.seed(4)
    batched.seed(4)
    reference.reset()
    batched.reset()
    rng = np.random.default_rng(9)
    resets = 0
    for _ in range(300):
        actions = rng.uniform(-0.8, 0.8, (3, 4)).astype(np.float32)
        _, rewards_a, dones, infos_a = reference.step(actions)
        _, rewards_b, _, infos_b = batched.step(actions)
        assert np.array_equal(rewards_a, rewards_b)
        for info_a, info_b in zip(infos_a, infos_b, strict=True):
            assert info_a["reward_action_rate"] == info_b["reward_action_rate"]
        resets += int(dones.sum())
    assert resets >= 3, "the comparison must cover a reset (the term restarts from hover)"
