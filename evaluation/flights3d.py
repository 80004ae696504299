"""Fly pilots on ``UAVForest3D-v0`` forests, head to head on the same seeds.

The evaluation suites fly the 3D world too (``python evaluate.py --suite forest3d``: cells
of density x share of 3D obstacles x speed, d* and scores from the 3D optimal path, the
privileged oracle, figures); this small runner stays for quick looks at single pilots: it
flies each pilot on each seed of the default 3D forest and writes one row per
flight to ``episodes.csv`` as it goes (a rerun with the same ``--out`` skips the flights
already there), then ``summary.md``: success with Wilson 95% intervals per pilot, split by
whether the forest needs altitude changes (measurement side: it reads the forest's route
check, which no pilot sees), and the pilots' paired outcomes.

Pilots: those of :data:`evaluation.plan.PILOTS_3D`, the suite's: ``mpc`` (the MPC in its
3D planning mode, ``planning="3d"``), ``mpc_columns`` (the same MPC in the column mode it
flies ``UAVForest-v0`` with), ``apf`` (the APF with its 3D settings: each azimuth sector's
nearest return pushes once, ``repulsion="sectors"``, from 0.8 m; chosen on tuning seeds
1000-1007, docs/pilots.md), ``apf_rings`` (the APF as tuned for ``UAVForest-v0``) and
``ppo`` (the PPO with its model trained on ``UAVForest3D-v0``,
``planners/ppo/models/ppo_uavforest3d.zip``).

Run: python -m evaluation.flights3d --pilots mpc,mpc_columns,apf --seeds 1000-1009
     [--speed 1] [--out runs/flights3d]
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import uav_nav_gym  # noqa: F401  (registers the envs)
from evaluation.plan import PILOTS_3D
from evaluation.reporting.statistics import wilson_interval
from planners import make_policy
from uav_nav_gym.config import preset

PILOTS = PILOTS_3D
FIELDS = (
    "pilot", "seed", "speed", "outcome", "steps", "time_s", "path_length_m", "min_z_m",
    "max_z_m", "needs_altitude_change", "wall_s",
)  # fmt: skip


def _seeds(text: str) -> list[int]:
    first, _, last = text.partition("-")
    try:
        seeds = list(range(int(first), int(last or first) + 1))
    except ValueError:
        seeds = []
    if not seeds:
        raise SystemExit(f"--seeds {text!r} is invalid: expected FIRST-LAST, e.g. 1000-1009.")
    return seeds


def fly(env, pilot: str, seed: int) -> dict:
    """One flight of ``pilot`` on forest ``seed``: a row of :data:`FIELDS`."""
    name, options = PILOTS[pilot]
    policy = make_policy(name, env.unwrapped.vehicle_spec, **options)
    started = time.perf_counter()
    obs, _ = env.reset(seed=seed)
    policy.reset(seed)
    done = False
    steps = 0
    length = 0.0
    zs = [float(obs["position"][2])]
    info: dict = {}
    while not done:
        previous = np.asarray(obs["position"], dtype=np.float64)
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        done = terminated or truncated
        steps += 1
        length += float(np.linalg.norm(np.asarray(obs["position"]) - previous))
        zs.append(float(obs["position"][2]))
    if info.get("is_success"):
        outcome = "success"
    elif info.get("collision"):
        outcome = "collision"
    elif info.get("out_of_bounds"):
        outcome = "out_of_bounds"
    else:
        outcome = "timeout"
    forest = env.unwrapped.forest3d
    return {
        "pilot": pilot,
        "seed": seed,
        "speed": float(obs["target_speed"][0]),
        "outcome": outcome,
        "steps": steps,
        "time_s": float(info.get("time", math.nan)),
        "path_length_m": round(length, 4),
        "min_z_m": round(min(zs), 3),
        "max_z_m": round(max(zs), 3),
        "needs_altitude_change": bool(forest.needs_altitude_change),
        "wall_s": round(time.perf_counter() - started, 2),
    }


def _done(path: Path) -> set[tuple[str, int]]:
    if not path.exists():
        return set()
    with path.open() as handle:
        return {(row["pilot"], int(row["seed"])) for row in csv.DictReader(handle)}


def summary(rows: list[dict], pilots: list[str]) -> str:
    """The markdown table of success per pilot (all forests, and split by whether the
    forest needs altitude changes) with Wilson 95% intervals, and the pairs' outcomes."""
    lines = [
        "| pilot | success (95% CI) | needs altitude changes | does not | collisions | timeouts |",
        "|---|---|---|---|---|---|",
    ]
    for pilot in pilots:
        own = [r for r in rows if r["pilot"] == pilot]
        if not own:
            continue
        cells = []
        for subset in (
            own,
            [r for r in own if r["needs_altitude_change"] in (True, "True")],
            [r for r in own if r["needs_altitude_change"] in (False, "False")],
        ):
            k = sum(r["outcome"] == "success" for r in subset)
            n = len(subset)
            if n == 0:
                cells.append("-")
                continue
            ci = wilson_interval(k, n)
            cells.append(f"{k}/{n} = {k / n:.0%} [{ci.low:.0%}, {ci.high:.0%}]")
        collisions = sum(r["outcome"] == "collision" for r in own)
        timeouts = sum(r["outcome"] == "timeout" for r in own)
        lines.append(f"| {pilot} | {' | '.join(cells)} | {collisions} | {timeouts} |")
    by = {(r["pilot"], int(r["seed"])): r["outcome"] == "success" for r in rows}
    for a_index, a in enumerate(pilots):
        for b in pilots[a_index + 1 :]:
            seeds = sorted({s for p, s in by if p == a} & {s for p, s in by if p == b})
            if not seeds:
                continue
            only_a = sum(by[(a, s)] and not by[(b, s)] for s in seeds)
            only_b = sum(by[(b, s)] and not by[(a, s)] for s in seeds)
            lines.append(
                f"\n{a} vs {b} on the same {len(seeds)} forests: {a} alone reached the goal on "
                f"{only_a}, {b} alone on {only_b}."
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pilots", default="mpc,mpc_columns,apf")
    parser.add_argument("--seeds", default="1000-1009", help="forest seeds, FIRST-LAST")
    parser.add_argument("--speed", type=float, default=1.0, help="commanded speed [m/s]")
    parser.add_argument("--out", default="runs/flights3d")
    args = parser.parse_args(argv)
    pilots = [p.strip() for p in args.pilots.split(",") if p.strip()]
    unknown = [p for p in pilots if p not in PILOTS]
    if unknown or not pilots:
        raise SystemExit(f"--pilots {args.pilots!r}: expected some of {sorted(PILOTS)}.")
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise SystemExit(f"--speed {args.speed!r} is invalid: expected a speed > 0 m/s.")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    episodes = out / "episodes.csv"
    done = _done(episodes)
    config = dataclasses.replace(preset("forest3d"), target_speed=args.speed)
    env = gym.make("UAVForest3D-v0", config=config)
    seeds = _seeds(args.seeds)
    total = len(pilots) * len(seeds)
    count = 0
    with episodes.open("a", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=FIELDS)
        if not done:
            writer.writeheader()
        for seed in seeds:
            for pilot in pilots:
                count += 1
                if (pilot, seed) in done:
                    continue
                row = fly(env, pilot, seed)
                writer.writerow(row)
                handle.flush()
                print(
                    f"[{count}/{total}] {pilot} seed {seed}: {row['outcome']} in "
                    f"{row['steps']} steps, z {row['min_z_m']}-{row['max_z_m']} m "
                    f"({row['wall_s']} s)",
                    flush=True,
                )
    with episodes.open() as handle:
        rows = list(csv.DictReader(handle))
    text = (
        f"# UAVForest3D-v0, {args.speed:g} m/s, seeds {args.seeds}\n\n"
        f"`python -m evaluation.flights3d --pilots {args.pilots} --seeds {args.seeds} "
        f"--speed {args.speed:g}`\n\n" + summary(rows, pilots)
    )
    (out / "summary.md").write_text(text)
    print(text)
    print(f"wrote {episodes} and {out / 'summary.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
