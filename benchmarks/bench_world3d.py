"""3D forest generation (``uav_nav_gym.world3d.generate_forest3d``): time and altitude changes.

For seeds 0..N-1 of the default ``Forest3DConfig`` (or ``--density`` / ``--clutter``), the
forest is generated with and without its route check, in turns, so both are timed under
the same load (process CPU time, after one warm-up forest that compiles). Then, on the
forests with their route, the share that need altitude changes, by three definitions
(see ``uav_nav_gym.world3d``'s docstring): no route at the start's altitude (the
generator's ``needs_altitude_change``), no route at any single altitude, and no route on
the inflated 2D projection of the shapes in the flight band (what a planner of occupied
columns sees).

Run: .venv/bin/python benchmarks/bench_world3d.py [--seeds N] [--density D] [--clutter C]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from uav_nav_gym.config import Forest3DConfig
from uav_nav_gym.world3d import column_route_exists, generate_forest3d


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--density", type=float, default=None)
    parser.add_argument("--clutter", type=float, default=None)
    args = parser.parse_args(argv)
    pairs = (("density", args.density), ("clutter", args.clutter))
    changes = {k: v for k, v in pairs if v is not None}
    config = dataclasses.replace(Forest3DConfig(), **changes)
    generate_forest3d(config, np.random.default_rng(0))  # compile
    times: dict[str, list[float]] = {"with": [], "without": []}
    forests = []
    for seed in range(args.seeds):
        for name in ("with", "without") if seed % 2 else ("without", "with"):
            started = time.process_time()
            forest = generate_forest3d(
                config, np.random.default_rng(seed), check_route=name == "with"
            )
            times[name].append((time.process_time() - started) * 1e3)
            if name == "with":
                forests.append(forest)
    inflated = config.vehicle_radius + config.route_margin
    counts = {
        "no route at the start's altitude (needs_altitude_change)": sum(
            f.needs_altitude_change for f in forests
        ),
        "no route at any one altitude": sum(not f.routes.at_one_altitude for f in forests),
        "column projection disconnected": sum(
            not column_route_exists(
                f.scene, f.start, f.goal, f.bounds, inflated, config.route_resolution
            )
            for f in forests
        ),
    }
    n = len(forests)
    print(
        f"density {config.density} trees/m^2, clutter {config.clutter}, "
        f"{config.length:g} x {config.width:g} m, ceiling {config.ceiling:g} m, "
        f"voxels {config.route_resolution} m, seeds 0..{n - 1}"
    )
    print(f"{'generation':<56} {'median ms':>10} {'p90 ms':>8}")
    for label, name in (("with the route check", "with"), ("without the route check", "without")):
        values = times[name]
        print(f"{label:<56} {np.median(values):>10.1f} {np.percentile(values, 90):>8.1f}")
    print(f"{'forests that need altitude changes':<56} {'count':>10} {'share':>8}")
    for label, count in counts.items():
        print(f"{label:<56} {count:>10} {count / n:>8.0%}")
    attempts = [f.attempts for f in forests]
    shapes = np.mean([sum(f.counts.values()) for f in forests])
    print(
        f"(draws per forest: mean {np.mean(attempts):.2f}, most {max(attempts)}; "
        f"{shapes:.0f} shapes per forest on average)"
    )


if __name__ == "__main__":
    main()
