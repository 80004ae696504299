"""The 3D flights runner (evaluation/flights3d.py): its table against scipy's Wilson
intervals, its rows written as it goes, and a rerun that skips what is done."""

from __future__ import annotations

import csv

import pytest
from scipy.stats import binomtest

from evaluation import flights3d


def _row(pilot: str, seed: int, outcome: str, needs: bool) -> dict:
    return {"pilot": pilot, "seed": seed, "outcome": outcome, "needs_altitude_change": needs}


def test_the_summary_counts_and_intervals_are_scipys() -> None:
    rows = [_row("mpc", s, "success" if s != 3 else "collision", s % 2 == 0) for s in range(8)]
    rows += [_row("apf", s, "success" if s < 2 else "timeout", s % 2 == 0) for s in range(8)]
    text = flights3d.summary(rows, ["mpc", "apf"])
    ci = binomtest(7, 8).proportion_ci(method="wilson")
    assert f"7/8 = 88% [{ci.low:.0%}, {ci.high:.0%}]" in text
    # Split by the route check: mpc missed seed 3, which does not need altitude changes.
    assert "| mpc | 7/8" in text and "4/4 = 100%" in text and "3/4 = 75%" in text
    assert "| apf | 2/8" in text and "| 0 | 6 |" in text
    assert "mpc alone reached the goal on 5, apf alone on 0" in text


def test_bad_arguments_say_what_was_expected() -> None:
    with pytest.raises(SystemExit, match="expected some of"):
        flights3d.main(["--pilots", "sac"])
    with pytest.raises(SystemExit, match="FIRST-LAST"):
        flights3d.main(["--seeds", "ten"])


def test_rows_are_written_as_it_goes_and_a_rerun_skips_them(tmp_path, monkeypatch) -> None:
    flown: list[tuple[str, int]] = []

    def fake_fly(env, pilot, seed):
        flown.append((pilot, seed))
        row = dict.fromkeys(flights3d.FIELDS, 0)
        row.update(pilot=pilot, seed=seed, outcome="success", needs_altitude_change=True)
        return row

    monkeypatch.setattr(flights3d, "fly", fake_fly)
    out = tmp_path / "run"
    flights3d.main(["--pilots", "mpc,apf", "--seeds", "5-6", "--out", str(out)])
    assert flown == [("mpc", 5), ("apf", 5), ("mpc", 6), ("apf", 6)]
    flights3d.main(["--pilots", "mpc,apf", "--seeds", "5-7", "--out", str(out)])
    assert flown[4:] == [("mpc", 7), ("apf", 7)]
    with (out / "episodes.csv").open() as handle:
        assert len(list(csv.DictReader(handle))) == 6
    assert "| mpc | 3/3" in (out / "summary.md").read_text()


def test_one_real_flight_fills_every_field() -> None:
    import gymnasium as gym

    env = gym.make("UAVForest3D-v0")
    row = flights3d.fly(env, "apf", 1000)
    assert set(row) == set(flights3d.FIELDS)
    assert row["outcome"] in ("success", "collision", "out_of_bounds", "timeout")
    assert row["steps"] > 0 and row["path_length_m"] > 0
