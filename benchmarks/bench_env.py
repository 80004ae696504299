"""Env throughput: steps/s with random actions, one process (prints two tables).

The first table steps one env (raw and through ``gym.make``); the second steps 64 envs
together, through SB3's ``DummyVecEnv`` (one ``env.step`` each) and through
:class:`uav_nav_gym.vec_env.BatchedVecEnv` (one compiled call), on the same seeds and
actions.

Run: .venv/bin/python benchmarks/bench_env.py
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

import uav_nav_gym  # noqa: F401
from uav_nav_gym.env import UAVForestEnv
from uav_nav_gym.vec_env import BatchedVecEnv

STEPS = 20_000
VECTOR_ENVS = 64
VECTOR_STEPS = 300


def _throughput(env: gym.Env, steps: int) -> tuple[float, int]:
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    # Gentle random actions: the vehicle keeps flying, so resets do not dominate.
    actions = (rng.uniform(-1, 1, (steps, 4)) * [0.05, 0.05, 0.05, 0.5]).astype(np.float32)
    for action in actions[:200]:  # warm-up (JIT compilation, caches)
        *_, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    resets = 0
    started = time.perf_counter()
    for action in actions:
        *_, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
            resets += 1
    return steps / (time.perf_counter() - started), resets


def _vector_throughput(kind: type[VecEnv], preset: str) -> float:
    """Env steps/s (summed over the envs) of ``kind`` over VECTOR_ENVS envs of ``preset``."""
    vec_env = kind([lambda: UAVForestEnv(preset=preset)] * VECTOR_ENVS)
    vec_env.seed(0)
    vec_env.reset()
    rng = np.random.default_rng(0)
    scale = np.array([0.05, 0.05, 0.05, 0.5])
    actions = (rng.uniform(-1, 1, (VECTOR_STEPS + 20, VECTOR_ENVS, 4)) * scale).astype(np.float32)
    for action in actions[:20]:  # warm-up
        vec_env.step(action)
    started = time.perf_counter()
    for action in actions[20:]:
        vec_env.step(action)
    return VECTOR_STEPS * VECTOR_ENVS / (time.perf_counter() - started)


def main() -> None:
    rows = []
    for preset in ("sparse", "default", "dense"):
        raw, resets = _throughput(UAVForestEnv(preset=preset), STEPS)
        wrapped, _ = _throughput(gym.make("UAVForest-v0", preset=preset), STEPS // 2)
        rows.append((preset, raw, wrapped, resets))
    print(f"{'preset':<8} {'raw env steps/s':>16} {'gym.make steps/s':>17} {'resets':>7}")
    for preset, raw, wrapped, resets in rows:
        print(f"{preset:<8} {raw:>16,.0f} {wrapped:>17,.0f} {resets:>7}")
    print(f"(random actions, default 1,440-ray lidar, {STEPS:,} steps, one process; target 10,000)")
    print()
    print(f"{'preset':<8} {'DummyVecEnv steps/s':>20} {'BatchedVecEnv steps/s':>22} {'ratio':>6}")
    for preset in ("sparse", "default", "dense"):
        dummy = _vector_throughput(DummyVecEnv, preset)
        batched = _vector_throughput(BatchedVecEnv, preset)
        print(f"{preset:<8} {dummy:>20,.0f} {batched:>22,.0f} {batched / dummy:>5.1f}x")
    print(f"({VECTOR_ENVS} envs stepped together, {VECTOR_STEPS} steps each, one process)")


if __name__ == "__main__":
    main()
