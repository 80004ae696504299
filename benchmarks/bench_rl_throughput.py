"""Training throughput (env steps/s) of SAC and PPO through rl-zoo3 (prints a table).

Every case is built by rl-zoo3's own ``ExperimentManager`` from the shipped config
(``uav_nav_gym/zoo/{sac,ppo}.yml``) with some keys overridden, and trains with its
``model.learn``; the timed part follows an untimed warm-up (SAC: ``learning_starts``
random steps; PPO: one rollout and its update). Cases (``CASES``):

- ``raw``: the env's ``Dict`` observation, ``MultiInputPolicy`` (5,773 inputs flattened),
  rl-zoo3's ``DummyVecEnv``; SAC with SB3's defaults (1 env, one gradient step per env
  step), PPO with the shipped hyperparameters (64 envs x 64 steps);
- ``compact+extractor``: the same with ``CompactObservation`` + ``CompactLidarExtractor``;
- ``raw+batched``: the raw observation with the shipped config's vector env and schedule
  (``BatchedSteps``; SAC: 32 envs, one gradient step per 32 env steps);
- ``shipped``: the shipped config unchanged (compact + extractor + ``BatchedSteps``).

Cases of one algorithm run back to back, repeated in ``--rounds`` (interleaved).

Run: .venv/bin/python benchmarks/bench_rl_throughput.py [--algos sac,ppo] [--rounds 2]
     .venv/bin/python benchmarks/bench_rl_throughput.py --memory
"""

from __future__ import annotations

import argparse
import contextlib
import io
import statistics
import tempfile
import time
from typing import Any

import gymnasium as gym
import torch
import yaml

import uav_nav_gym  # noqa: F401  (registers the env)
from uav_nav_gym.wrappers import CompactObservation
from uav_nav_gym.zoo import config_path

ENV_ID = "UAVForest-v0"
RAW = {"env_wrapper": None}
UNBATCHED = {"vec_env_wrapper": None}
SB3_SAC_SCHEDULE = {"n_envs": 1, "train_freq": 1, "gradient_steps": 1}
PLAIN_POLICY = {
    "sac": "dict(net_arch=[256, 256])",
    "ppo": "dict(log_std_init=-1.0, net_arch=dict(pi=[128, 128], vf=[128, 128]))",
}
# Overrides of the shipped config per case (policy_kwargs filled in per algorithm).
CASES: dict[str, dict[str, dict[str, Any]]] = {
    "sac": {
        "raw": {**RAW, **UNBATCHED, **SB3_SAC_SCHEDULE, "policy_kwargs": None},
        "compact+extractor": {**UNBATCHED, **SB3_SAC_SCHEDULE},
        "raw+batched": {**RAW, "policy_kwargs": None},
        "shipped": {},
    },
    "ppo": {
        "raw": {**RAW, **UNBATCHED, "policy_kwargs": None},
        "compact+extractor": {**UNBATCHED},
        "raw+batched": {**RAW, "policy_kwargs": None},
        "shipped": {},
    },
}


def measure(algo: str, case: str, steps: int, threads: int) -> float:
    """Env steps/s of the timed part of one case (module docstring)."""
    from rl_zoo3.exp_manager import ExperimentManager

    overrides = dict(CASES[algo][case])
    if "policy_kwargs" in overrides:
        overrides["policy_kwargs"] = PLAIN_POLICY[algo]
    elif threads != 1:  # the extractor sets torch's threads (1 by default) when built
        shipped = yaml.safe_load(config_path(algo).read_text())[ENV_ID]["policy_kwargs"]
        extra = f", features_extractor_kwargs=dict(torch_threads={threads}))"
        overrides["policy_kwargs"] = shipped.rstrip()[:-1] + extra
    n_envs = overrides.get("n_envs")
    if algo == "sac":
        overrides["learning_starts"] = 256 if n_envs == 1 else 2048
        overrides["buffer_size"] = overrides["learning_starts"] + steps + 4096
    torch.set_num_threads(threads)
    with tempfile.TemporaryDirectory() as logs, contextlib.redirect_stdout(io.StringIO()):
        manager = ExperimentManager(
            argparse.Namespace(),
            algo,
            ENV_ID,
            logs,
            config=str(config_path(algo)),
            hyperparams=overrides,
            eval_freq=-1,
            seed=0,
            verbose=0,
            device="cpu",
        )
        model, _ = manager.setup_experiment()
        if algo == "sac":
            warm = model.learning_starts
        else:
            warm = model.n_steps * model.n_envs
            steps = max(warm, steps - steps % warm)
        model.learn(warm)
        start = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        elapsed = time.perf_counter() - start
        model.env.close()
    return steps / elapsed


def memory_table() -> None:
    """Bytes per stored sample in SB3's buffers, measured on the buffers' own arrays."""
    from stable_baselines3.common.buffers import DictReplayBuffer, DictRolloutBuffer

    size = 64
    print(
        f"{'observation':<12}{'obs bytes':>10}{'replay B/transition':>21}{'rollout B/sample':>18}"
        f"{'replay 1M':>11}{'fits 8 GB':>11}"
    )
    for form in ("raw", "compact"):
        env = gym.make(ENV_ID)
        if form == "compact":
            env = CompactObservation(env)
        space, actions = env.observation_space, env.action_space
        replay = DictReplayBuffer(size, space, actions, device="cpu")
        rollout = DictRolloutBuffer(size, space, actions, device="cpu")
        rollout.reset()
        arrays = [*replay.observations.values(), *replay.next_observations.values()]
        arrays += [replay.actions, replay.rewards, replay.dones, replay.timeouts]
        per_transition = sum(a.nbytes for a in arrays) / size
        arrays = [*rollout.observations.values(), rollout.actions, rollout.rewards]
        arrays += [rollout.returns, rollout.episode_starts, rollout.values, rollout.log_probs]
        arrays += [rollout.advantages]
        per_sample = sum(a.nbytes for a in arrays) / size
        obs_bytes = sum(a.nbytes for a in replay.observations.values()) / size
        print(
            f"{form:<12}{obs_bytes:>10,.0f}{per_transition:>21,.0f}{per_sample:>18,.0f}"
            f"{per_transition * 1e6 / 1e9:>9.1f} GB{8e9 / per_transition:>11,.0f}"
        )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algos", default="sac,ppo", help="comma separated: sac,ppo")
    parser.add_argument("--cases", default=",".join(CASES["sac"]), help="comma separated")
    parser.add_argument("--sac-steps", type=int, default=8192, help="timed SAC env steps")
    parser.add_argument(
        "--sac-default-steps", type=int, default=64, help="timed steps of 1-env SAC cases"
    )
    parser.add_argument("--ppo-steps", type=int, default=16384, help="timed PPO env steps")
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--threads", default="1", help="torch thread counts, e.g. 1,2")
    parser.add_argument("--memory", action="store_true", help="only the buffer memory table")
    args = parser.parse_args(argv)
    if args.memory:
        memory_table()
        return
    algos, cases = args.algos.split(","), args.cases.split(",")
    threads = [int(count) for count in args.threads.split(",")]
    for algo in algos:
        for case in cases:
            if algo not in CASES or case not in CASES[algo]:
                parser.error(f"unknown {algo} case {case!r}: choose from {list(CASES['sac'])}")
    results: dict[tuple[str, str, int], list[float]] = {}
    for _ in range(args.rounds):
        for algo in algos:
            for count in threads:
                for case in cases:
                    if algo == "ppo":
                        steps = args.ppo_steps
                    elif CASES[algo][case].get("n_envs") == 1:
                        steps = args.sac_default_steps
                    else:
                        steps = args.sac_steps
                    fps = measure(algo, case, steps, count)
                    results.setdefault((algo, case, count), []).append(fps)
                    print(f"  {algo:<5}{case:<20}threads {count}: {fps:10.1f} env steps/s")
    print(
        f"\n{'algorithm':<11}{'case':<20}{'threads':>8}{'env steps/s':>12}{'vs raw':>8}"
        "   (median of rounds)"
    )
    for (algo, case, count), values in results.items():
        raw = results.get((algo, "raw", count))
        ratio = f"{statistics.median(values) / statistics.median(raw):.1f}x" if raw else "-"
        print(f"{algo:<11}{case:<20}{count:>8}{statistics.median(values):>12.1f}{ratio:>8}")


if __name__ == "__main__":
    main()
