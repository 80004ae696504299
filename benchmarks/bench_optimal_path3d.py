"""d* in 3D against the exact 2D d* on trunk-only forests, and its cost on 3D forests.

Trunk-only forests (``Forest3DConfig`` with clutter 0, no lean, flat ground and trunks
taller than the ceiling; start and goal at one altitude) have a true shortest path in the
plane, which the exact tangent graph of :mod:`evaluation.measurement.optimal_path` gives:
there :func:`evaluation.measurement.optimal_path3d.optimal_path3d` (Lazy Theta* on 0.1 m
voxels, line of sight on the true shapes, then shortening) is compared with it forest by
forest, and so is the 3D narrowest gap (:mod:`evaluation.measurement.gap3d`) with the
exact 2D one (``min(2D gap, ceiling)``; on tuning seeds 1000-1019, ``--seeds
1000-1019``: equal within 1e-13 m on 17; on 1012, 1016 and 1017 the 3D path takes
another route, 0.04-0.15% longer, and the gaps differ by -0.069, +0.855 and +0.066 m;
along the exact 2D path all 20 agree within 1e-13 m). Then the default 3D forests: d*,
tortuosity, the least clearance, the voxels expanded and the time.

Figures (``python benchmarks/bench_optimal_path3d.py``, seeds 3,000,000-3,000,019, used
for nothing else before; 2 cores shared with two other jobs): on the 20 trunk-only
forests the 3D d* lies 0.0004-0.284% above the exact one (median 0.006%; never below it;
three forests above 0.2%, likely a gap narrower than ``2 r + h`` at the voxel centres,
left uninvestigated so that these seeds stay held out), 0.5-7.5 s CPU a forest (median
1.7 s); on 5 default 3D forests tortuosity 1.005-1.015 (trunk-only: about 1.002), the
path's altitude spanning 0.5-1.6 m, the least clearance 0.3000 m = r, 1.5-4.2 s a forest.

Run: .venv/bin/python benchmarks/bench_optimal_path3d.py [--seeds 3000000-3000019]
     [--forests3d 5]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from evaluation.measurement.optimal_path import optimal_path  # noqa: E402
from evaluation.measurement.optimal_path3d import optimal_path3d  # noqa: E402
from uav_nav_gym.config import Forest3DConfig  # noqa: E402
from uav_nav_gym.world3d import generate_forest3d  # noqa: E402


def _seeds(text: str) -> list[int]:
    first, _, last = text.partition("-")
    return list(range(int(first), int(last or first) + 1))


def trunk_only_config() -> Forest3DConfig:
    """Vertical trunks above the ceiling on flat ground: the 2D problem, in 3D."""
    return dataclasses.replace(
        Forest3DConfig(),
        clutter=0.0,
        max_lean=0.0,
        terrain_amplitude_range=(0.0, 0.0),
        trunk_height_range=(6.0, 8.0),
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="3000000-3000019", help="forest seeds, FIRST-LAST")
    parser.add_argument("--forests3d", type=int, default=5, help="default 3D forests to time")
    parser.add_argument("--goal-radius", type=float, default=0.5)
    args = parser.parse_args(argv)

    config = trunk_only_config()
    r = config.vehicle_radius + config.route_margin
    print(f"trunk-only forests, inflated radius {r} m, goal radius {args.goal_radius} m")
    print(
        f"{'seed':>9} {'exact 2D':>10} {'3D':>10} {'excess %':>9} {'time s':>7} "
        f"{'gap 2D':>8} {'gap 3D':>8}"
    )
    excess = []
    times = []
    gap_errors = []
    for seed in _seeds(args.seeds):
        forest = generate_forest3d(config, np.random.default_rng(seed))
        t = forest.trunks
        trees = np.c_[t[:, 0], t[:, 1], t[:, 6], t[:, 5]]
        plane = optimal_path(
            trees, forest.start, forest.goal, goal_radius=args.goal_radius, vehicle_radius=r,
            y_bounds=(forest.bounds[0, 1], forest.bounds[1, 1]),
        )  # fmt: skip
        started = time.process_time()
        space = optimal_path3d(
            forest.scene, forest.start, forest.goal, forest.bounds,
            goal_radius=args.goal_radius, inflated_radius=r,
        )  # fmt: skip
        times.append(time.process_time() - started)
        exact, found = plane.d_star, space.d_star
        excess.append((found / exact - 1.0) * 100.0)
        gap = min(plane.narrowest_gap, float(forest.bounds[1, 2]))
        gap_errors.append(abs(space.narrowest_gap - gap))
        print(
            f"{seed:>9} {exact:>10.4f} {found:>10.4f} {excess[-1]:>+9.4f} {times[-1]:>7.2f} "
            f"{gap:>8.4f} {space.narrowest_gap:>8.4f}"
        )
    e = np.array(excess)
    print(
        f"excess over the exact d*: min {e.min():+.4f}%, median {np.median(e):+.4f}%, max "
        f"{e.max():+.4f}% over {len(e)} forests (target: within 0.5%); time median "
        f"{np.median(times):.2f} s (CPU); narrowest gap: largest difference from the exact "
        f"2D one {max(gap_errors):.2e} m"
    )

    if args.forests3d > 0:
        config3d = Forest3DConfig()
        r3 = config3d.vehicle_radius + config3d.route_margin
        first = _seeds(args.seeds)[0]
        print(f"\ndefault 3D forests (seeds {first}-{first + args.forests3d - 1})")
        print(f"{'seed':>9} {'d* m':>8} {'tortuosity':>10} {'clearance':>9} {'expanded':>9} "
              f"{'altitude':>11} {'time s':>7}")  # fmt: skip
        for seed in range(first, first + args.forests3d):
            forest = generate_forest3d(config3d, np.random.default_rng(seed))
            started = time.process_time()
            path = optimal_path3d(
                forest.scene, forest.start, forest.goal, forest.bounds,
                goal_radius=args.goal_radius, inflated_radius=r3,
            )  # fmt: skip
            spent = time.process_time() - started
            z = path.waypoints[:, 2] if len(path.waypoints) else np.zeros(1)
            print(
                f"{seed:>9} {path.d_star:>8.3f} {path.tortuosity:>10.4f} "
                f"{path.min_clearance:>9.4f} {path.expanded:>9} "
                f"{z.min():>5.2f}-{z.max():<5.2f} {spent:>7.2f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
