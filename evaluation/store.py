"""The results folder on disk: ``episodes.csv`` and ``trajectories/*.npz``.

``episodes.csv`` has one row per (planner, seed, cell): the key, the cell's axes (preset,
condition, tree density, share of 3D obstacles, commanded speed), the task's measures
from the true forest (``d_star`` ... ``speed_error``, :data:`TASK_COLUMNS`), every field of
:class:`uav_nav_gym.metrics.EpisodeMetrics`, and ``error`` (empty unless the episode
raised; then the measured fields are empty and ``success`` is False). Rows are appended and
flushed as episodes finish, so an interrupted run keeps what it finished. Floats are
written with ``repr``, which round-trips exactly, so reruns compare equal to the bit.

``trajectories/<cell>__<planner>__<seed>.npz`` holds one episode's true trajectory, the
ground-truth forest it flew through (for figures only; in the 3D world its capsules,
spheres and terrain) and the policy's ``diagnostics`` snapshots, as plain arrays (no
pickle): ``snapshot<i>__<key>``.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from evaluation.plan import Key
from uav_nav_gym.metrics import EpisodeMetrics

KEY_COLUMNS: tuple[str, ...] = ("planner", "seed", "cell")
CELL_COLUMNS: tuple[str, ...] = ("preset", "condition", "density", "clutter", "target_speed")
"""The cell's axes: preset and condition names, trees per m^2, the share of 3D obstacles
(3D world; empty in 2D), commanded speed [m/s]."""
TASK_COLUMNS: tuple[str, ...] = (
    "d_star",
    "straight_distance",
    "tortuosity",
    "narrowest_gap",
    "traversability",
    "spl",
    "time_score",
    "speed_error",
    "slow_share",
)
"""Measured on the true forest (never seen by a pilot): see :mod:`evaluation.measurement.task`."""
METRIC_COLUMNS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(EpisodeMetrics))
MEASURED_COLUMNS: tuple[str, ...] = (*TASK_COLUMNS, *METRIC_COLUMNS)
"""Every column an errored episode leaves empty."""
COLUMNS: tuple[str, ...] = (*KEY_COLUMNS, *CELL_COLUMNS, *MEASURED_COLUMNS, "error")
COMPUTE_COLUMNS: tuple[str, ...] = ("compute_ms_mean", "compute_ms_p99")
ADDED_COLUMNS: tuple[str, ...] = ("tilt_limit_share", "slow_share", "clutter")
"""Columns added since episodes.csv last changed shape: a file without them still
resumes (its rows read the metrics as NaN, unknown, and ``clutter`` as None, a 2D cell)
and is rewritten with every column."""
"""Wall-clock columns: they differ between runs; every other column is reproducible."""

Row = dict[str, Any]

# EpisodeMetrics is declared under `from __future__ import annotations`, so field types
# are the strings of their annotations.
_PARSERS = {"bool": lambda text: text == "True", "int": int, "float": float}
_METRIC_TYPES = {f.name: str(f.type) for f in dataclasses.fields(EpisodeMetrics)}
_METRIC_TYPES.update(dict.fromkeys(TASK_COLUMNS, "float"))


def row_key(row: Mapping[str, Any]) -> Key:
    """(planner, seed, cell) of a row."""
    return (str(row["planner"]), int(row["seed"]), str(row["cell"]))


def parse_row(raw: Mapping[str, str]) -> Row:
    """A CSV row with typed values (metrics of an errored episode become NaN/False)."""
    row: Row = {
        "planner": raw["planner"],
        "seed": int(raw["seed"]),
        "cell": raw["cell"],
        "preset": raw["preset"],
        "condition": raw["condition"],
        "density": float(raw["density"]),
        "clutter": float(raw["clutter"]) if raw.get("clutter") else None,
        "target_speed": float(raw["target_speed"]),
    }
    errored = bool(raw.get("error"))
    for name in MEASURED_COLUMNS:
        kind = _METRIC_TYPES[name]
        text = raw.get(name, "")
        if text == "":
            row[name] = False if kind == "bool" else math.nan
        else:
            row[name] = _PARSERS[kind](text)
    row["error"] = raw.get("error", "") if errored else ""
    return row


class EpisodeLog:
    """``episodes.csv``, appended one flushed row at a time.

    Opening it fresh truncates the file. Opening it with ``resume=True`` keeps the rows of
    finished episodes and drops the rows that recorded an error, so those episodes are
    flown again (the error may have been fixed since).
    """

    def __init__(self, path: Path, resume: bool) -> None:
        self.path = path
        self._rows: dict[Key, Row] = {}
        path.parent.mkdir(parents=True, exist_ok=True)
        if resume and path.exists():
            for row in self._read():
                if not row["error"]:
                    self._rows[row_key(row)] = row
        self._rewrite(self._rows.values())

    def _read(self) -> list[Row]:
        with self.path.open(newline="") as handle:
            reader = csv.DictReader(handle)
            header = tuple(reader.fieldnames or ())
            missing = set(COLUMNS) - set(header)
            in_order = tuple(c for c in COLUMNS if c not in missing)
            if header != in_order or not missing <= set(ADDED_COLUMNS):
                raise ValueError(
                    f"{self.path} has columns {list(header)}, expected {list(COLUMNS)}: it was "
                    "written by another version of the evaluation. Move it away, or run "
                    "without --resume to start over."
                )
            return [parse_row(raw) for raw in reader]

    def _rewrite(self, rows: Iterable[Row]) -> None:
        # Written to a temporary file and renamed, so a crash never leaves half a file.
        temporary = self.path.with_suffix(".csv.tmp")
        with temporary.open("w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=COLUMNS)
            writer.writeheader()
            for row in rows:
                writer.writerow(_csv_values(row))
        os.replace(temporary, self.path)

    @property
    def done(self) -> set[Key]:
        """Keys of the rows already in the file."""
        return set(self._rows)

    def rows(self) -> list[Row]:
        """All rows, in the order they were written."""
        return list(self._rows.values())

    def append(self, row: Row) -> None:
        """Add one row and flush it to disk."""
        self._rows[row_key(row)] = row
        with self.path.open("a", newline="") as handle:
            csv.DictWriter(handle, fieldnames=COLUMNS).writerow(_csv_values(row))
            handle.flush()

    def sort(self, order: list[Key]) -> None:
        """Rewrite the file with the rows in ``order`` first (then any others), so runs
        with different worker counts write identical files."""
        rank = {key: index for index, key in enumerate(order)}
        rows = sorted(self._rows.values(), key=lambda row: rank.get(row_key(row), len(rank)))
        self._rows = {row_key(row): row for row in rows}
        self._rewrite(rows)


def _csv_values(row: Mapping[str, Any]) -> dict[str, str]:
    values: dict[str, str] = {}
    for name in COLUMNS:
        value = row.get(name)
        if value is None or (row.get("error") and isinstance(value, float) and math.isnan(value)):
            values[name] = ""  # an errored episode has no metrics, rather than NaN ones
        else:
            values[name] = repr(value) if isinstance(value, float) else str(value)
    return values


# ---------------------------------------------------------------------------- trajectories
TRAJECTORY_DIR = "trajectories"
WORLD3D_ARRAYS: tuple[str, ...] = (
    "capsules", "spheres", "heights", "terrain_origin", "terrain_cell",
)  # fmt: skip
"""The true 3D shapes a trajectory of the 3D world carries (:attr:`Trajectory.world3d`)."""


def trajectory_path(out_dir: Path, key: Key) -> Path:
    """Where the trajectory of episode ``key`` is saved."""
    planner, seed, cell = key
    return out_dir / TRAJECTORY_DIR / f"{cell}__{planner}__{seed}.npz"


def save_trajectory(path: Path, payload: Mapping[str, np.ndarray]) -> None:
    """Write a payload built by :func:`evaluation.worker.trajectory_payload`."""
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(path.stem + ".tmp.npz")
    np.savez_compressed(temporary, **payload)
    os.replace(temporary, path)


@dataclass
class Trajectory:
    """One saved episode, as the figures need it.

    Attributes:
        positions, velocities: (K+1, 3) true world trajectory [m], [m/s].
        trees: (N, 4) ground-truth trunks [x, y, radius, height]; start, goal: (3,) [m].
        metrics: the EpisodeMetrics fields of the episode.
        snapshots: (step, diagnostics) pairs of the policy's belief.
        world3d: in the 3D world, the true shapes (``trees`` is then empty):
            ``capsules`` (N, 7), ``spheres`` (M, 4), ``heights`` (nx + 1, ny + 1),
            ``terrain_origin`` (2,) and ``terrain_cell`` () [m]; None in the 2D world.
    """

    planner: str
    cell: str
    preset: str
    seed: int
    control_period: float
    positions: np.ndarray
    velocities: np.ndarray
    trees: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    metrics: dict[str, Any]
    snapshots: list[tuple[int, dict[str, Any]]] = field(default_factory=list)
    world3d: dict[str, np.ndarray] | None = None

    @property
    def outcome(self) -> str:
        """success, collision, out_of_bounds or timeout."""
        for name in ("success", "collision", "out_of_bounds", "timeout"):
            if self.metrics.get(name):
                return name
        return "unknown"

    @property
    def times(self) -> np.ndarray:
        """(K+1,) time of each position [s]."""
        return np.arange(len(self.positions)) * self.control_period

    @property
    def speeds(self) -> np.ndarray:
        """(K+1,) true speed [m/s]."""
        return np.linalg.norm(self.velocities, axis=1)


def load_trajectory(path: Path) -> Trajectory:
    """Read a file written by :func:`save_trajectory`."""
    with np.load(path, allow_pickle=False) as data:
        arrays = {name: data[name] for name in data.files}
    metrics = {
        name.removeprefix("metric__"): arrays[name].item()
        for name in arrays
        if name.startswith("metric__")
    }
    steps = [int(step) for step in arrays.get("snapshot_steps", np.zeros(0, dtype=int))]
    snapshots: list[tuple[int, dict[str, Any]]] = [(step, {}) for step in steps]
    for name, value in arrays.items():
        if not name.startswith("snapshot") or name == "snapshot_steps":
            continue
        index, _, key = name.removeprefix("snapshot").partition("__")
        snapshots[int(index)][1][key] = value.item() if value.ndim == 0 else value
    return Trajectory(
        planner=str(arrays["planner"].item()),
        cell=str(arrays["cell"].item()),
        preset=str(arrays["preset"].item()),
        seed=int(arrays["seed"].item()),
        control_period=float(arrays["control_period"].item()),
        positions=arrays["positions"],
        velocities=arrays["velocities"],
        trees=arrays["trees"].reshape(-1, 4),
        start=arrays["start"],
        goal=arrays["goal"],
        metrics=metrics,
        snapshots=snapshots,
        world3d={k: arrays[k] for k in WORLD3D_ARRAYS} if "capsules" in arrays else None,
    )
