"""``python evaluate.py``: MPC vs APF vs PPO head to head, suites, and the paper's Table I.

Parses the arguments, flies the plan with a progress bar, then writes and prints the
summary and draws the figures. See ``python evaluate.py --help`` for the options.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import importlib.util
import json
import math
import os
import secrets
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from evaluation.cells import Cell
from evaluation.conditions import condition_names
from evaluation.plan import (
    ONLY_3D_PILOTS,
    PRIVILEGED_PILOTS,
    EpisodeJob,
    PolicySource,
    build_plan,
    display_name,
    valid_name,
)
from evaluation.ray_backend import INSTALL_HINT
from evaluation.runner import pending_jobs, run_jobs
from evaluation.store import TRAJECTORY_DIR, EpisodeLog, load_trajectory, trajectory_path
from evaluation.suites import DEFAULT_SUITE, SUITES, get_suite
from evaluation.worker import JobResult
from planners import base as planner_registry
from planners.base import policy_names
from uav_nav_gym.config import PRESET_NAMES, PRESET_NAMES_3D
from uav_nav_gym.seeding import (
    DEVELOPMENT_TEST,
    SECRET,
    new_policy_key,
    parse_policy_key,
    range_of,
)

# The first development-test seed: PPO trains on seeds far below it and picks its best
# checkpoint on the validation seeds below it (uav_nav_gym.seeding), so no evaluation forest
# played any part in training or model selection. The release tables fly the final-test
# range instead (scripts/final_tables.sh).
DEFAULT_SEED = DEVELOPMENT_TEST.start

EPILOG = """\
suites (--suite; every axis can be overridden):
{suites}

outputs (in --out):
  episodes.csv        one row per (planner, seed, cell), appended as episodes finish
  summary.json/.md    tables per cell with 95% intervals and paired tests; summary.md
                      also sets our 'paper' preset beside the paper's Table I
  figures/*.png       trajectories coloured by speed, 3D forest, the planners' belief
  trajectories/*.npz  the episodes the figures are drawn from (each preset's first seed)

resuming: without --resume a run starts over (it replaces episodes.csv, trajectories/
and figures/ in --out). With --resume it keeps the finished rows of episodes.csv, flies
only the missing (planner, seed, preset) episodes and those that raised before, and then
rewrites the summary and figures (so --resume on a finished run just redraws them).

seeds: a pilot's reset() gets a one-way mix of the episode seed, never the seed itself.
--seed secret draws the first seed from the operating system's entropy and records it
in summary.json after the run (held-out testing of a submitted agent).

backends: --backend process (default) flies on this machine's processes; --backend ray
flies each episode as a Ray task, on a local Ray instance of --workers CPUs or, with
--address, on an existing cluster (pip install -e ".[ray]" on every node). Both write
the same rows (except the compute_* timing columns), so --resume works across them.

examples:
  python evaluate.py                                  # the standard suite
  python evaluate.py --suite speed                    # success against commanded speed
  python evaluate.py --suite speed --speeds 1,3 --densities 0.1 --episodes 10
  python evaluate.py --suite robust                   # what wind, faults, latency cost
  python evaluate.py --latency measured               # slow planners fly stale commands
  python evaluate.py --planners apf --preset sparse --episodes 50
  python evaluate.py --policy mine=my_pkg.agent:MyPilot --planners apf,mine
  python evaluate.py --backend ray --address auto     # on a running Ray cluster
"""


@dataclass(frozen=True)
class Options:
    """The parsed command line."""

    suite: str
    policies: tuple[PolicySource, ...]
    cells: tuple[Cell, ...]
    episodes: int
    seed: int
    secret_seed: bool
    policy_key: bytes | None
    out: Path
    workers: int
    resume: bool
    figures: bool
    backend: Literal["process", "ray"] = "process"
    address: str | None = None


def _suites_help() -> str:
    return "\n".join(f"  {name:<19} {suite.description}" for name, suite in SUITES.items())


def _split(values: Sequence[str] | None) -> list[str]:
    """'a,b' 'c' -> [a, b, c], order kept, duplicates dropped."""
    names = [n.strip() for v in values or () for n in v.split(",") if n.strip()]
    return list(dict.fromkeys(names))


def make_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python evaluate.py``."""
    parser = argparse.ArgumentParser(
        prog="evaluate.py",
        description="Fly the UAVForest-v0 pilots head to head on the same seeded forests "
        "and reproduce Table I of Bui et al. 2024.",
        epilog=EPILOG.format(suites=_suites_help()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--suite",
        default=DEFAULT_SUITE,
        metavar="NAME",
        help=f"the grid to fly (default {DEFAULT_SUITE}; valid: {', '.join(SUITES)}); see below",
    )
    parser.add_argument(
        "--planners",
        nargs="+",
        metavar="NAME",
        help=f"planners to fly, comma or space separated (default: the suite's; registered: "
        f"{', '.join((*policy_names(), *PRIVILEGED_PILOTS))}, where oracle is privileged: "
        f"the MPC on the true map; in the 3D world also {', '.join(ONLY_3D_PILOTS)}; plus "
        "any --policy names, which are always flown)",
    )
    parser.add_argument(
        "--policy",
        action="append",
        default=[],
        metavar="NAME=module.path:Factory",
        help="add a policy built by Factory(spec) from an import path (repeatable); "
        "NAME may shadow a registered planner",
    )
    parser.add_argument(
        "--preset",
        action="append",
        metavar="NAME",
        help=f"preset(s) to fly, repeatable or comma separated (default: the suite's; "
        f"valid: {', '.join((*PRESET_NAMES, *PRESET_NAMES_3D))}, the last the 3D world)",
    )
    parser.add_argument(
        "--speeds",
        action="append",
        metavar="V",
        help="commanded cruise speeds [m/s], comma separated, each in (0, 5] (default: the "
        "suite's)",
    )
    parser.add_argument(
        "--densities",
        action="append",
        metavar="D",
        help="tree densities [trees/m^2], comma separated, each in [0, 1] (default: the "
        "suite's, or each preset's own)",
    )
    parser.add_argument(
        "--clutters",
        action="append",
        metavar="C",
        help="shares of 3D obstacles of the 3D world's cells, comma separated, each in "
        "[0, 1] (Forest3DConfig.clutter; default: the suite's, or the preset's own)",
    )
    parser.add_argument(
        "--conditions",
        action="append",
        metavar="NAME",
        help="conditions, comma separated (default: the suite's; valid: see "
        "evaluation/conditions.py)",
    )
    parser.add_argument(
        "--latency",
        choices=("config", "measured"),
        default="config",
        help="'measured': compute-aware flight, each action takes effect after the pilot's "
        "own measured compute time for that step, rounded up to the next physics substep "
        "(flies every cell under the latency_measured condition); 'config' (default): as "
        "the conditions say",
    )
    parser.add_argument(
        "--episodes",
        type=int,
        metavar="N",
        help="seeds per seeded cell (default: the suite's, 50 for standard); fixed-forest "
        "presets such as 'paper' fly 1",
    )
    parser.add_argument(
        "--seed",
        default=str(DEFAULT_SEED),
        metavar="S",
        help=f"first seed: seeds S .. S+N-1 (default {DEFAULT_SEED}, the development test "
        "range, held out from training and selection; 3000000 starts the final test range "
        "of the release tables), or 'secret' to draw it from the OS and record it after "
        "the run",
    )
    parser.add_argument(
        "--policy-key",
        metavar="HEX",
        help="the run key of the pilots' seeds (32 hex digits, as summary.json records it): "
        "reruns a run exactly; default: a fresh key from the OS (with --resume, the key "
        "summary.json recorded, if any)",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("results"), help="results folder (default results/)"
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=2,
        metavar="K",
        help="episodes flown in parallel processes (default 2; 1 flies in this process)",
    )
    parser.add_argument(
        "--backend",
        choices=("process", "ray"),
        default="process",
        help="where episodes fly: 'process' (default, this machine's processes) or 'ray' "
        '(Ray tasks; needs pip install -e ".[ray]")',
    )
    parser.add_argument(
        "--address",
        metavar="ADDR",
        help="with --backend ray: the cluster to use ('auto' = the one `ray start` runs "
        "here, or HEAD:6379); without it a local Ray instance of --workers CPUs is started",
    )
    parser.add_argument(
        "--resume", action="store_true", help="keep finished rows of --out/episodes.csv"
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    return parser


def parse_options(argv: Sequence[str] | None = None) -> Options:
    """Parse and validate ``argv``; a bad value exits through ``parser.error`` (status 2)
    with a message that says what is valid."""
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        suite = get_suite(args.suite)
    except ValueError as error:
        parser.error(f"--suite: {error}")
    user = _parse_policy_flags(parser, args.policy)
    cells = _parse_cells(parser, suite, args)
    registered = (*policy_names(), *PRIVILEGED_PILOTS, *ONLY_3D_PILOTS)
    wanted = _split(args.planners) if args.planners else list(suite.planners)
    unknown = [n for n in wanted if n not in registered and n not in user]
    if unknown:
        extra = f", or your own: {', '.join(user)}" if user else ""
        parser.error(
            f"unknown planner(s) {', '.join(map(repr, unknown))}: valid names are "
            f"{', '.join(registered)}{extra} (add another with --policy NAME=module.path:Factory)."
        )
    names = list(dict.fromkeys([*wanted, *user]))
    only_3d = [n for n in names if n in ONLY_3D_PILOTS and n not in user]
    if only_3d and not all(cell.world3d for cell in cells):
        parser.error(
            f"planner(s) {', '.join(only_3d)} fly the 3D world only, but the grid has 2D "
            f"cells: fly them with --preset {','.join(PRESET_NAMES_3D)} (--suite forest3d)."
        )
    policies = tuple(PolicySource(n, user.get(n)) for n in names)
    episodes = suite.episodes if args.episodes is None else args.episodes
    if episodes < 1:
        parser.error(f"--episodes {episodes} is invalid: expected at least 1.")
    if args.workers < 1:
        parser.error(f"--workers {args.workers} is invalid: expected at least 1 (1 = serial).")
    secret = args.seed == "secret"
    if secret:
        if args.resume:
            parser.error(
                "--seed secret cannot --resume: the seed is recorded only when the run "
                "finishes; resume with the recorded --seed S instead."
            )
        # From the secret range, with room for a million episodes after it.
        seed = SECRET.start + secrets.randbelow(SECRET.stop - SECRET.start - 10**6)
    else:
        try:
            seed = int(args.seed)
        except ValueError:
            parser.error(f"--seed {args.seed!r} is invalid: expected an integer >= 0 or 'secret'.")
        if seed < 0:
            parser.error(f"--seed {seed} is invalid: Gymnasium seeds must be >= 0.")
    policy_key = None
    if args.policy_key is not None:
        try:
            policy_key = parse_policy_key(args.policy_key)
        except ValueError as error:
            parser.error(f"--policy-key: {error}")
    _check_out(parser, args.out)
    if args.address is not None and args.backend != "ray":
        parser.error(f"--address {args.address} needs --backend ray (got {args.backend}).")
    if args.backend == "ray" and importlib.util.find_spec("ray") is None:
        parser.error(
            f"--backend ray needs the Ray package, which is not installed: {INSTALL_HINT}."
        )
    return Options(
        suite=suite.name,
        policies=policies,
        cells=tuple(cells),
        episodes=episodes,
        seed=seed,
        secret_seed=secret,
        policy_key=policy_key,
        out=args.out,
        workers=args.workers,
        resume=args.resume,
        figures=not args.no_figures,
        backend=args.backend,
        address=args.address,
    )


def _parse_numbers(
    parser: argparse.ArgumentParser, flag: str, values: Sequence[str] | None, valid: str
) -> tuple[float, ...] | None:
    if not values:
        return None
    numbers = []
    for text in _split(values):
        try:
            number = float(text)
        except ValueError:
            parser.error(f"{flag} {text!r} is not a number: expected {valid}.")
        if not math.isfinite(number):
            parser.error(f"{flag} {text!r} is invalid: expected {valid}.")
        numbers.append(number)
    return tuple(dict.fromkeys(numbers))


def _parse_cells(
    parser: argparse.ArgumentParser, suite: Any, args: argparse.Namespace
) -> list[Cell]:
    """The grid: the suite's axes with any --preset/--speeds/--densities/--conditions."""
    presets = _split(args.preset) or None
    valid_presets = (*PRESET_NAMES, *PRESET_NAMES_3D)
    bad = [p for p in presets or () if p not in valid_presets]
    if bad:
        parser.error(
            f"unknown preset(s) {', '.join(map(repr, bad))}: valid presets are "
            f"{', '.join(valid_presets)}."
        )
    conditions = _split(args.conditions) or None
    bad = [c for c in conditions or () if c not in condition_names()]
    if bad:
        parser.error(
            f"unknown condition(s) {', '.join(map(repr, bad))}: valid conditions are "
            f"{', '.join(condition_names())}."
        )
    if getattr(args, "latency", "config") == "measured":
        if conditions and conditions != ["latency_measured"]:
            parser.error(
                f"--latency measured flies every cell under the 'latency_measured' "
                f"condition, but --conditions asks for {', '.join(conditions)}: drop one of "
                "the two."
            )
        conditions = ["latency_measured"]
    speeds = _parse_numbers(parser, "--speeds", args.speeds, "speeds in (0, 5] m/s")
    densities = _parse_numbers(parser, "--densities", args.densities, "densities in [0, 1]")
    clutters = _parse_numbers(
        parser, "--clutters", getattr(args, "clutters", None), "shares in [0, 1]"
    )
    chosen = presets or suite.presets
    if clutters and not any(p in PRESET_NAMES_3D for p in chosen):
        parser.error(
            f"--clutters sets the share of 3D obstacles, but no preset of the grid "
            f"({', '.join(chosen)}) is of the 3D world: add --preset {PRESET_NAMES_3D[0]}."
        )
    cells = suite.cells(
        presets=tuple(presets) if presets else None,
        speeds=speeds,
        densities=densities,
        conditions=tuple(conditions) if conditions else None,
        clutters=clutters,
    )
    for cell in cells:
        try:
            cell.config()
        except ValueError as error:
            text = str(error)
            flag = "--speeds" if "target_speed" in text else "--densities"
            flag = "--clutters" if "clutter" in text else flag
            parser.error(f"{flag}: {error}")
    return cells


def _check_out(parser: argparse.ArgumentParser, out: Path) -> None:
    """Exit through ``parser.error`` unless ``out`` is (or can be made) a folder that this
    process can write files in: it is created if missing and a probe file written and
    removed, so a path under /proc or an existing file fails here, not after flying."""
    if out.exists() and not out.is_dir():
        parser.error(f"--out {out} is an existing file: expected a folder; choose another path.")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as error:
        parser.error(
            f"--out {out} cannot be written ({error.strerror or error}): expected a folder "
            "this user can create and write in."
        )


def _parse_policy_flags(parser: argparse.ArgumentParser, flags: Sequence[str]) -> dict[str, str]:
    """NAME=module:Factory flags -> {NAME: path}, checked now rather than in every episode."""
    # Like `python -m`: a user's module in the working directory is importable (spawned
    # workers inherit sys.path).
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    user: dict[str, str] = {}
    for flag in flags:
        name, sep, path = flag.partition("=")
        module, colon, factory = path.partition(":")
        if not sep or not colon or not name or not module or not factory:
            parser.error(
                f"--policy {flag!r} is not NAME=module.path:Factory, e.g. "
                "--policy mine=my_agents.pilot:MyPilot."
            )
        if not valid_name(name):
            parser.error(
                f"--policy name {name!r} is invalid: use letters, digits, '_', '-' or '.' "
                "(it becomes part of file names)."
            )
        try:
            imported = importlib.import_module(module)
        except Exception as error:
            parser.error(
                f"--policy {flag!r}: cannot import {module!r} ({type(error).__name__}: {error}); "
                "is it on sys.path? Run from the folder that holds it, or pip install it."
            )
        if not callable(getattr(imported, factory, None)):
            parser.error(f"--policy {flag!r}: module {module!r} has no callable {factory!r}.")
        user[name] = path
    return user


def _missing_builtins(policies: Sequence[PolicySource]) -> list[str]:
    """Registered planners whose module is not there (yet): their episodes will error."""
    # A courtesy warning only: if the registry's shape changes, it is simply skipped.
    registry = getattr(planner_registry, "_REGISTRY", {})
    missing = []
    for policy in policies:
        entry = registry.get(policy.name)
        if policy.path is None and entry is not None and not importlib.util.find_spec(entry.module):
            missing.append(f"{policy.name} ({entry.module})")
    return missing


def _clear_outputs(out: Path) -> None:
    """A fresh run owns these outputs; stale trajectories would mix into its figures."""
    for pattern in (f"{TRAJECTORY_DIR}/*.npz", "figures/*.png"):
        for path in out.glob(pattern):
            path.unlink()


def _describe(result: JobResult) -> str:
    row = result.row
    if row["error"]:
        outcome = "[red]error[/red]"
    else:
        outcome = next(
            (n for n in ("success", "collision", "out_of_bounds", "timeout") if row[n]), "?"
        )
    return f"{display_name(row['planner'])} {row['cell']} seed {row['seed']}: {outcome}"


def run(options: Options, console: Console) -> int:
    """Fly, summarise, draw. Returns the exit status (130 if interrupted)."""
    key = options.policy_key or _recorded_key(options, console) or new_policy_key()
    options = dataclasses.replace(options, policy_key=key)
    jobs = build_plan(
        list(options.policies), list(options.cells), options.episodes, options.seed, key
    )
    out = options.out
    out.mkdir(parents=True, exist_ok=True)
    if not options.resume:
        _clear_outputs(out)
    try:
        log = EpisodeLog(out / "episodes.csv", resume=options.resume)
    except ValueError as error:
        console.print(f"[red]error:[/red] {escape(str(error))}")
        return 2
    started = time.perf_counter()
    try:
        flown = _fly(jobs, log, options, console)
    except ConnectionError as error:  # --address names no reachable Ray cluster
        console.print(f"[red]error:[/red] {escape(str(error))}")
        return 2
    if not flown:
        console.print(
            f"[yellow]interrupted[/yellow]: {len(log.done)} episode row(s) kept in "
            f"{escape(str(out / 'episodes.csv'))}; run the same command with --resume to finish."
        )
        return 130
    log.sort([job.key for job in jobs])
    console.print(f"flown in {time.perf_counter() - started:.0f} s")
    _report(jobs, log, options, console)
    return 0


def _recorded_key(options: Options, console: Console) -> bytes | None:
    """With --resume, the key the run recorded in summary.json (written when it last
    finished); a run interrupted before then recorded none, and its resumed episodes get
    a fresh key (deterministic pilots fly the same either way)."""
    path = options.out / "summary.json"
    if not options.resume or not path.exists():
        return None
    text = json.loads(path.read_text()).get("run", {}).get("policy_key")
    if not text:
        console.print("[yellow]note:[/yellow] no policy key recorded; resuming with a fresh one")
        return None
    return parse_policy_key(text)


def _fly(jobs: list[EpisodeJob], log: EpisodeLog, options: Options, console: Console) -> bool:
    """Fly the jobs not in the log yet, with a progress bar; False if interrupted."""
    todo = pending_jobs(jobs, log)
    names = [display_name(p.name) for p in options.policies]
    cells = [c.name for c in options.cells]
    where = ", ".join(cells) if len(cells) <= 4 else f"{len(cells)} cells ({cells[0]} ...)"
    seeds = "a secret seed" if options.secret_seed else f"seeds from {options.seed}"
    if options.backend == "ray":
        backend = (
            f"on the Ray cluster at {options.address}"
            if options.address
            else (f"on a local Ray instance of {options.workers} CPU(s)")
        )
    else:
        backend = f"with {options.workers} worker(s)"
    console.print(
        f"[bold]{len(jobs)} episodes[/bold] (suite {options.suite}): {', '.join(names)} on "
        f"{where}; {seeds}; "
        f"{len(jobs) - len(todo)} already in {escape(str(log.path))}, "
        f"{len(todo)} to fly {escape(backend)}."
    )
    missing = _missing_builtins(options.policies)
    if missing:
        console.print(
            f"[yellow]warning:[/yellow] not available yet: {', '.join(missing)}; their "
            "episodes will be recorded as errors (rerun with --resume once they exist)."
        )
    progress = Progress(
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("episodes, {task.fields[running]} running, {task.fields[failed]} failed"),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
        console=console,
    )
    try:
        with progress:
            task = progress.add_task(
                "flying", total=len(jobs), completed=len(jobs) - len(todo), running=0, failed=0
            )
            failed = 0

            def advance(result: JobResult) -> None:
                nonlocal failed
                failed += bool(result.row["error"])
                progress.update(task, advance=1, description=_describe(result), failed=failed)

            def running(count: int) -> None:
                progress.update(task, running=count)

            run_jobs(
                todo,
                log,
                options.out,
                options.workers,
                on_result=advance,
                backend=options.backend,
                address=options.address,
                on_running=running,
            )
    except KeyboardInterrupt:
        return False
    return True


def _report(jobs: list[EpisodeJob], log: EpisodeLog, options: Options, console: Console) -> None:
    """summary.json/.md, the console tables and the figures, for this plan's rows only."""
    # Imported here, not at the top: every spawned worker re-imports evaluate.py and with
    # it this module, and none of them reports; the reporting subpackage would add
    # matplotlib and scipy.stats (about two seconds) to each worker's start-up.
    from evaluation.reporting import figures, report, summary

    names = [p.name for p in options.policies]
    plan_keys = {job.key for job in jobs}
    rows = [r for r in log.rows() if (r["planner"], r["seed"], r["cell"]) in plan_keys]
    run_info = {
        "suite": options.suite,
        "planners": names,
        "policies": {p.name: p.path or f"registered:{p.name}" for p in options.policies},
        "cells": [c.name for c in options.cells],
        "episodes": options.episodes,
        "seed": options.seed,
        "seed_range": range_of(options.seed, options.episodes),
        "seed_was_secret": options.secret_seed,
        # Written only now, when every episode has flown: no pilot could read it in flight.
        "policy_key": options.policy_key.hex() if options.policy_key else None,
        "workers": options.workers,
        "backend": options.backend,
    }
    if options.suite in SUITES and SUITES[options.suite].notes:
        run_info["notes"] = list(SUITES[options.suite].notes)
    cells = [c.axes() for c in options.cells]
    result = summary.summarize(rows, names, cells, run_info)
    json_path, md_path = summary.write(result, options.out)
    report.print_summary(console, result)
    report.print_errors(console, rows)
    console.print(f"wrote {escape(f'{log.path}, {json_path}, {md_path}')}")
    if options.figures:
        drawn, problems = figures.draw_all(
            options.out, _load_showcase(options.out, jobs), rows, names, result
        )
        console.print(
            f"figures: {len(drawn)} PNG file(s) in {escape(str(options.out / 'figures'))}"
        )
        for problem in problems:
            console.print(f"[yellow]figure skipped:[/yellow] {escape(problem)}")


def _load_showcase(out: Path, jobs: Sequence[EpisodeJob]) -> dict[str, list]:
    """The saved trajectories of each cell's first seed, in planner order."""
    trajectories: dict[str, list] = {}
    for job in jobs:
        path = trajectory_path(out, job.key)
        if job.keep_trajectory and path.exists():
            trajectories.setdefault(job.cell.name, []).append(load_trajectory(path))
    return trajectories


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python evaluate.py``; returns the exit status."""
    options = parse_options(argv)
    return run(options, Console())
