"""PPO training throughput end to end: env steps/s of ``model.learn``, today's pipeline
against the one before issue 13, in the same run (prints a table).

Each pipeline builds the training envs and the PPO of ``train.ppo`` with the ``full``
preset's hyperparameters (64 batched envs, network, batch 1,024, 3 epochs, the encoded
rollout buffer) and a 4,096-sample rollout, runs one warm-up rollout + update (JIT
compilation), then times ``--rollouts`` rollouts *including* their PPO updates, so the
figure is what a training run sees. The two pipelines take turns, ``--rounds`` times
(interleaved, so both see the same machine load), and the table gives each one's median:

- ``legacy``: the pipeline before issue 13: ``build_model(..., legacy=True)`` (SB3's
  ``PPO.collect_rollouts`` on the raw ``Dict`` observations, full info dicts, SB3's
  default per-tensor Adam loop, torch on one thread throughout), with the world of that
  time swapped in while it runs (:func:`legacy_world`: the forest route check by
  ``scipy.ndimage.label`` and a numpy disk stencil, about four times today's cost, and
  the batched env's rows stepped on one numba thread);
- ``encoded``: the default, :class:`train.rollout.EncodedPPO` (each observation encoded
  once, infos only at episode ends, fused Adam, no distribution argument checks, the
  update on ``update_threads`` torch threads) with today's world (compiled route check
  ``uav_nav_gym.world._connected`` / ``_stamp_kernel``, the batched env's rows over
  numba's threads).

Columns: env steps/s (wall clock), CPU us per sample (this process's CPU time: a loaded
machine inflates wall time more than CPU time), and the wall time per sample spent
collecting the rollout (env steps plus the policy's forward pass) and in the PPO update.
A first row times the bare env (random gentle actions, one process) for reference;
``--all`` adds the other vec-env settings with the default pipeline.

Run: .venv/bin/python benchmarks/bench_training.py [--rounds 3] [--rollouts 2] [--all]
"""

from __future__ import annotations

import argparse
import contextlib
import math
import statistics
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numba
import numpy as np
import torch
from scipy import ndimage
from stable_baselines3 import PPO

from train.envs import make_training_vec_env, training_config
from train.hyperparameters import PpoHyperparameters, preset
from train.ppo import build_model
from uav_nav_gym import world
from uav_nav_gym.env import UAVForestEnv

ROLLOUT = 4_096
OTHER_SETTINGS: tuple[tuple[str, int], ...] = (("batched", 128), ("dummy", 64), ("subproc", 8))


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


def _stamp_disks_numpy(
    free: np.ndarray, centres: np.ndarray, radii: np.ndarray, x_low: float, y_low: float, h: float
) -> None:
    """``world._stamp_disks`` before issue 13: one (N, k, k) numpy stencil."""
    nx, ny = free.shape
    k = math.ceil(2 * radii.max() / h) + 2
    i0 = np.floor((centres[:, 0] - radii - x_low) / h).astype(np.int64)
    j0 = np.floor((centres[:, 1] - radii - y_low) / h).astype(np.int64)
    offsets = np.arange(k)
    ii = i0[:, None] + offsets[None, :]
    jj = j0[:, None] + offsets[None, :]
    dx = x_low + (ii + 0.5) * h - centres[:, 0:1]
    dy = y_low + (jj + 0.5) * h - centres[:, 1:2]
    inside = dx[:, :, None] ** 2 + dy[:, None, :] ** 2 <= (radii**2)[:, None, None]
    valid_i = (ii >= 0) & (ii < nx)
    valid_j = (jj >= 0) & (jj < ny)
    mask = inside & valid_i[:, :, None] & valid_j[:, None, :]
    n_idx, a_idx, b_idx = np.nonzero(mask)
    free[ii[n_idx, a_idx], jj[n_idx, b_idx]] = False


def _connected_scipy(free: np.ndarray, si: int, sj: int, gi: int, gj: int) -> bool:
    """``world._connected`` before issue 13: label the whole grid, compare the labels."""
    if not (free[si, sj] and free[gi, gj]):
        return False
    labels, _ = ndimage.label(free, structure=np.ones((3, 3), dtype=bool))
    return bool(labels[si, sj] == labels[gi, gj])


@contextlib.contextmanager
def legacy_world() -> Iterator[None]:
    """Within the block, forests are checked for a route as before issue 13, and the
    batched env steps its rows on one thread, as it did then."""
    saved = world._stamp_disks, world._connected
    threads = numba.get_num_threads()
    world._stamp_disks, world._connected = _stamp_disks_numpy, _connected_scipy
    numba.set_num_threads(1)
    try:
        yield
    finally:
        world._stamp_disks, world._connected = saved
        numba.set_num_threads(threads)


@dataclass
class Timing:
    """One timed block: samples, wall and CPU seconds, and the wall seconds in each phase."""

    samples: int
    wall: float
    cpu: float
    collect: float
    update: float

    @property
    def rate(self) -> float:
        return self.samples / self.wall


class Pipeline:
    """A warmed-up PPO on its own envs whose ``learn`` can be timed block by block."""

    def __init__(self, hp: PpoHyperparameters, legacy: bool) -> None:
        torch.set_num_threads(hp.torch_threads)
        self.legacy = legacy
        config = training_config(hp)
        self.vec_env = make_training_vec_env(hp, config)
        self.model: PPO = build_model(hp, self.vec_env, config, None, legacy=legacy)
        with self._world():
            self.model.learn(ROLLOUT)  # warm-up: JIT compilation, first resets
        self.spent = {"collect_rollouts": 0.0, "train": 0.0}
        for name in self.spent:
            method = getattr(self.model, name)

            def timed(*args: object, _method=method, _name=name, **kwargs: object) -> object:
                begun = time.perf_counter()
                result = _method(*args, **kwargs)
                self.spent[_name] += time.perf_counter() - begun
                return result

            setattr(self.model, name, timed)

    def _world(self) -> contextlib.AbstractContextManager[None]:
        return legacy_world() if self.legacy else contextlib.nullcontext()

    def time(self, rollouts: int) -> Timing:
        """Trains ``rollouts`` more rollouts (with their updates) and times them."""
        self.spent = dict.fromkeys(self.spent, 0.0)
        with self._world():
            wall, cpu = time.perf_counter(), time.process_time()
            self.model.learn(rollouts * ROLLOUT, reset_num_timesteps=False)
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        return Timing(
            rollouts * ROLLOUT, wall, cpu, self.spent["collect_rollouts"], self.spent["train"]
        )


def _median_row(name: str, envs: int, timings: list[Timing]) -> str:
    def us(seconds: float, timing: Timing) -> float:
        return seconds / timing.samples * 1e6

    rate = statistics.median(t.rate for t in timings)
    cpu = statistics.median(us(t.cpu, t) for t in timings)
    collect = statistics.median(us(t.collect, t) for t in timings)
    update = statistics.median(us(t.update, t) for t in timings)
    return f"{name:<26} {envs:>5} {rate:>12,.0f} {cpu:>8.1f} {collect:>11.1f} {update:>10.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds per pipeline")
    parser.add_argument("--rollouts", type=int, default=2, help="timed rollouts per round")
    parser.add_argument("--all", action="store_true", help="also time the other vec envs")
    args = parser.parse_args()
    base = preset("full")
    hp = base.replace(n_steps=ROLLOUT // base.num_envs)
    pipelines = {"legacy": Pipeline(hp, legacy=True), "encoded": Pipeline(hp, legacy=False)}
    timings: dict[str, list[Timing]] = {name: [] for name in pipelines}
    for _ in range(args.rounds):
        for name, pipeline in pipelines.items():
            timings[name].append(pipeline.time(args.rollouts))
    for pipeline in pipelines.values():
        pipeline.vec_env.close()
    header = (
        f"{'setting':<26} {'envs':>5} {'env steps/s':>12} {'CPU us':>8} {'collect us':>11} "
        f"{'update us':>10}"
    )
    lines = [header, f"{'env only (no learning)':<26} {1:>5} {env_only():>12,.0f}"]
    lines += [_median_row(f"batched + PPO, {n}", base.num_envs, t) for n, t in timings.items()]
    if args.all:
        for kind, num_envs in OTHER_SETTINGS:
            other = Pipeline(base.replace(vec_env=kind, num_envs=num_envs,
                                          n_steps=ROLLOUT // num_envs), legacy=False)  # fmt: skip
            lines.append(_median_row(f"{kind} + PPO, encoded", num_envs, [other.time(2)]))
            other.vec_env.close()
    old, new = timings["legacy"], timings["encoded"]
    per_round = [b.rate / a.rate for a, b in zip(old, new, strict=True)]
    cpu_ratio = statistics.median(a.cpu / a.samples for a in old) / statistics.median(
        b.cpu / b.samples for b in new
    )
    print("\n".join(lines))
    speedup = statistics.median(t.rate for t in new) / statistics.median(t.rate for t in old)
    print(
        f"encoded / legacy: {speedup:.2f}x "
        f"env steps/s (per round: {', '.join(f'{r:.2f}' for r in per_round)}), "
        f"{cpu_ratio:.2f}x fewer CPU us per sample"
    )
    print(
        f"(default preset, {ROLLOUT:,}-sample rollouts, batch {base.batch_size}, "
        f"{base.n_epochs} epochs, torch threads {base.torch_threads} collecting / "
        f"{base.update_threads} updating (legacy: 1 / 1); medians of "
        f"{args.rounds} interleaved rounds of {args.rollouts} rollouts after one warm-up, "
        "PPO updates included; collect/update = wall time per sample collecting the "
        "rollout / in the PPO update)"
    )
    assert all(math.isfinite(r) for r in per_round)


if __name__ == "__main__":
    main()
