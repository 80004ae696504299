"""train.learning_curves: thresholds, the warm start's prior cost, figure and errors."""

from __future__ import annotations

import json

import pytest

from train.learning_curves import load_curve, main


def _run(tmp_path, name, rows):
    run = tmp_path / name
    run.mkdir()
    (run / "evaluations.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    return run


ROWS = [
    {"timesteps": 0, "training_wall_time_s": 0.0, "success_rate": 0.0, "speed_error": 0.9},
    {"timesteps": 250_000, "training_wall_time_s": 60.0, "success_rate": 0.85},
    {"timesteps": 500_000, "training_wall_time_s": 120.0, "success_rate": 0.92},
    {"timesteps": 750_000, "training_wall_time_s": 180.0, "success_rate": 0.88},
]


def test_first_reaching_and_prior_shift(tmp_path):
    run = _run(tmp_path, "warm", ROWS)
    prior = tmp_path / "bc.json"
    prior.write_text(json.dumps({"env_steps": 100_000, "wall_time_s": 90.0}))
    plain = load_curve("scratch", run)
    assert plain.first_reaching(0.9) == (500_000, 2.0)
    assert plain.first_reaching(0.95) is None
    shifted = load_curve("warm", run, prior)
    # Demonstrations and cloning count on both axes: 100k steps and 1.5 min earlier.
    assert shifted.first_reaching(0.9) == (600_000, 3.5)
    assert shifted.first_reaching(0.0) == (100_000, 1.5)


def test_cli_writes_the_figure_and_the_thresholds(tmp_path, capsys):
    scratch = _run(tmp_path, "scratch", ROWS)
    warm = _run(
        tmp_path, "warm", [dict(r, success_rate=min(1, r["success_rate"] + 0.1)) for r in ROWS]
    )
    out = tmp_path / "curves.png"
    assert main(["--run", f"scratch={scratch}", "--run", f"warm={warm}", "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000
    record = json.loads(out.with_suffix(".json").read_text())
    assert record["scratch"]["env_steps"] == 500_000
    assert record["warm"]["env_steps"] == 250_000 and record["warm"]["minutes"] == 1.0
    assert "not reached" not in capsys.readouterr().out


def test_missing_run_and_unknown_prior_are_clear_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"evaluations\.jsonl does not exist"):
        load_curve("x", tmp_path)
    run = _run(tmp_path, "a", ROWS)
    with pytest.raises(SystemExit):
        main(["--run", f"a={run}", "--prior", "b=nothing.json", "--out", str(tmp_path / "f.png")])
