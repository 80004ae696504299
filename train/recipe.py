"""A training recipe reported over its training seeds: ``python -m train.recipe``.

One training run is one draw (issue 27; Henderson et al. 2018): a recipe is reported by
several runs of it that differ only in ``--seed``. ``python -m train.recipe --run
s0=runs/v4_s0 --run s1=runs/v4_s1 --run s2=runs/v4_s2 --out docs/recipe_v4.json`` flies
each run's model (``RUN_DIR/selected_model.zip``, or a model ``.zip`` given directly) on
the same held-out test forests (:data:`uav_nav_gym.seeding.DEVELOPMENT_TEST`, the seeds
:mod:`train.evaluate_ppo` tests on, never used in training or in picking a checkpoint)
through :func:`train.validation.validate`, and reports:

- per run: success with its Wilson 95% interval, and the energy, speed error, jerk
  integral and path length over its successful flights (means);
- across runs: each figure's aggregate with its 95% stratified bootstrap interval
  (:func:`evaluation.reporting.statistics.stratified_interval`, Agarwal et al. 2021's
  method: the forests are the tasks, each forest's runs resampled on their own):
  success as the mean over runs and forests, the flight figures as interquartile means
  over every run's successful flights;
- whether every run reached ``--success-target`` (issue 27: 95% on the test forests).

Each run's flights are written to ``RUN_DIR/recipe_test_<preset>_<episodes>_<first
seed>.json`` as soon as they are flown and read back on the next call (nothing is flown
twice; delete the file to fly again); ``--out`` writes the report as JSON, a Markdown
table beside it (``.md``) and a figure (``.png``: each run's success and energy with the
interval across runs).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from evaluation.reporting.statistics import Estimate, stratified_interval, wilson_interval

DEFAULT_EPISODES = 100
SUCCESS_TARGET = 0.95
FLIGHT_FIGURES: tuple[tuple[str, str], ...] = (
    ("energy", "energy"),
    ("speed_error", "speed error [m/s]"),
    ("jerk_integral", "jerk integral [m^2/s^5]"),
    ("path_length", "path [m]"),
)
"""The per-flight figures reported (field, label); all but ``speed_error`` are taken over
the successful flights only (a crash's energy or path says nothing of the economy)."""


@dataclass(frozen=True)
class RunFlights:
    """One training run's flights on the test forests.

    Attributes:
        label: the run's name in the report.
        model: the model flown.
        flights: one dict per forest, in seed order: ``seed``, ``success`` and the
            :data:`FLIGHT_FIGURES` (floats; NaN where undefined).
    """

    label: str
    model: Path
    flights: tuple[dict[str, Any], ...]

    @property
    def seeds(self) -> tuple[int, ...]:
        """The forests flown, in order."""
        return tuple(int(f["seed"]) for f in self.flights)

    def values(self, figure: str) -> np.ndarray:
        """(K,) the figure over the flights it is defined on (successes for all but the
        speed error), finite values only."""
        rows = (
            self.flights if figure == "speed_error" else [f for f in self.flights if f["success"]]
        )
        values = np.array([float(f[figure]) for f in rows], dtype=np.float64)
        return values[np.isfinite(values)]


def model_of(run: Path) -> Path:
    """The model a run is reported by: ``run`` itself if it is a ``.zip``, else its
    ``selected_model.zip`` (:mod:`train.select_checkpoint`)."""
    model = run if run.suffix == ".zip" else run / "selected_model.zip"
    if not model.is_file():
        raise FileNotFoundError(
            f"{model} does not exist: pass a run directory after `python -m "
            "train.select_checkpoint RUN_DIR` has picked its model, or a model .zip."
        )
    return model


def _cache_path(run: Path, preset: str, seeds: Sequence[int]) -> Path:
    folder = run.parent if run.suffix == ".zip" else run
    stem = run.stem + "_" if run.suffix == ".zip" else ""
    return folder / f"{stem}recipe_test_{preset}_{len(seeds)}_{seeds[0]}.json"


def fly_run(
    label: str, run: Path, preset: str, seeds: Sequence[int], progress: bool = True
) -> RunFlights:
    """The run's flights on ``seeds`` of ``preset`` at its commanded speed, read from
    the run's cache file when it holds them for this model, else flown and cached."""
    model = model_of(run)
    cache = _cache_path(run, preset, seeds)
    if cache.is_file():
        stored = json.loads(cache.read_text())
        if stored.get("model_mtime") == model.stat().st_mtime and stored.get("seeds") == list(
            seeds
        ):
            return RunFlights(label, model, _finite(tuple(stored["flights"])))
    # Imported here: the report of cached runs needs neither torch nor the env.
    import torch
    from tqdm import tqdm

    from evaluation.cells import Cell
    from planners.ppo.policy import load_model
    from train.validation import validate
    from uav_nav_gym.env import UAVForestEnv

    torch.set_num_threads(1)  # small batched forwards: a second thread only contends
    cell = Cell(preset)
    env = UAVForestEnv(config=cell.config())
    spec = env.vehicle_spec
    env.close()
    network = load_model(model, spec)
    with tqdm(total=len(seeds), desc=f"{label}: test flights", disable=not progress) as bar:
        validation = validate(
            network, list(seeds), cells=(cell,), on_episode=lambda _: bar.update()
        )
    flights = []
    for episode in validation.cells[cell].episodes:
        row: dict[str, Any] = {"seed": episode.seed, "success": episode.success}
        for figure, _ in FLIGHT_FIGURES:
            value = (
                episode.speed_error if figure == "speed_error" else getattr(episode.metrics, figure)
            )
            row[figure] = float(value) if value is not None and math.isfinite(value) else None
        flights.append(row)
    cache.write_text(
        json.dumps(
            {
                "model": str(model),
                "model_mtime": model.stat().st_mtime,
                "preset": preset,
                "seeds": list(seeds),
                "flights": flights,
            },
            indent=1,
        )
    )
    return RunFlights(label, model, _finite(tuple(flights)))


def _finite(flights: tuple[dict[str, Any], ...]) -> tuple[dict[str, Any], ...]:
    """The flights with JSON's None (an undefined figure) read as NaN."""
    return tuple({k: (math.nan if v is None else v) for k, v in f.items()} for f in flights)


def _estimate_row(estimate: Estimate) -> dict[str, Any]:
    return {
        "value": estimate.mean,
        "low": estimate.low,
        "high": estimate.high,
        "n": estimate.n,
        "method": estimate.method,
    }


def summarise(
    runs: Sequence[RunFlights], success_target: float = SUCCESS_TARGET, seed: int = 0
) -> dict[str, Any]:
    """The report of :mod:`train.recipe` (its docstring) as JSON-ready numbers.

    Raises:
        ValueError: without a run, or when the runs were not flown on the same forests
            (the stratified interval pairs them forest by forest).
    """
    if not runs:
        raise ValueError("no run to report: pass at least one --run LABEL=RUN_DIR.")
    seeds = runs[0].seeds
    for run in runs[1:]:
        if run.seeds != seeds:
            raise ValueError(
                f"run {run.label!r} was flown on other forests than {runs[0].label!r}: "
                "fly every run with the same --episodes and --seed-offset."
            )
    per_run = []
    for run in runs:
        successes = sum(bool(f["success"]) for f in run.flights)
        interval = wilson_interval(successes, len(run.flights))
        row: dict[str, Any] = {
            "label": run.label,
            "model": str(run.model),
            "success_rate": interval.rate,
            "success_interval": [interval.low, interval.high],
            "reaches_target": interval.rate >= success_target,
        }
        for figure, _ in FLIGHT_FIGURES:
            values = run.values(figure)
            row[figure] = float(values.mean()) if values.size else None
        row["failed_seeds"] = [int(f["seed"]) for f in run.flights if not f["success"]]
        per_run.append(row)
    # Forest k's scores of every run: one task of the stratified bootstrap.
    success_columns = [
        [float(run.flights[k]["success"]) for run in runs] for k in range(len(seeds))
    ]
    across: dict[str, Any] = {
        "success_rate": _estimate_row(stratified_interval(success_columns, "mean", seed=seed))
    }
    for figure, _ in FLIGHT_FIGURES:
        columns = []
        for k in range(len(seeds)):
            column = []
            for run in runs:
                flight = run.flights[k]
                if figure != "speed_error" and not flight["success"]:
                    continue
                value = float(flight[figure])
                if math.isfinite(value):
                    column.append(value)
            columns.append(column)
        across[figure] = _estimate_row(stratified_interval(columns, "iqm", seed=seed))
    return {
        "forests": {"first": seeds[0], "count": len(seeds)},
        "runs": per_run,
        "across_runs": across,
        "success_target": success_target,
        "every_run_reaches_target": all(r["reaches_target"] for r in per_run),
    }


def _cell(value: float | None, digits: int = 1, scale: float = 1.0) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value * scale:.{digits}f}"


def markdown(report: dict[str, Any]) -> str:
    """The report as a Markdown table: a row per run, then the aggregate across runs."""
    forests = report["forests"]
    head = ["run", "success [Wilson 95%]"] + [label for _, label in FLIGHT_FIGURES]
    lines = [
        f"Test forests {forests['first']:,}-{forests['first'] + forests['count'] - 1:,} "
        f"({forests['count']}, held out); flight figures over each run's successful "
        "flights (the speed error over all).",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    digits = {"energy": 1, "speed_error": 3, "jerk_integral": 0, "path_length": 2}
    for row in report["runs"]:
        low, high = row["success_interval"]
        cells = [
            row["label"],
            f"{100 * row['success_rate']:.0f}% [{100 * low:.0f}, {100 * high:.0f}]",
        ]
        cells += [_cell(row[f], digits[f]) for f, _ in FLIGHT_FIGURES]
        lines.append("| " + " | ".join(cells) + " |")
    across = report["across_runs"]
    s = across["success_rate"]
    cells = [
        f"across {len(report['runs'])} runs (mean / IQM, stratified bootstrap 95%)",
        f"{_cell(s['value'], 1, 100)}% [{_cell(s['low'], 1, 100)}, {_cell(s['high'], 1, 100)}]",
    ]
    for figure, _ in FLIGHT_FIGURES:
        e = across[figure]
        d = digits[figure]
        cells.append(f"{_cell(e['value'], d)} [{_cell(e['low'], d)}, {_cell(e['high'], d)}]")
    lines.append("| " + " | ".join(cells) + " |")
    verdict = "every run reaches" if report["every_run_reaches_target"] else "not every run reaches"
    lines += ["", f"{verdict} {100 * report['success_target']:.0f}% on the test forests."]
    return "\n".join(lines) + "\n"


def figure(report: dict[str, Any], path: Path) -> None:
    """Each run's success (Wilson bars) and energy, with the across-run aggregate and its
    interval as a band, written to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = report["runs"]
    labels = [r["label"] for r in runs]
    x = np.arange(len(runs))
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    rate = np.array([r["success_rate"] for r in runs]) * 100
    low = np.array([r["success_interval"][0] for r in runs]) * 100
    high = np.array([r["success_interval"][1] for r in runs]) * 100
    panels = (
        (axes[0], rate, (rate - low, high - rate), "success_rate", 100.0, "test success [%]"),
        (
            axes[1],
            np.array([np.nan if r["energy"] is None else r["energy"] for r in runs]),
            None,
            "energy",
            1.0,
            "energy (successful flights)",
        ),
    )
    for ax, values, errors, key, scale, title in panels:
        aggregate = report["across_runs"][key]
        if aggregate["low"] is not None and math.isfinite(aggregate["low"]):
            ax.axhspan(
                aggregate["low"] * scale,
                aggregate["high"] * scale,
                color="tab:blue",
                alpha=0.15,
                label="across runs, 95%",
            )
        if math.isfinite(aggregate["value"]):
            ax.axhline(aggregate["value"] * scale, color="tab:blue", lw=1)
        ax.errorbar(x, values, yerr=errors, fmt="o", color="black", capsize=4)
        ax.set_xticks(x, labels)
        ax.set_title(title)
        ax.grid(alpha=0.3)
    axes[0].axhline(report["success_target"] * 100, color="tab:red", ls="--", lw=1, label="target")
    axes[0].legend(loc="lower left", fontsize=8)
    fig.suptitle(
        f"the recipe over {len(runs)} training seeds "
        f"({report['forests']['count']} held-out forests)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _parse_run(text: str) -> tuple[str, Path]:
    label, sep, path = text.partition("=")
    if not sep or not label or not path:
        raise argparse.ArgumentTypeError(
            f"--run {text!r}: expected LABEL=RUN_DIR (or LABEL=MODEL.zip), e.g. s0=runs/v4_s0."
        )
    return label, Path(path)


def main(argv: Sequence[str] | None = None) -> int:
    from uav_nav_gym.config import PRESET_NAMES, PRESET_NAMES_3D
    from uav_nav_gym.seeding import DEVELOPMENT_TEST

    parser = argparse.ArgumentParser(
        prog="python -m train.recipe",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--run",
        type=_parse_run,
        action="append",
        required=True,
        metavar="LABEL=RUN_DIR",
        help="a run of the recipe (repeat)",
    )
    parser.add_argument("--episodes", type=int, default=DEFAULT_EPISODES)
    parser.add_argument("--preset", choices=PRESET_NAMES + PRESET_NAMES_3D, default="default")
    parser.add_argument(
        "--seed-offset", type=int, default=DEVELOPMENT_TEST.start, help="first test forest"
    )
    parser.add_argument("--success-target", type=float, default=SUCCESS_TARGET)
    parser.add_argument("--out", type=Path, help="report .json (and .md, .png beside it)")
    parser.add_argument("--no-progress-bar", action="store_true")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes {args.episodes}: expected at least 1 test forest.")
    labels = [label for label, _ in args.run]
    if len(set(labels)) != len(labels):
        parser.error(f"--run labels {labels} repeat: give each run its own label.")
    seeds = list(range(args.seed_offset, args.seed_offset + args.episodes))
    try:
        runs = [
            fly_run(label, path, args.preset, seeds, not args.no_progress_bar)
            for label, path in args.run
        ]
        report = summarise(runs, args.success_target)
    except (ValueError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    report["preset"] = args.preset
    table = markdown(report)
    print(table, end="")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=1, allow_nan=True))
        args.out.with_suffix(".md").write_text(table)
        figure(report, args.out.with_suffix(".png"))
        print(f"wrote {args.out}, {args.out.with_suffix('.md')}, {args.out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
