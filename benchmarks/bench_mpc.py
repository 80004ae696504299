"""One MPC decision (map update, JPS when needed, SLSQP), and the speed-up ladder of its
SLSQP solve on the same recorded problems, in one table.

Run: .venv/bin/python benchmarks/bench_mpc.py [--preset paper] [--every 5] [--repeats 3]

The MPC flies one episode; every decision is timed. The problems it solved (with the warm
start it used) are recorded, and every ``--every``-th one that had a warm start is then
re-solved on the four rungs of ``_mpc_ladder``: (1) finite differences, cold start,
``scipy.optimize.minimize`` -> (2) the same from the flight's warm start -> (3) analytic
gradients, warm start, ``minimize`` -> (4) the same through the lean driver, as flown.
The rungs take turns on each problem, so all see the same machine load, and are timed
in CPU time (the wall clock beside it; see ``_mpc_ladder``).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _mpc_ladder import TABLE_COLUMNS, headline, ladder_rows, recording, run_ladder

from planners import make_policy
from planners.blas_threads import one_blas_thread
from uav_nav_gym.env import UAVForestEnv


def _row(name: str, samples_ms: np.ndarray, extra: str = "") -> str:
    return (
        f"{name:<40} {np.median(samples_ms):>9.2f} {np.percentile(samples_ms, 99):>9.2f} "
        f"{len(samples_ms):>6} {extra}"
    ).rstrip()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--every", type=int, default=5, help="re-solve every k-th problem")
    parser.add_argument("--repeats", type=int, default=3, help="timings per re-solve (min)")
    parser.add_argument(
        "--max-steps", type=int, default=None, help="end the episode early (smoke runs)"
    )
    args = parser.parse_args(argv)

    env = UAVForestEnv(preset=args.preset)
    policy = make_policy("mpc", env.vehicle_spec)
    obs, _ = env.reset(seed=args.seed)
    policy.reset(args.seed)
    policy.act(obs)  # compile the numba kernels outside the timing
    obs, _ = env.reset(seed=args.seed)
    policy.reset(args.seed)
    columns = ("decision_time_s", "map_time_s", "jps_time_s", "solve_time_s")
    timings: dict[str, list[float]] = {name: [] for name in columns}
    decision_cpu: list[float] = []
    terminated = truncated = False
    info: dict = {}
    with recording() as problems:
        while not (terminated or truncated):
            started = time.process_time()
            action = policy.act(obs)
            decision_cpu.append((time.process_time() - started) * 1e3)
            for name in columns:
                timings[name].append(policy.diagnostics[name] * 1e3)
            obs, _, terminated, truncated, info = env.step(action)
            if args.max_steps is not None and len(timings["decision_time_s"]) >= args.max_steps:
                break

    chosen = [p for p in problems[:: args.every] if p.warm is not None]
    with one_blas_thread():
        result = run_ladder(chosen, args.repeats)

    outcome = "success" if info.get("is_success") else "failure or cut short"
    print(
        f"MPC on preset {args.preset!r}, seed {args.seed}: {len(timings['decision_time_s'])} "
        f"decisions, episode {outcome}; ladder on every {args.every}-th warm-started problem, "
        f"fastest of {args.repeats} interleaved repeats; one BLAS thread. Decision rows: wall "
        "clock unless marked CPU; rungs (1)-(4): process CPU time, their wall clock in the "
        "last two columns"
    )
    print(f"{'':<40} {'median ms':>9} {'p99 ms':>9} {'n':>6} {TABLE_COLUMNS}")
    print(_row("decision (map + JPS + SLSQP + control)", np.array(timings["decision_time_s"])))
    print(_row("decision, CPU time", np.array(decision_cpu)))
    print(_row("  map update", np.array(timings["map_time_s"])))
    print(_row("  JPS (when replanning) + path check", np.array(timings["jps_time_s"])))
    print(_row("  SLSQP as flown (= (4), all decisions)", np.array(timings["solve_time_s"])))
    for label, samples, extra in ladder_rows(result):
        print(_row(label, samples, extra))
    print(headline(result))
    print("(targets: decision <= 10 ms median, <= 50 ms p99; (4) over (1) >= 20x)")


if __name__ == "__main__":
    main()
