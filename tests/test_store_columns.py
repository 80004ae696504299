"""episodes.csv written before a metric column was added still resumes."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from evaluation.store import ADDED_COLUMNS, COLUMNS, EpisodeLog


def _write(path: Path, columns: tuple[str, ...], values: dict[str, str]) -> None:
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        writer.writerow({c: values.get(c, "1.0") for c in columns})


VALUES = {
    "planner": "apf",
    "seed": "1000",
    "cell": "default",
    "preset": "default",
    "condition": "nominal",
    "success": "True",
    "collision": "False",
    "out_of_bounds": "False",
    "timeout": "False",
    "steps": "300",
    "error": "",
}


def test_a_file_without_the_added_columns_resumes_and_is_rewritten_with_them(tmp_path):
    path = tmp_path / "episodes.csv"
    old = tuple(c for c in COLUMNS if c not in ADDED_COLUMNS)
    assert len(old) == len(COLUMNS) - len(ADDED_COLUMNS) > 0
    _write(path, old, VALUES)
    log = EpisodeLog(path, resume=True)
    (row,) = log.rows()
    assert row["steps"] == 300 and row["success"] is True
    assert math.isnan(row["tilt_limit_share"])  # unknown, not zero
    with path.open(newline="") as handle:
        assert tuple(csv.DictReader(handle).fieldnames or ()) == COLUMNS


def test_a_file_from_before_the_newest_added_column_resumes(tmp_path):
    # Written with tilt_limit_share but before slow_share existed (release 0.3.0).
    path = tmp_path / "episodes.csv"
    _write(path, tuple(c for c in COLUMNS if c != "slow_share"), VALUES)
    (row,) = EpisodeLog(path, resume=True).rows()
    assert row["tilt_limit_share"] == 1.0 and math.isnan(row["slow_share"])


def test_a_file_of_another_shape_is_refused_with_the_way_out(tmp_path):
    path = tmp_path / "episodes.csv"
    _write(path, COLUMNS[:-3], VALUES)
    with pytest.raises(ValueError, match="without --resume"):
        EpisodeLog(path, resume=True)
