"""Per-episode scores against the optimal path (measurement side: ``d_star`` comes from
the true forest, :mod:`evaluation.measurement.optimal_path`).

- ``spl`` (Anderson et al. 2018, success weighted by path length):
  ``success * d_star / max(path_length, d_star)``, in [0, 1]; 1 is a success along a
  shortest path.
- ``time_score`` (after BARN's score): ``success * T* / max(motion_time, T*)`` with
  ``T* = d_star / target_speed``, the time of the shortest path flown at the commanded
  speed; in [0, 1]. Flying faster than commanded does not score above 1.
- ``speed_error``: mean ``|flown speed - commanded speed|`` over the control steps given
  [m/s];
- ``slow_share``: the share of those steps flown below 80% of the commanded speed, in
  [0, 1] (a pilot that slows because it cannot see far enough says so here; take-off and
  the final approach count too, so a perfect pilot scores a little above 0).

Conventions for the edge cases (so a summary can average the scores over all episodes,
a failure scoring 0):

- a failure scores 0, whatever ``d_star`` is;
- a success with ``d_star`` not finite (the optimal path found no way, e.g. a hand-built
  scene the planar model closes while the vehicle flew through in 3D) or NaN scores NaN:
  the score is undefined, and a summary should count, not average, those;
- ``d_star = 0`` (started inside the goal region) with nothing flown or no time taken:
  0 / 0 is taken as 1 for a success.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SLOW_FRACTION", "slow_share", "speed_error", "spl", "time_score"]

SLOW_FRACTION = 0.8
"""``slow_share`` counts the steps below this fraction of the commanded speed."""


def spl(success: bool, d_star: float, path_length: float) -> float:
    """Success weighted by path length, ``success * d_star / max(path_length, d_star)``.

    Args:
        success: whether the episode reached the goal region.
        d_star: the optimal path's length [m] (``OptimalPath.d_star``; may be inf/NaN).
        path_length: the flown path's length [m] (``EpisodeMetrics.path_length``), >= 0.

    Returns:
        The score in [0, 1]; NaN for a success with a non-finite ``d_star`` (see the
        module docstring).
    """
    _require_length(path_length, "path_length")
    return _ratio_score(success, d_star, path_length, "d_star")


def time_score(success: bool, d_star: float, target_speed: float, motion_time: float) -> float:
    """``success * T* / max(motion_time, T*)`` with ``T* = d_star / target_speed``.

    Args:
        success: whether the episode reached the goal region.
        d_star: the optimal path's length [m] (may be inf/NaN).
        target_speed: the episode's commanded cruise speed [m/s], > 0
            (``env.unwrapped.target_speed``).
        motion_time: the flight's duration [s] (``EpisodeMetrics.motion_time``), >= 0.

    Returns:
        The score in [0, 1]; NaN for a success with a non-finite ``d_star``.
    """
    if not (isinstance(target_speed, (int, float, np.floating, np.integer)) and target_speed > 0):
        raise ValueError(
            f"target_speed={target_speed!r} is invalid: expected the commanded speed, a "
            "number > 0 m/s (env.unwrapped.target_speed)."
        )
    _require_length(motion_time, "motion_time")
    d = float(d_star)
    t_star = d / float(target_speed) if not math.isnan(d) else math.nan
    return _ratio_score(success, t_star, motion_time, "d_star")


def speed_error(speeds, target_speed: float) -> float:
    """Mean absolute difference between the flown and the commanded speed [m/s].

    Args:
        speeds: (K,) flown speed ``|v|`` at each control step given [m/s]. The evaluation
            passes every step of the flight (after each ``env.step``, from the first to
            the last: take-off and the final approach included), so the figure says how
            well the pilot holds the commanded speed over the whole flight.
        target_speed: the commanded speed [m/s], > 0.

    Returns:
        ``mean(|speeds - target_speed|)``; NaN when no step is given.
    """
    if not (isinstance(target_speed, (int, float, np.floating, np.integer)) and target_speed > 0):
        raise ValueError(
            f"target_speed={target_speed!r} is invalid: expected the commanded speed, a "
            "number > 0 m/s."
        )
    v = np.asarray(speeds, dtype=np.float64).reshape(-1)
    if v.size == 0:
        return math.nan
    if not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ValueError(
            "speeds must be finite speeds >= 0 m/s (one |v| per control step), got "
            f"{v[~np.isfinite(v) | (v < 0)][:3].tolist()} among them."
        )
    return float(np.mean(np.abs(v - float(target_speed))))


def _ratio_score(success: bool, best: float, actual: float, name: str) -> float:
    """``success * best / max(actual, best)`` with the module's conventions."""
    if not isinstance(success, (bool, np.bool_)):
        raise ValueError(f"success={success!r} is invalid: expected a bool.")
    best = float(best)
    if best < 0:
        raise ValueError(f"{name}={best!r} is invalid: expected a length >= 0 m, inf or NaN.")
    if not success:
        return 0.0
    if not math.isfinite(best):
        return math.nan
    worst = max(float(actual), best)
    return 1.0 if worst == 0 else best / worst


def _require_length(value: float, name: str) -> None:
    if not (isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(value)):
        raise ValueError(f"{name}={value!r} is invalid: expected a finite number >= 0.")
    if value < 0:
        raise ValueError(f"{name}={value!r} is invalid: expected a finite number >= 0.")


def slow_share(speeds, target_speed: float, fraction: float = SLOW_FRACTION) -> float:
    """Share of the control steps flown below ``fraction`` of the commanded speed.

    Args:
        speeds: (K,) flown speed ``|v|`` at each control step [m/s] (as :func:`speed_error`).
        target_speed: the commanded speed [m/s], > 0.
        fraction: the threshold as a fraction of ``target_speed`` (default 0.8).

    Returns:
        ``mean(speeds < fraction * target_speed)`` in [0, 1]; NaN when no step is given.
    """
    speed_error(speeds, target_speed)  # the same validation
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction={fraction!r} is invalid: expected a share in (0, 1].")
    v = np.asarray(speeds, dtype=np.float64).reshape(-1)
    if v.size == 0:
        return math.nan
    return float(np.mean(v < fraction * float(target_speed)))
