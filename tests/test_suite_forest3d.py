"""The forest3d suite: its grid, a tiny 3D cell flown end to end through the evaluation
machinery (rows, summary with Wilson intervals and paired success, figures), and a
resumed run that flies only what is missing."""

from __future__ import annotations

import csv
import dataclasses
import json

import pytest
from scipy.stats import binomtest

from evaluation import cells as cells_module
from evaluation import worker
from evaluation.cells import Cell
from evaluation.cli import main
from evaluation.suites import get_suite
from uav_nav_gym.config import Forest3DConfig, preset

PNG = b"\x89PNG\r\n\x1a\n"


def test_the_suite_is_density_x_share_of_3d_obstacles_x_speed_in_the_3d_world():
    suite = get_suite("forest3d")
    cells = suite.cells()
    assert [c.name for c in cells] == [
        f"forest3d_d{d:g}_c{c:g}_v{v:g}" for d in (0.06, 0.11) for c in (0.3, 0.9) for v in (1, 2)
    ]
    assert suite.planners == PILOTS
    assert any("PPO" in note for note in suite.notes)
    config = cells[3].config()
    assert config.world == "forest3d" and config.target_speed == 2.0
    assert (config.forest3d.density, config.forest3d.clutter) == (0.06, 0.9)
    # Every other knob of the generator stays at its default.
    assert dataclasses.replace(config.forest3d, density=0.11, clutter=0.9) == Forest3DConfig()
    assert cells[3].axes()["clutter"] == 0.9 and not cells[3].fixed_forest


def test_a_2d_cell_has_no_share_of_3d_obstacles():
    with pytest.raises(ValueError, match="3D world"):
        Cell("default", clutter=0.5)
    assert Cell("default").axes()["clutter"] is None


def test_a_bad_3d_axis_exits_saying_what_is_valid(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["--suite", "forest3d", "--clutters", "1.5", "--out", str(tmp_path)])
    assert "--clutters" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--preset", "default", "--clutters", "0.5", "--out", str(tmp_path)])
    assert "3D world" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--preset", "default", "--planners", "mpc_columns", "--out", str(tmp_path)])
    assert "3D world only" in capsys.readouterr().err


def _tiny(monkeypatch):
    """The forest3d preset shrunk to a 4 m forest flown in at most 8 s: a few dozen steps."""
    base = preset("forest3d")
    small = dataclasses.replace(
        base,
        time_limit=8.0,
        forest3d=dataclasses.replace(base.forest3d, length=4.0, log_length_range=(1.0, 2.0)),
    )
    monkeypatch.setattr(
        cells_module, "preset_config", lambda name: small if name == "forest3d" else preset(name)
    )


def _rows(out):
    with (out / "episodes.csv").open() as handle:
        return list(csv.DictReader(handle))


# The suite's pilots, the PPO with its 3D model among them.
PILOTS = ("mpc", "mpc_columns", "apf", "ppo", "oracle")
ARGV = ["--suite", "forest3d", "--densities", "0.06", "--clutters", "0.9", "--speeds", "2"]
ARGV += ["--workers", "1", "--seed", "1000"]


def test_a_tiny_3d_cell_runs_end_to_end_and_resume_flies_only_what_is_missing(
    tmp_path, monkeypatch
):
    _tiny(monkeypatch)
    assert main([*ARGV, "--episodes", "1", "--out", str(tmp_path)]) == 0
    rows = _rows(tmp_path)
    assert [(r["planner"], r["cell"]) for r in rows] == [
        (p, "forest3d_d0.06_c0.9_v2") for p in PILOTS
    ]
    assert all(r["error"] == "" for r in rows), [r["error"] for r in rows]
    for row in rows:
        assert row["clutter"] == "0.9" and row["density"] == "0.06"
        assert float(row["d_star"]) >= float(row["straight_distance"]) > 0
        # The 3D narrowest gap: at least the vehicle's diameter, at most the ceiling.
        assert 2 * 0.2 <= float(row["narrowest_gap"]) <= 5.0
    summary = json.loads((tmp_path / "summary.json").read_text())
    cell = summary["cells"]["forest3d_d0.06_c0.9_v2"]
    k = cell["oracle"]["successes"]
    ci = binomtest(k, 1).proportion_ci(method="wilson")
    assert cell["oracle"]["success_rate_interval"] == pytest.approx([ci.low, ci.high])
    assert summary["privileged"] == ["oracle"]
    assert len(summary["paired_success"]["forest3d_d0.06_c0.9_v2"]) == 10  # every pair
    text = (tmp_path / "summary.md").read_text()
    assert "UAVForest3D-v0" in text and "ppo_uavforest3d.zip" in text
    assert "oracle (privileged)" in text and "McNemar" in text
    for name in ("forest3d_success.png", "forest3d_d0.06_c0.9_v2_scene3d.png"):
        assert (tmp_path / "figures" / name).read_bytes()[:8] == PNG

    # Resume with a second seed: the first seed's four flights are not flown again.
    flown = []
    original = worker.run_job

    def counting(job):
        flown.append(job.key)
        return original(job)

    monkeypatch.setattr("evaluation.runner.run_job", counting)
    assert main([*ARGV, "--episodes", "2", "--resume", "--no-figures", "--out", str(tmp_path)]) == 0
    assert sorted(flown) == sorted((p, 1001, "forest3d_d0.06_c0.9_v2") for p in PILOTS)
    assert [r["seed"] for r in _rows(tmp_path)] == ["1000"] * 5 + ["1001"] * 5


def test_paired_success_is_mcnemars_exact_test_on_the_discordant_forests():
    from evaluation.reporting.statistics import paired_success

    a = [True] * 7 + [False] * 2 + [True]
    b = [False] * 6 + [True, False, True, True]
    test = paired_success(a, b)
    assert (test.only_a, test.only_b, test.both, test.neither, test.n) == (6, 1, 2, 1, 10)
    assert test.p_value == pytest.approx(binomtest(6, 7, 0.5).pvalue)
    assert paired_success([True], [True]).p_value == 1.0
    with pytest.raises(ValueError, match="pair up"):
        paired_success([True, False], [True])
