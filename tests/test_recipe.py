"""train.recipe: the report of a recipe over its training seeds."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pytest

from planners.ppo.policy import DEFAULT_MODEL
from train import recipe
from train.recipe import FLIGHT_FIGURES, RunFlights, fly_run, markdown, summarise


def _flights(successes, energy=200.0, first=10):
    rows = []
    for k, ok in enumerate(successes):
        rows.append(
            {
                "seed": first + k,
                "success": ok,
                "energy": energy + k if ok else 999.0,
                "speed_error": 0.1,
                "jerk_integral": 50.0,
                "path_length": 30.0 if ok else math.nan,
            }
        )
    return tuple(rows)


def test_summary_per_run_and_across_runs():
    runs = [
        RunFlights("s0", Path("a.zip"), _flights([True] * 20)),
        RunFlights("s1", Path("b.zip"), _flights([True] * 18 + [False] * 2)),
    ]
    report = summarise(runs)
    first, second = report["runs"]
    assert first["success_rate"] == 1.0 and second["success_rate"] == 0.9
    assert second["failed_seeds"] == [28, 29]
    assert first["reaches_target"] and not second["reaches_target"]
    assert not report["every_run_reaches_target"]
    # The flight figures over the successes only: the failed flights' 999 never enter.
    assert first["energy"] == pytest.approx(200 + 9.5)
    assert second["energy"] == pytest.approx(200 + 8.5)
    across = report["across_runs"]
    assert across["success_rate"]["value"] == pytest.approx(38 / 40)
    assert across["success_rate"]["low"] < 0.95 < across["success_rate"]["high"] <= 1.0
    assert across["energy"]["n"] == 38
    assert 200 < across["energy"]["low"] <= across["energy"]["value"] <= across["energy"]["high"]
    assert across["speed_error"]["n"] == 40
    assert across["speed_error"]["method"] == "constant"
    table = markdown(report)
    assert "| s1 | 90% [" in table and "not every run reaches 95%" in table
    assert all(label in table for _, label in FLIGHT_FIGURES)


def test_summary_refuses_runs_on_other_forests():
    runs = [
        RunFlights("s0", Path("a.zip"), _flights([True] * 4, first=10)),
        RunFlights("s1", Path("b.zip"), _flights([True] * 4, first=11)),
    ]
    with pytest.raises(ValueError, match="same --episodes and --seed-offset"):
        summarise(runs)
    with pytest.raises(ValueError, match="at least one --run"):
        summarise([])


def test_cli_refuses_bad_runs(tmp_path, capsys):
    with pytest.raises(SystemExit):
        recipe.main(["--run", "no-label"])
    assert "expected LABEL=RUN_DIR" in capsys.readouterr().err
    assert recipe.main(["--run", f"s0={tmp_path}", "--episodes", "2"]) == 2
    assert "train.select_checkpoint" in capsys.readouterr().err


def test_flights_are_cached_beside_the_run_and_read_back(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(DEFAULT_MODEL, run / "selected_model.zip")
    seeds = [2_000_000, 2_000_001]
    flown = fly_run("s0", run, "default", seeds, progress=False)
    assert flown.seeds == tuple(seeds)
    cache = next(run.glob("recipe_test_default_2_2000000.json"))
    stored = json.loads(cache.read_text())
    assert [f["seed"] for f in stored["flights"]] == seeds
    # The same flights come back from the file: mark it and read it again.
    stored["flights"][0]["energy"] = -1.0
    cache.write_text(json.dumps(stored))
    again = fly_run("s0", run, "default", seeds, progress=False)
    assert again.flights[0]["energy"] == -1.0
    assert again.flights[1] == flown.flights[1]
    report_path = tmp_path / "report.json"
    assert (
        recipe.main(
            [
                "--run",
                f"s0={run}",
                "--episodes",
                "2",
                "--out",
                str(report_path),
                "--no-progress-bar",
            ]
        )
        == 0
    )
    assert report_path.with_suffix(".png").stat().st_size > 0
    assert "| s0 |" in report_path.with_suffix(".md").read_text()
