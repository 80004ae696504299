"""evaluation.reporting.statistics against closed forms and hand-computed tests."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy import stats

from evaluation.reporting.statistics import (
    PairedDifference,
    format_difference,
    mean_interval,
    paired_difference,
    stratified_interval,
    wilson_interval,
)


def wilson_closed_form(k, n, z):
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return centre - half, centre + half


@pytest.mark.parametrize(("k", "n"), [(0, 10), (3, 10), (10, 10), (47, 50), (1, 1)])
@pytest.mark.parametrize(
    ("confidence", "z"), [(0.95, 1.959963984540054), (0.9, 1.6448536269514722)]
)
def test_wilson_matches_its_closed_form(k, n, confidence, z):
    interval = wilson_interval(k, n, confidence)
    low, high = wilson_closed_form(k, n, z)
    assert interval.low == pytest.approx(max(low, 0.0), abs=1e-12)
    assert interval.high == pytest.approx(min(high, 1.0), abs=1e-12)
    assert interval.rate == k / n


def test_wilson_rejects_bad_counts():
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(11, 10)
    with pytest.raises(ValueError, match="n="):
        wilson_interval(0, 0)
    with pytest.raises(ValueError, match="confidence"):
        wilson_interval(1, 2, confidence=95)


def test_bootstrap_interval_covers_the_mean_and_shrinks_with_n():
    rng = np.random.default_rng(1)
    small = rng.exponential(2.0, 20)
    large = rng.exponential(2.0, 2000)
    a, b = mean_interval(small), mean_interval(large)
    for sample, est in ((small, a), (large, b)):
        assert est.low < sample.mean() < est.high
        assert est.mean == pytest.approx(sample.mean())
        assert est.n == len(sample)
    # Width ~ 1 / sqrt(n): 100x the data, ~10x narrower.
    assert (b.high - b.low) < (a.high - a.low) / 5
    # For large n the bootstrap agrees with the normal interval 2 * 1.96 * sd / sqrt(n).
    normal = 2 * 1.96 * large.std(ddof=1) / math.sqrt(len(large))
    assert b.high - b.low == pytest.approx(normal, rel=0.15)


def test_bootstrap_is_deterministic_with_a_seed():
    values = np.random.default_rng(2).normal(size=30)
    assert mean_interval(values, seed=7) == mean_interval(values, seed=7)
    assert mean_interval(values, seed=7) != mean_interval(values, seed=8)


def test_mean_interval_fallbacks():
    none = mean_interval([])
    assert math.isnan(none.mean) and none.n == 0
    one = mean_interval([3.0])
    assert one.mean == 3.0 and math.isnan(one.low) and math.isnan(one.high)
    constant = mean_interval([2.5] * 8)
    assert (constant.low, constant.mean, constant.high) == (2.5, 2.5, 2.5)
    with pytest.raises(ValueError, match="finite"):
        mean_interval([1.0, math.inf])


def exact_wilcoxon_p(d):
    """Two-sided exact signed-rank p by enumerating all 2^n sign patterns (no ties)."""
    ranks = np.argsort(np.argsort(np.abs(d))) + 1
    w_plus = ranks[d > 0].sum()
    total = ranks.sum()
    stat = min(w_plus, total - w_plus)
    count = sum(
        1
        for signs in itertools.product((0, 1), repeat=len(d))
        if min(s := int(np.dot(signs, ranks)), total - s) <= stat
    )
    return count / 2 ** len(d)


def test_wilcoxon_p_matches_a_hand_computed_case():
    # All five differences positive: W- = 0; P = 2 / 2^5 = 0.0625.
    diff = paired_difference([2, 3, 4, 5, 6], [1, 1, 1, 1, 1])
    assert diff.p_value == pytest.approx(0.0625)
    assert diff.mean == pytest.approx(3.0) and diff.n == 5
    # Ranks 1..5 with the third negative: W- = 3; subsets of {1..5} summing to <= 3 are
    # {}, {1}, {2}, {3}, {1, 2}: P = 2 * 5 / 32.
    d = np.array([1.0, 2.0, -3.0, 4.0, 5.0])
    diff = paired_difference(d, np.zeros(5))
    assert diff.p_value == pytest.approx(2 * 5 / 32)
    assert diff.p_value == pytest.approx(exact_wilcoxon_p(d))


def test_wilcoxon_on_a_larger_random_sample_matches_enumeration():
    d = np.random.default_rng(3).normal(0.4, 1.0, 12)
    assert paired_difference(d, np.zeros(12)).p_value == pytest.approx(exact_wilcoxon_p(d))


def test_paired_difference_edge_cases():
    zero = paired_difference([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert zero.p_value == 1.0 and zero.mean == 0.0 and (zero.low, zero.high) == (0.0, 0.0)
    one = paired_difference([5.0], [3.0])
    assert one.mean == 2.0 and one.p_value == 1.0 and one.n == 1
    empty = paired_difference([], [])
    assert empty.n == 0 and math.isnan(empty.p_value)
    with pytest.raises(ValueError, match="pair up"):
        paired_difference([1.0, 2.0], [1.0])


def test_paired_difference_sees_a_clear_shift():
    rng = np.random.default_rng(4)
    b = rng.uniform(20, 40, 50)
    a = b - 4.0 + rng.normal(0, 1.0, 50)
    diff = paired_difference(a, b)
    assert diff.low < -4.0 < diff.high or abs(diff.mean + 4.0) < 0.5
    assert diff.high < 0 and diff.p_value < 1e-6


def test_format_difference():
    diff = PairedDifference(mean=-4.0, low=-4.6, high=-3.4, p_value=1e-8, n=50)
    assert format_difference("MPC - APF motion time", diff, "s") == (
        "MPC - APF motion time: -4.0 s [-4.6, -3.4], p < 1e-6, n = 50"
    )
    diff = PairedDifference(mean=0.0123, low=-0.004, high=0.031, p_value=0.21, n=12)
    assert (
        format_difference("a - b spl", diff) == "a - b spl: 0.012 [-0.004, 0.031], p = 0.21, n = 12"
    )
    diff = PairedDifference(mean=1.0, low=math.nan, high=math.nan, p_value=math.nan, n=1)
    assert format_difference("x", diff, "m") == "x: 1 m [n/a, n/a], p = n/a, n = 1"


def _brute_stratified(columns, statistic, resamples, seed, confidence=0.95):
    """The stratified bootstrap written out: every task's runs redrawn on their own."""
    rng = np.random.default_rng(seed)
    values = []
    for _ in range(resamples):
        drawn = np.concatenate([c[rng.integers(0, len(c), len(c))] for c in columns])
        values.append(stats.trim_mean(drawn, 0.25) if statistic == "iqm" else drawn.mean())
    tail = 100 * (1 - confidence) / 2
    return np.percentile(values, [tail, 100 - tail])


@pytest.mark.parametrize("statistic", ["mean", "iqm"])
def test_stratified_interval_matches_a_written_out_bootstrap(statistic):
    rng = np.random.default_rng(3)
    columns = [rng.normal(200.0, 25.0, size=3) for _ in range(40)]
    estimate = stratified_interval(columns, statistic)
    low, high = _brute_stratified(columns, statistic, 4000, seed=11)
    everything = np.concatenate(columns)
    expected = stats.trim_mean(everything, 0.25) if statistic == "iqm" else everything.mean()
    assert estimate.mean == pytest.approx(expected)
    assert estimate.n == 120 and estimate.method == "stratified percentile"
    width = high - low
    # Two independent Monte Carlo draws of the same interval: within a tenth of its width.
    assert estimate.low == pytest.approx(low, abs=0.1 * width)
    assert estimate.high == pytest.approx(high, abs=0.1 * width)


def test_stratified_interval_keeps_each_task_whole():
    # Runs almost agree within each forest and forests differ a lot: a pooled bootstrap
    # would mix the forests (an interval about +-0.2 wide), the stratified one redraws
    # each forest's runs only, so only their small spread shows.
    columns = [[0.0, 0.0, 0.03], [1.0, 1.0, 0.97]] * 10
    estimate = stratified_interval(columns, "mean")
    assert estimate.mean == pytest.approx(0.5)
    assert 0.49 < estimate.low < 0.5 < estimate.high < 0.51
    # Runs that agree everywhere: every resample is the data.
    steady = stratified_interval([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], "mean")
    assert (steady.mean, steady.low, steady.high, steady.method) == (0.5, 0.5, 0.5, "constant")


def test_stratified_interval_iqm_is_the_mean_of_the_middle_half():
    columns = [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0, 8.0]]
    assert stratified_interval(columns, "iqm").mean == pytest.approx(4.5)
    assert stratified_interval(columns, "mean").mean == pytest.approx(4.5)
    assert stratified_interval([[1.0, 2.0, 3.0, 100.0]], "iqm").mean == pytest.approx(2.5)


def test_stratified_interval_covers_the_true_mean():
    rng = np.random.default_rng(5)
    covered = 0
    for trial in range(60):
        columns = [rng.normal(10.0, 2.0, size=3) for _ in range(30)]
        estimate = stratified_interval(columns, "mean", seed=trial)
        covered += estimate.low <= 10.0 <= estimate.high
    assert 50 <= covered <= 60  # nominal 95%: 57 expected


def test_stratified_interval_edge_cases_and_errors():
    assert math.isnan(stratified_interval([[], []]).mean)
    single = stratified_interval([[3.0], []])
    assert single.mean == 3.0 and math.isnan(single.low) and single.method == "undefined"
    # A task with one score is kept (its value counts) but resamples to itself.
    mixed = stratified_interval([[5.0], [1.0, 2.0, 3.0]], "mean")
    assert mixed.mean == pytest.approx(11.0 / 4) and mixed.low < mixed.mean < mixed.high
    assert mixed.low >= (5.0 + 3.0) / 4 and mixed.high <= (5.0 + 9.0) / 4
    with pytest.raises(ValueError, match="non-finite"):
        stratified_interval([[1.0, math.nan]])
    with pytest.raises(ValueError, match="statistic"):
        stratified_interval([[1.0, 2.0]], "median")
