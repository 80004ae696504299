"""What the MPC's safe speed costs per decision, beside the MPC without it and, optionally,
beside another checkout (the previous commit), in one run.

Run: .venv/bin/python benchmarks/bench_safe_speed.py [--against PATH] [--speed 4]
     [--density 0.1] [--seeds 1000-1002] [--rounds 3]

Each round flies the same forests (tuning seeds by default) once per variant, the variants
taking turns so that all see the same machine load: this checkout's MPC with
``safe_speed`` on (the default), the same with it off, and, with ``--against``, the MPC of
the checkout at PATH (a child process with ``PYTHONPATH=PATH``; its defaults, whatever they
are). Every decision's CPU time (``time.process_time`` around ``act``: map update, path
search, safe speed, SLSQP; CPU rather than wall time, so that a busy or shared machine
moves the figures less) is collected, and the table gives the median and the 99th
percentile over all rounds, with the median's ratio to the first variant, and the share of
the episodes that reached the goal (the variants fly different trajectories, so their
decisions are different problems on the same forests: the figure is the cost of flying
that pilot, not of one call). The safe speed's own computation is also timed alone.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _seeds(text: str) -> list[int]:
    first, _, last = text.partition("-")
    return list(range(int(first), int(last or first) + 1))


def fly(
    speed: float, density: float, seeds: list[int], options: dict, max_steps: int | None = None
) -> dict:
    """Fly the MPC on the cells' forests; every decision time [s] and the successes."""
    from evaluation.cells import Cell
    from planners import make_policy
    from uav_nav_gym.env import UAVForestEnv

    env = UAVForestEnv(config=Cell("default", speed, density, named_axes=True).config())
    policy = make_policy("mpc", env.vehicle_spec, **options)
    decisions: list[float] = []
    safe: list[float] = []
    successes = 0
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        policy.reset(seed)
        done = False
        info: dict = {}
        steps = 0
        while not done and (max_steps is None or steps < max_steps):
            steps += 1
            started = time.process_time()
            action = policy.act(obs)
            decisions.append(time.process_time() - started)
            if getattr(policy, "safe_speed", False) and hasattr(policy, "_safe_speed"):
                started = time.process_time()
                policy._safe_speed(
                    np.asarray(obs["position"], dtype=np.float64),
                    np.asarray(obs["velocity"], dtype=np.float64),
                    None,
                    policy.diagnostics["occupied"],
                )
                safe.append(time.process_time() - started)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        successes += bool(info.get("is_success"))
    return {"decisions": decisions, "safe": safe, "successes": successes, "episodes": len(seeds)}


def _child(args: argparse.Namespace) -> None:
    options = json.loads(args.options)
    print(json.dumps(fly(args.speed, args.density, _seeds(args.seeds), options, args.max_steps)))


def _run_child(path: Path, args: argparse.Namespace, options: dict) -> dict:
    env = dict(os.environ, PYTHONPATH=str(path), OPENBLAS_NUM_THREADS="1")
    command = [
        sys.executable,
        str(ROOT / "benchmarks" / "bench_safe_speed.py"),
        "--child",
        "--speed",
        str(args.speed),
        "--density",
        str(args.density),
        "--seeds",
        args.seeds,
        "--options",
        json.dumps(options),
    ]
    if args.max_steps is not None:
        command += ["--max-steps", str(args.max_steps)]
    out = subprocess.run(command, env=env, cwd=path, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", type=Path, default=None, help="another checkout")
    parser.add_argument("--speed", type=float, default=4.0)
    parser.add_argument("--density", type=float, default=0.1)
    parser.add_argument("--seeds", default="1000-1002", help="first-last (tuning seeds)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--max-steps", type=int, default=None, help="end episodes early (smoke)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--options", default="{}", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _child(args)
        return
    variants: list[tuple[str, Path, dict]] = [
        ("MPC, safe speed (this checkout)", ROOT, {}),
        ("MPC, safe_speed=False (this checkout)", ROOT, {"safe_speed": False}),
    ]
    if args.against is not None:
        variants.append((f"MPC ({args.against})", args.against.resolve(), {}))
    results: dict[str, dict] = {
        name: {"decisions": [], "safe": [], "ok": 0, "n": 0} for name, *_ in variants
    }
    for round_ in range(args.rounds):
        for name, path, options in variants:
            got = _run_child(path, args, options)
            entry = results[name]
            entry["decisions"] += got["decisions"]
            entry["safe"] += got["safe"]
            entry["ok"] += got["successes"]
            entry["n"] += got["episodes"]
        print(f"round {round_ + 1}/{args.rounds} done", file=sys.stderr)
    print(
        f"MPC decision time, {args.speed:g} m/s, {args.density:g} trees/m^2, seeds {args.seeds},"
        f" {args.rounds} rounds (CPU time per decision)"
    )
    header = (
        f"{'variant':<52} {'median ms':>10} {'p99 ms':>8} {'ratio':>6} {'decisions':>9} "
        f"{'success':>8}"
    )
    print(header)
    print("-" * len(header))
    first = None
    for name, *_ in variants:
        entry = results[name]
        times = np.asarray(entry["decisions"]) * 1e3
        median = float(np.median(times))
        first = first or median
        print(
            f"{name:<52} {median:>10.2f} {np.percentile(times, 99):>8.2f} "
            f"{median / first:>6.2f} {len(times):>9} {entry['ok']:>4}/{entry['n']:<3}"
        )
    safe = np.asarray(results[variants[0][0]]["safe"]) * 1e3
    if len(safe):
        print(
            f"{'the safe speed alone (in the first variant)':<52} {np.median(safe):>10.3f} "
            f"{np.percentile(safe, 99):>8.3f}"
        )


if __name__ == "__main__":
    main()
