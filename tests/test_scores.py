"""evaluation.measurement.scores on rows with closed-form answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evaluation.measurement.scores import speed_error, spl, time_score


def test_spl_rows():
    # A success along a path 25% longer than the optimum: 1 / 1.25.
    assert spl(True, 20.0, 25.0) == pytest.approx(0.8)
    # Along the optimum, or "shorter" than it (entered the goal sphere in 3D first): 1.
    assert spl(True, 20.0, 20.0) == 1.0
    assert spl(True, 20.0, 19.0) == 1.0
    # A failure scores 0 whatever the lengths, also when no path exists.
    assert spl(False, 20.0, 5.0) == 0.0
    assert spl(False, math.inf, 5.0) == 0.0
    # Started inside the goal region.
    assert spl(True, 0.0, 0.0) == 1.0
    assert spl(True, 0.0, 3.0) == 0.0
    # A success where the optimal path found none: undefined.
    assert math.isnan(spl(True, math.inf, 30.0))
    assert math.isnan(spl(True, math.nan, 30.0))


def test_time_score_rows():
    # d* = 30 m at 2 m/s: T* = 15 s; flown in 20 s -> 0.75.
    assert time_score(True, 30.0, 2.0, 20.0) == pytest.approx(0.75)
    # Faster than commanded: capped at 1.
    assert time_score(True, 30.0, 2.0, 10.0) == 1.0
    assert time_score(False, 30.0, 2.0, 20.0) == 0.0
    assert math.isnan(time_score(True, math.inf, 2.0, 20.0))
    assert time_score(True, 0.0, 1.0, 0.0) == 1.0
    assert time_score(np.bool_(True), 12.0, 4.0, 6.0) == pytest.approx(0.5)


def test_slow_share_counts_the_steps_below_80_percent_of_the_command():
    from evaluation.measurement.scores import slow_share

    assert slow_share([0.0, 1.0, 2.0, 1.6, 1.59], 2.0) == pytest.approx(3 / 5)
    assert slow_share([1.0, 1.0], 1.0) == 0.0
    assert math.isnan(slow_share([], 1.0))
    with pytest.raises(ValueError, match="fraction"):
        slow_share([1.0], 1.0, fraction=0.0)


def test_speed_error_rows():
    assert speed_error([1.0, 2.0, 3.0], 2.0) == pytest.approx(2.0 / 3.0)
    assert speed_error(np.full(10, 1.5), 1.5) == 0.0
    assert speed_error([0.0, 0.0], 3.0) == pytest.approx(3.0)
    assert math.isnan(speed_error([], 1.0))


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: spl(True, 10.0, -1.0), "path_length"),
        (lambda: spl(True, -1.0, 10.0), "d_star"),
        (lambda: spl(1, 10.0, 10.0), "success"),
        (lambda: time_score(True, 10.0, 0.0, 10.0), "target_speed"),
        (lambda: time_score(True, 10.0, 1.0, math.nan), "motion_time"),
        (lambda: speed_error([1.0, math.nan], 1.0), "speeds"),
        (lambda: speed_error([1.0], -1.0), "target_speed"),
    ],
)
def test_bad_inputs_name_the_argument(call, name):
    with pytest.raises(ValueError, match=name):
        call()
