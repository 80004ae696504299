"""Env throughput: steps/s under two random-action workloads, one process (two tables).

The first table steps one env (raw and through ``gym.make``) under two workloads, each
named for what it is:

- ``gentle``: uniform random actions scaled by 0.05 on the three velocity commands and
  0.5 on the yaw rate, so the vehicle drifts slowly, episodes are long and resets rare
  (the workload of the env's >= 10,000 steps/s target: the cost of a step);
- ``sample``: ``env.action_space.sample()``, uniform on [-1, 1]^4: the vehicle crashes
  or leaves within some 30 steps, so resets (a new forest each) weigh in.

Actions are drawn before the timing. The four (workload, wrapper) runs take turns in
blocks (``--blocks``), so their ratios are measured under the same machine load; each
reports steps/s (resets included) by the wall clock and per CPU second of the process
(on a shared machine the wall clock also counts the time other processes held the
core), the episodes completed and their mean length.

The second table steps 64 envs together, through SB3's ``DummyVecEnv`` (one
``env.step`` each) and through :class:`uav_nav_gym.vec_env.BatchedVecEnv` (one compiled
call), on the same seeds and gentle actions, the two taking turns in blocks; its last row
is the 3D world (``forest3d``: ``BatchedVecEnv`` steps it with
:func:`uav_nav_gym.simulation3d.step3d_batch`). ``--only-vector`` prints this table alone.

The robustness table steps one default-preset env with gusts and every lidar fault on
against the nominal one, interleaved (target: >= 90% of nominal).

The 3D table steps ``UAVForest3D-v0`` (the ``forest3d`` preset: a 3D forest and a 2,880-beam
lidar at 5 m) beside ``UAVForest-v0`` (``default``) under the gentle workload, the two
taking turns in rounds (``--world3d-rounds`` of ``--world3d-steps`` each), step calls
only (a reset draws a new forest, which the 3D world certifies a route for: timed apart,
per reset); it prints the steps/s of each and their ratio (the issue's target: the 3D env
at >= 50% of the 2D one).

Run: .venv/bin/python benchmarks/bench_env.py
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

import uav_nav_gym  # noqa: F401
from uav_nav_gym.config import EnvConfig, SensorFaultConfig, WindConfig
from uav_nav_gym.config import preset as env_preset
from uav_nav_gym.env import UAVForestEnv, make_forest3d
from uav_nav_gym.vec_env import BatchedVecEnv

STEPS = 20_000
VECTOR_ENVS = 64
VECTOR_STEPS = 300
GENTLE_SCALE = np.array([0.05, 0.05, 0.05, 0.5], dtype=np.float32)
WORKLOADS = ("gentle", "sample")


def _actions(env: gym.Env, workload: str, count: int) -> np.ndarray:
    """(count, 4) float32 actions of ``workload`` (see the module docstring), seed 0."""
    if workload == "gentle":
        rng = np.random.default_rng(0)
        return (rng.uniform(-1, 1, (count, 4)) * GENTLE_SCALE).astype(np.float32)
    env.action_space.seed(0)
    return np.array([env.action_space.sample() for _ in range(count)], dtype=np.float32)


class _Run:
    """One env stepped through a fixed action sequence in blocks, timing the steps."""

    def __init__(self, env: gym.Env, workload: str, steps: int) -> None:
        self.env = env
        self.actions = _actions(env, workload, steps)
        self.done = 0
        self.elapsed = 0.0
        self.cpu = 0.0
        self.length = 0
        self.lengths: list[int] = []
        env.reset(seed=0)
        for action in self.actions[:200]:  # warm-up (JIT compilation, caches)
            *_, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        env.reset(seed=0)

    def block(self, count: int) -> None:
        env, lengths = self.env, self.lengths
        length = self.length
        actions = self.actions[self.done : self.done + count]
        started, started_cpu = time.perf_counter(), time.process_time()
        for action in actions:
            *_, terminated, truncated, _ = env.step(action)
            length += 1
            if terminated or truncated:
                env.reset()
                lengths.append(length)
                length = 0
        self.elapsed += time.perf_counter() - started
        self.cpu += time.process_time() - started_cpu
        self.length = length
        self.done += len(actions)

    def steps_per_s(self) -> float:
        """Steps per second of wall clock."""
        return self.done / self.elapsed

    def steps_per_cpu_s(self) -> float:
        """Steps per second of this process's CPU time (what a step costs on a shared core)."""
        return self.done / self.cpu

    def mean_length(self) -> str:
        if not self.lengths:
            return f"> {self.length}"
        return f"{np.mean(self.lengths):.1f}"


def _single(preset: str, steps: int, blocks: int) -> dict[tuple[str, str], _Run]:
    """The four (workload, wrapper) runs of ``preset``, interleaved block by block."""
    runs = {}
    for workload in WORKLOADS:
        runs[(workload, "raw")] = _Run(UAVForestEnv(preset=preset), workload, steps)
        wrapped = gym.make("UAVForest-v0", preset=preset)
        runs[(workload, "gym.make")] = _Run(wrapped, workload, steps // 2)
    order = list(runs)
    for block in range(blocks):
        for k in range(len(order)):
            run = runs[order[(block + k) % len(order)]]
            run.block(-(-len(run.actions) // blocks))
    return runs


def _vector_throughput(
    preset: str, n_envs: int, steps: int, blocks: int
) -> dict[str, tuple[float, float]]:
    """Env steps/s (summed over the envs) by the wall clock and per CPU second, of SB3's
    ``DummyVecEnv`` and of ``BatchedVecEnv`` over ``n_envs`` envs of ``preset``, the same
    gentle actions, the two taking turns in ``blocks`` blocks."""
    kinds: dict[str, type[VecEnv]] = {"dummy": DummyVecEnv, "batched": BatchedVecEnv}
    rng = np.random.default_rng(0)
    actions = (rng.uniform(-1, 1, (steps + 20, n_envs, 4)) * GENTLE_SCALE).astype(np.float32)
    envs = {}
    for name, kind in kinds.items():
        vec_env = kind([lambda: UAVForestEnv(preset=preset)] * n_envs)
        vec_env.seed(0)
        vec_env.reset()
        for action in actions[:20]:  # warm-up
            vec_env.step(action)
        envs[name] = vec_env
    wall = dict.fromkeys(kinds, 0.0)
    cpu = dict.fromkeys(kinds, 0.0)
    edges = np.linspace(20, steps + 20, blocks + 1).astype(int)
    for block in range(blocks):
        for k in range(len(kinds)):
            name = list(kinds)[(block + k) % len(kinds)]
            started, started_cpu = time.perf_counter(), time.process_time()
            for action in actions[edges[block] : edges[block + 1]]:
                envs[name].step(action)
            cpu[name] += time.process_time() - started_cpu
            wall[name] += time.perf_counter() - started
    return {name: (steps * n_envs / wall[name], steps * n_envs / cpu[name]) for name in kinds}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=STEPS, help="raw env steps per workload")
    parser.add_argument("--blocks", type=int, default=10, help="interleaved blocks per run")
    parser.add_argument("--vector-steps", type=int, default=VECTOR_STEPS)
    parser.add_argument("--vector-envs", type=int, default=VECTOR_ENVS)
    parser.add_argument("--presets", nargs="+", default=["sparse", "default", "dense"])
    parser.add_argument("--world3d-steps", type=int, default=WORLD3D_STEPS)
    parser.add_argument("--world3d-rounds", type=int, default=WORLD3D_ROUNDS)
    parser.add_argument(
        "--only-world3d", action="store_true", help="print the 3D table alone (fast)"
    )
    parser.add_argument(
        "--only-vector",
        action="store_true",
        help="print the DummyVecEnv / BatchedVecEnv table alone (--presets, then forest3d)",
    )
    args = parser.parse_args(argv)
    if args.only_world3d:
        _print_world3d_workload(args.world3d_steps, args.world3d_rounds)
        return
    if args.only_vector:
        _print_vector_table(args)
        return
    print(
        f"{'preset':<8} {'workload':<8} {'raw env steps/s':>16} {'raw steps/CPU-s':>16} "
        f"{'gym.make steps/s':>17} {'episodes':>9} {'mean length':>12}"
    )
    ratios, cpu_ratios = [], []
    for preset in args.presets:
        runs = _single(preset, args.steps, args.blocks)
        for workload in WORKLOADS:
            raw, wrapped = runs[(workload, "raw")], runs[(workload, "gym.make")]
            print(
                f"{preset:<8} {workload:<8} {raw.steps_per_s():>16,.0f} "
                f"{raw.steps_per_cpu_s():>16,.0f} {wrapped.steps_per_s():>17,.0f} "
                f"{len(raw.lengths):>9} {raw.mean_length():>12}"
            )
        sample, gentle = runs[("sample", "raw")], runs[("gentle", "raw")]
        ratios.append(sample.steps_per_s() / gentle.steps_per_s())
        cpu_ratios.append(sample.steps_per_cpu_s() / gentle.steps_per_cpu_s())
    print(
        f"(gentle: uniform random actions x ({', '.join(f'{v:g}' for v in GENTLE_SCALE)}); sample: "
        f"action_space.sample(); raw {args.steps:,} steps per workload, gym.make half that, "
        f"interleaved in {args.blocks} blocks; episodes and mean length of the raw runs; "
        f"sample/gentle steps/s {min(ratios):.2f}-{max(ratios):.2f} (per CPU-s "
        f"{min(cpu_ratios):.2f}-{max(cpu_ratios):.2f}); one process; target "
        "10,000 (gentle))"
    )
    print()
    _print_vector_table(args)
    print()
    _print_robust_workload()
    print()
    _print_world3d_workload(args.world3d_steps, args.world3d_rounds)


def _print_vector_table(args: argparse.Namespace) -> None:
    """The DummyVecEnv / BatchedVecEnv table: ``args.presets`` (2D), then ``forest3d``."""
    print(
        f"{'preset':<8} {'DummyVecEnv steps/s':>20} {'BatchedVecEnv steps/s':>22} {'ratio':>6} "
        f"{'per CPU-s':>18} {'CPU ratio':>10}"
    )
    for preset in [*args.presets, "forest3d"]:
        rates = _vector_throughput(preset, args.vector_envs, args.vector_steps, args.blocks)
        (dummy, dummy_cpu), (batched, batched_cpu) = rates["dummy"], rates["batched"]
        print(
            f"{preset:<8} {dummy:>20,.0f} {batched:>22,.0f} {batched / dummy:>5.1f}x "
            f"{dummy_cpu:>8,.0f} vs {batched_cpu:>6,.0f} {batched_cpu / dummy_cpu:>9.1f}x"
        )
    print(
        f"({args.vector_envs} envs stepped together, {args.vector_steps} steps each, gentle "
        f"random actions, the two interleaved in {args.blocks} blocks; one process; "
        "forest3d: the 3D world)"
    )


# --- robustness workload: wind (mean + OU gusts) and sensor faults against nominal ---
ROBUST_ROUNDS = 10
ROBUST_STEPS = 20_000


def _robust_config(max_range_scale: tuple[float, float] = (0.7, 0.9)) -> EnvConfig:
    """The default preset with gusts and every lidar fault on. The gusts have zero mean:
    a steady 2 m/s wind would carry the gently flown vehicle into the forest, where every
    scan meets more trunks than at hover near the start, so the comparison would time a
    different flight rather than the cost of the options (the mean only adds a constant).
    A lower lidar range makes each scan cheaper (fewer trunks in reach), so the workload is
    also timed at the full range."""
    return dataclasses.replace(
        env_preset("default"),
        wind=WindConfig(gust_std=(0.5, 0.5, 0.25)),
        sensor_faults=SensorFaultConfig(
            max_range_scale=max_range_scale, dead_sector=0.8, clutter_probability=0.01
        ),
    )


def _step_throughput(env: UAVForestEnv, actions: np.ndarray) -> tuple[float, int]:
    """Steps/s of ``env.step`` alone (resets excluded: wind makes gentle random flight
    crash more often, and a reset costs a forest generation, not a step)."""
    elapsed, resets = 0.0, 0
    for action in actions:
        started = time.perf_counter()
        *_, terminated, truncated, _ = env.step(action)
        elapsed += time.perf_counter() - started
        if terminated or truncated:
            env.reset()
            resets += 1
    return len(actions) / elapsed, resets


def _print_robust_workload() -> None:
    envs = {
        "nominal": UAVForestEnv(preset="default"),
        "wind+faults": UAVForestEnv(config=_robust_config()),
        "  at full range": UAVForestEnv(config=_robust_config((1.0, 1.0))),
    }
    rng = np.random.default_rng(0)
    per_round = ROBUST_STEPS // ROBUST_ROUNDS
    actions = (rng.uniform(-1, 1, (per_round, 4)) * [0.05, 0.05, 0.05, 0.5]).astype(np.float32)
    rates: dict[str, list[float]] = {name: [] for name in envs}
    resets = dict.fromkeys(envs, 0)
    for env in envs.values():
        env.reset(seed=0)
        _step_throughput(env, actions[:200])  # warm-up (JIT compilation, caches)
    for _ in range(ROBUST_ROUNDS):  # interleaved, so both see the same machine load
        for name, env in envs.items():
            rate, count = _step_throughput(env, actions)
            rates[name].append(rate)
            resets[name] += count
    nominal = np.array(rates["nominal"])
    print(f"{'default preset':<16} {'env.step steps/s':>17} {'/ nominal':>10} {'resets':>7}")
    for name in envs:
        ratio = np.median(np.array(rates[name]) / nominal)
        print(f"{name:<16} {np.median(rates[name]):>17,.0f} {ratio:>10.1%} {resets[name]:>7}")
    print(
        f"(medians over {ROBUST_ROUNDS} interleaved rounds of {per_round:,} steps of the "
        "per-round ratio; step calls only; target >= 90%)"
    )


# --- the 3D world against the 2D one ---
WORLD3D_ROUNDS = 5
WORLD3D_STEPS = 1_000


def _print_world3d_workload(steps: int, rounds: int) -> None:
    envs = {"UAVForest-v0": UAVForestEnv(preset="default"), "UAVForest3D-v0": make_forest3d()}
    rng = np.random.default_rng(0)
    actions = (rng.uniform(-1, 1, (steps, 4)) * GENTLE_SCALE).astype(np.float32)
    rates: dict[str, list[float]] = {name: [] for name in envs}
    resets = dict.fromkeys(envs, 0)
    reset_time = dict.fromkeys(envs, 0.0)
    for name, env in envs.items():
        env.reset(seed=0)
        _step_throughput(env, actions[:200])  # warm-up (JIT compilation, caches)
        started = time.perf_counter()
        for seed in range(3):
            env.reset(seed=seed)
        reset_time[name] = (time.perf_counter() - started) / 3
        env.reset(seed=0)
    for _ in range(rounds):  # interleaved, so both see the same machine load
        for name, env in envs.items():
            rate, count = _step_throughput(env, actions)
            rates[name].append(rate)
            resets[name] += count
    flat = np.array(rates["UAVForest-v0"])
    print(
        f"{'env':<16} {'env.step steps/s':>17} {'/ UAVForest-v0':>15} {'resets':>7} {'ms/reset':>9}"
    )
    for name in envs:
        ratio = np.median(np.array(rates[name]) / flat)
        print(
            f"{name:<16} {np.median(rates[name]):>17,.0f} {ratio:>15.1%} {resets[name]:>7} "
            f"{1e3 * reset_time[name]:>9,.1f}"
        )
    print(
        f"(medians over {rounds} interleaved rounds of {steps:,} gentle steps of the per-round "
        "ratio; step calls only, resets timed apart (mean of seeds 0-2); target >= 50%)"
    )


if __name__ == "__main__":
    main()
