"""Intervals and paired tests for the evaluation's tables, all from :mod:`scipy.stats`.

- :func:`wilson_interval`: a success rate's Wilson score interval
  (``scipy.stats.binomtest(k, n).proportion_ci(method="wilson")``).
- :func:`mean_interval`: a mean's bootstrap interval (``scipy.stats.bootstrap``, BCa,
  9,999 resamples, seeded; the percentile interval where BCa degenerates).
- :func:`paired_difference`: pilot A minus pilot B on the same forests (the seeds both
  finished): the mean difference, its bootstrap interval, and the two-sided Wilcoxon
  signed-rank p-value (``scipy.stats.wilcoxon``).
- :func:`paired_success`: pilot A against pilot B on the success of the same forests:
  the forests only A reached the goal on, those only B did, and McNemar's exact test
  (``scipy.stats.binomtest`` on the discordant forests, two-sided).
- :func:`stratified_interval`: an aggregate over several runs of a recipe (training
  seeds) and several tasks (forests, cells), with the stratified bootstrap interval of
  Agarwal et al. 2021 (``rliable``'s method): ``scipy.stats.bootstrap`` with one sample
  per task, so each task's runs are resampled on their own; the mean or the
  interquartile mean (``scipy.stats.trim_mean``, 25% cut at each end).
- :func:`format_difference`: "MPC - APF motion time: -4.0 s [-4.6, -3.4], p < 1e-6,
  n = 50".

Same inputs and seed, same numbers: the bootstrap draws from
``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = [
    "Estimate",
    "Interval",
    "PairedDifference",
    "format_difference",
    "mean_interval",
    "paired_difference",
    "paired_success",
    "stratified_interval",
    "wilson_interval",
]

BOOTSTRAP_RESAMPLES = 9999
AGGREGATES = ("mean", "iqm")
"""The statistics :func:`stratified_interval` computes over all scores: their mean, or
their interquartile mean (the mean of the middle half, Agarwal et al. 2021's aggregate:
robust to a run or a forest far out, less noisy than the median)."""


def _check_confidence(confidence: float) -> None:
    if not (isinstance(confidence, (int, float)) and 0 < confidence < 1):
        raise ValueError(
            f"confidence={confidence!r} is invalid: expected a level in (0, 1), e.g. 0.95."
        )


def _check_bounds(low: float, high: float, name: str) -> None:
    if not (math.isnan(low) or math.isnan(high) or low <= high):
        raise ValueError(f"{name}: low={low!r} exceeds high={high!r}.")


@dataclass(frozen=True)
class Interval:
    """A success rate with its Wilson score interval.

    Attributes:
        low, high: the interval's bounds, in [0, 1].
        rate: ``successes / n``.
        successes, n: the counts.
        confidence: the interval's level.
    """

    low: float
    high: float
    rate: float
    successes: int
    n: int
    confidence: float = 0.95

    def __post_init__(self) -> None:
        _check_bounds(self.low, self.high, "Interval")


@dataclass(frozen=True)
class Estimate:
    """A mean with its bootstrap interval.

    Attributes:
        mean: the sample mean (NaN for no values).
        low, high: the interval's bounds (NaN when undefined: fewer than two values).
        n: the number of values.
        confidence: the interval's level.
        method: ``"BCa"``, ``"percentile"`` (BCa degenerated), ``"constant"`` (all values
            equal: every resample has that mean, so the interval is that point) or
            ``"undefined"`` (n < 2).
    """

    mean: float
    low: float
    high: float
    n: int
    confidence: float = 0.95
    method: str = "BCa"

    def __post_init__(self) -> None:
        _check_bounds(self.low, self.high, "Estimate")


@dataclass(frozen=True)
class PairedDifference:
    """Pilot A minus pilot B on the same forests.

    Attributes:
        mean: mean of the differences ``a - b`` (NaN for n = 0).
        low, high: its bootstrap interval (see :class:`Estimate`).
        p_value: two-sided Wilcoxon signed-rank p-value (see :func:`paired_difference`).
        n: the number of pairs.
        confidence: the interval's level.
    """

    mean: float
    low: float
    high: float
    p_value: float
    n: int
    confidence: float = 0.95

    def __post_init__(self) -> None:
        _check_bounds(self.low, self.high, "PairedDifference")
        if not (math.isnan(self.p_value) or 0 <= self.p_value <= 1):
            raise ValueError(f"p_value={self.p_value!r} is invalid: expected a value in [0, 1].")


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> Interval:
    """The Wilson score interval of a success rate ``successes / n``.

    Args:
        successes: number of successes, ``0 <= successes <= n``.
        n: number of episodes, >= 1.
        confidence: the interval's level.

    Returns:
        An :class:`Interval`.
    """
    _check_confidence(confidence)
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"n={n!r} is invalid: expected a number of episodes >= 1.")
    if not (isinstance(successes, (int, np.integer)) and 0 <= successes <= n):
        raise ValueError(f"successes={successes!r} is invalid: expected an integer in [0, n={n}].")
    ci = stats.binomtest(int(successes), int(n)).proportion_ci(
        confidence_level=confidence, method="wilson"
    )
    return Interval(
        low=float(ci.low),
        high=float(ci.high),
        rate=successes / n,
        successes=int(successes),
        n=int(n),
        confidence=confidence,
    )


@dataclass(frozen=True)
class PairedSuccess:
    """Pilot A against pilot B on the success of the same forests.

    Attributes:
        only_a, only_b: forests only A (only B) reached the goal on.
        both, neither: forests both (neither) did.
        p_value: McNemar's exact two-sided p-value (1 without a discordant forest).
    """

    only_a: int
    only_b: int
    both: int
    neither: int
    p_value: float

    @property
    def n(self) -> int:
        """The number of paired forests."""
        return self.only_a + self.only_b + self.both + self.neither


def paired_success(a, b) -> PairedSuccess:
    """McNemar's exact test of two pilots' successes on the same forests.

    Args:
        a, b: (n,) bool, pilot A's and pilot B's success on each forest, in the same order.
    """
    x, y = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(
            f"a and b must pair up (one success flag per forest each), got shapes {x.shape} "
            f"and {y.shape}."
        )
    only_a, only_b = int(np.sum(x & ~y)), int(np.sum(~x & y))
    discordant = only_a + only_b
    p = float(stats.binomtest(only_a, discordant, 0.5).pvalue) if discordant else 1.0
    return PairedSuccess(only_a, only_b, int(np.sum(x & y)), int(np.sum(~x & ~y)), p)


def mean_interval(values, confidence: float = 0.95, seed: int = 0) -> Estimate:
    """The mean of ``values`` with its bootstrap confidence interval.

    ``scipy.stats.bootstrap`` with the BCa method and 9,999 resamples drawn from
    ``numpy.random.default_rng(seed)``; if BCa degenerates (NaN bounds, e.g. on very
    few distinct values) the percentile interval of the same resamples is used.
    Fallbacks: no values -> all NaN; one value -> that mean, interval NaN (one value says
    nothing about the spread); constant values -> the interval is that value.

    Args:
        values: (n,) finite numbers.
        confidence: the interval's level.
        seed: the bootstrap's seed.

    Returns:
        An :class:`Estimate`.
    """
    _check_confidence(confidence)
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(v)):
        raise ValueError(
            f"values must be finite numbers, got {v[~np.isfinite(v)][:3].tolist()} among "
            "them; drop the undefined ones (e.g. failed episodes) before estimating."
        )
    n = int(v.size)
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0, confidence, "undefined")
    mean = float(v.mean())
    if n == 1:
        return Estimate(mean, math.nan, math.nan, 1, confidence, "undefined")
    if np.all(v == v[0]):
        return Estimate(mean, mean, mean, n, confidence, "constant")
    common = dict(
        confidence_level=confidence,
        n_resamples=BOOTSTRAP_RESAMPLES,
        vectorized=True,
        axis=-1,
    )
    with warnings.catch_warnings():
        # BCa warns (and returns NaN) when it degenerates; the fallback handles it.
        warnings.simplefilter("ignore", stats.DegenerateDataWarning)
        result = stats.bootstrap(
            (v,), np.mean, method="BCa", rng=np.random.default_rng(seed), **common
        )
    method = "BCa"
    low, high = float(result.confidence_interval.low), float(result.confidence_interval.high)
    if not (math.isfinite(low) and math.isfinite(high)):
        result = stats.bootstrap(
            (v,), np.mean, method="percentile", rng=np.random.default_rng(seed), **common
        )
        method = "percentile"
        low, high = float(result.confidence_interval.low), float(result.confidence_interval.high)
    return Estimate(mean, low, high, n, confidence, method)


def _aggregate(statistic: str):
    """The vectorised ``statistic`` (one of :data:`AGGREGATES`) of all scores of several
    samples, along their last axis."""

    def aggregate(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
        scores = np.concatenate(samples, axis=axis)
        if statistic == "iqm":
            return stats.trim_mean(scores, 0.25, axis=axis)
        return np.mean(scores, axis=axis)

    return aggregate


def stratified_interval(
    columns, statistic: str = "iqm", confidence: float = 0.95, seed: int = 0
) -> Estimate:
    """An aggregate of a recipe's scores over runs and tasks with its stratified bootstrap
    interval (Agarwal et al. 2021, "Deep Reinforcement Learning at the Edge of the
    Statistical Precipice": the method of their ``rliable`` library, here on
    ``scipy.stats``, which it would otherwise pull in beside arch, pandas and seaborn).

    Each task's scores (one per run: a training seed's success 0/1 on a forest, its
    energy there) form one sample; ``scipy.stats.bootstrap`` resamples every sample with
    replacement on its own (``paired=False``), so a resample keeps every task and its
    number of runs, and the statistic is taken over all resampled scores together. The
    interval is the percentile interval of 9,999 resamples drawn from
    ``numpy.random.default_rng(seed)`` (``rliable``'s default method).

    Args:
        columns: one 1-D sequence per task of the runs' finite scores there (a task no
            run has a score on, e.g. a forest no run finished for a flight metric, is
            left out; tasks may differ in their number of scores).
        statistic: ``"mean"`` or ``"iqm"`` (:data:`AGGREGATES`).
        confidence: the interval's level.
        seed: the bootstrap's seed.

    Returns:
        An :class:`Estimate`: the statistic of all scores, its interval (NaN with fewer
        than two scores; that value with all scores equal), ``n`` the number of scores and
        ``method`` ``"stratified percentile"``.
    """
    _check_confidence(confidence)
    if statistic not in AGGREGATES:
        raise ValueError(f"statistic={statistic!r} is invalid: expected one of {AGGREGATES}.")
    samples = []
    for k, column in enumerate(columns):
        values = np.asarray(column, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(values)):
            raise ValueError(
                f"task {k} has non-finite scores {values[~np.isfinite(values)][:3].tolist()}: "
                "leave out the runs without a score there (e.g. failed episodes for a "
                "flight metric)."
            )
        if values.size:
            samples.append(values)
    aggregate = _aggregate(statistic)
    n = sum(int(s.size) for s in samples)
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0, confidence, "undefined")
    value = float(aggregate(*samples))
    if n == 1:
        return Estimate(value, math.nan, math.nan, 1, confidence, "undefined")
    everything = np.concatenate(samples)
    if np.all(everything == everything[0]):
        return Estimate(value, value, value, n, confidence, "constant")
    varying = [s for s in samples if s.size > 1 and not np.all(s == s[0])]
    fixed = [s for s in samples if not (s.size > 1 and not np.all(s == s[0]))]
    if not varying:
        # No task's runs differ: every resample is the data itself.
        return Estimate(value, value, value, n, confidence, "constant")

    def resampled(*moving: np.ndarray, axis: int = -1) -> np.ndarray:
        # A task whose runs all agree resamples to itself: broadcast it beside the rest.
        shape = moving[0].shape[:-1]
        steady = [np.broadcast_to(s, shape + s.shape) for s in fixed]
        return aggregate(*moving, *steady, axis=axis)

    result = stats.bootstrap(
        tuple(varying),
        resampled,
        paired=False,
        vectorized=True,
        axis=-1,
        confidence_level=confidence,
        n_resamples=BOOTSTRAP_RESAMPLES,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    low, high = float(result.confidence_interval.low), float(result.confidence_interval.high)
    return Estimate(
        value, min(low, value), max(high, value), n, confidence, "stratified percentile"
    )


def paired_difference(a, b, confidence: float = 0.95, seed: int = 0) -> PairedDifference:
    """Pilot A minus pilot B on the same forests (pass only the seeds both finished).

    The mean difference ``mean(a - b)`` with its bootstrap interval
    (:func:`mean_interval`), and the two-sided Wilcoxon signed-rank test of "the
    differences are symmetric about 0" (``scipy.stats.wilcoxon``, exact distribution for
    small samples without ties, normal approximation otherwise). Zero differences are
    dropped from the test (Wilcoxon's own treatment, ``zero_method="wilcox"``); if every
    difference is zero, p = 1 (no evidence of a difference); with no pairs, p = NaN.
    ``n`` counts all pairs. With one pair the smallest possible p is 1, so a tiny n
    never reaches significance (the test is honest about it, not an error).

    Args:
        a, b: (n,) finite figures of pilots A and B, in the same forest order.
        confidence: the interval's level.
        seed: the bootstrap's seed.

    Returns:
        A :class:`PairedDifference`.
    """
    x = np.asarray(a, dtype=np.float64).reshape(-1)
    y = np.asarray(b, dtype=np.float64).reshape(-1)
    if x.shape != y.shape:
        raise ValueError(
            f"a and b must pair up (one figure per forest each), got {x.size} and {y.size} "
            "values; pass the seeds both pilots finished, in the same order."
        )
    d = x - y
    estimate = mean_interval(d, confidence=confidence, seed=seed)
    if d.size == 0:
        p = math.nan
    elif np.all(d == 0):
        p = 1.0
    else:
        p = float(stats.wilcoxon(d, zero_method="wilcox", alternative="two-sided").pvalue)
    return PairedDifference(
        mean=estimate.mean,
        low=estimate.low,
        high=estimate.high,
        p_value=p,
        n=int(d.size),
        confidence=confidence,
    )


def format_difference(head: str, diff: PairedDifference, unit: str = "") -> str:
    """One line such as ``"MPC - APF motion time: -4.0 s [-4.6, -3.4], p < 1e-6, n = 50"``.

    Args:
        head: what is compared, e.g. ``"MPC - APF motion time"`` (names passed in).
        diff: the :class:`PairedDifference`.
        unit: the figure's unit, e.g. ``"s"`` ("" for none).

    The numbers get the decimals that the interval's width warrants (two significant
    digits of the width); the p-value two significant digits, ``p < 1e-6`` below that.
    """
    u = f" {unit}" if unit else ""
    width = diff.high - diff.low
    if math.isfinite(width) and width > 0:
        decimals = min(max(1 - math.floor(math.log10(width)), 0), 8)

        def number(x: float) -> str:
            return f"{x:.{decimals}f}" if math.isfinite(x) else "n/a"
    else:

        def number(x: float) -> str:
            return f"{x:.3g}" if math.isfinite(x) else "n/a"

    if math.isnan(diff.p_value):
        p = "p = n/a"
    elif diff.p_value < 1e-6:
        p = "p < 1e-6"
    elif diff.p_value < 1e-3:
        p = f"p = {diff.p_value:.1e}"
    else:
        p = f"p = {diff.p_value:.2g}"
    interval = f"[{number(diff.low)}, {number(diff.high)}]"
    return f"{head}: {number(diff.mean)}{u} {interval}, {p}, n = {diff.n}"
