"""PPO training throughput end to end: env steps/s of ``model.learn`` (prints a table).

Each row builds the training envs and the PPO of ``train.ppo`` with the ``full`` preset's
hyperparameters (network, batch, epochs, the encoded rollout buffer) and a 4,096-sample
rollout, runs one warm-up rollout + update (JIT compilation, process start-up), then
times ``--rollouts`` more rollouts *including* their PPO updates, so the figure is what a
training run sees; it also splits the time per sample into collecting the rollout (env
steps plus the policy's forward pass) and the PPO update. A first row times the bare env
(random gentle actions, one process) for reference.

Run: .venv/bin/python benchmarks/bench_training.py [--rollouts 3]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import torch

from train.envs import make_training_vec_env, training_config
from train.hyperparameters import PpoHyperparameters, preset
from train.ppo import build_model
from uav_nav_gym.env import UAVForestEnv

ROLLOUT = 4_096
SETTINGS: tuple[tuple[str, int], ...] = (
    ("batched", 64),  # the full preset
    ("batched", 128),
    ("dummy", 64),
    ("subproc", 8),
)


def env_only(steps: int = 5_000) -> float:
    """Bare env steps/s, one process, gentle random actions on the default preset."""
    env = UAVForestEnv(preset="default")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = (rng.uniform(-1, 1, (steps + 200, 4)) * [0.05, 0.05, 0.05, 0.5]).astype(np.float32)
    started = 0.0
    for i, action in enumerate(actions):
        if i == 200:
            started = time.perf_counter()
        *_, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - started)


def training_throughput(hp: PpoHyperparameters, rollouts: int) -> tuple[float, float, float]:
    """(env steps/s, collect us/sample, update us/sample) of ``learn`` over ``rollouts``
    rollouts after one warm-up rollout."""
    torch.set_num_threads(hp.torch_threads)
    config = training_config(hp)
    vec_env = make_training_vec_env(hp, config)
    model = build_model(hp, vec_env, config, None)
    model.learn(ROLLOUT)  # warm-up
    spent = {"collect_rollouts": 0.0, "train": 0.0}
    for name in spent:
        method = getattr(model, name)

        def timed(*args: object, _method=method, _name=name, **kwargs: object) -> object:
            begun = time.perf_counter()
            result = _method(*args, **kwargs)
            spent[_name] += time.perf_counter() - begun
            return result

        setattr(model, name, timed)
    started = time.perf_counter()
    model.learn(rollouts * ROLLOUT, reset_num_timesteps=False)
    elapsed = time.perf_counter() - started
    vec_env.close()
    samples = rollouts * ROLLOUT
    return (
        samples / elapsed,
        spent["collect_rollouts"] / samples * 1e6,
        spent["train"] / samples * 1e6,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--rollouts", type=int, default=3, help="timed rollouts per row")
    args = parser.parse_args()
    base = preset("full")
    rows = [("env only (no learning)", 1, (env_only(), math.nan, math.nan))]
    for kind, num_envs in SETTINGS:
        hp = base.replace(vec_env=kind, num_envs=num_envs, n_steps=ROLLOUT // num_envs)
        rows.append((f"{kind} + PPO", num_envs, training_throughput(hp, args.rollouts)))
    print(f"{'setting':<24} {'envs':>5} {'env steps/s':>12} {'collect us':>11} {'update us':>10}")
    for name, num_envs, (rate, collect, update) in rows:
        split = (
            f"{collect:>11.1f} {update:>10.1f}"
            if math.isfinite(collect)
            else f"{'-':>11} {'-':>10}"
        )
        print(f"{name:<24} {num_envs:>5} {rate:>12,.0f} {split}")
    print(
        f"(default preset, {ROLLOUT:,}-sample rollouts, batch {base.batch_size}, "
        f"{base.n_epochs} epochs, torch threads {base.torch_threads}, {args.rollouts} timed "
        "rollouts after one warm-up; includes the PPO updates; collect/update = time per "
        "sample spent collecting the rollout / in the PPO update)"
    )


if __name__ == "__main__":
    main()
