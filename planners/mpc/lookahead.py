"""Looking ahead along the MPC's path: the vehicle's place on it, the points every half cell
ahead, and the first of them the map does not vouch for. Compiled, since the path check and
the safe speed look ahead every step (:mod:`planners.mpc.policy`).

Each kernel computes what the numpy expressions it replaced computed, operation for
operation, so the planner's decisions are bit for bit those of the numpy version
(``tests/test_lookahead.py`` checks each against that version on random paths):

- :func:`arc_length_of_projection`: the closest point of a polyline to a point;
- :func:`sample_polyline`: ``np.arange(0, end - start, step)`` and ``np.interp`` of the
  polyline's (x, y) at ``start +`` those offsets;
- :func:`sample_ray`: the same along a straight line;
- :func:`first_unsafe`: the distance to the first sample whose column is blocked or never
  seen;
- :func:`blocked_between_free`: whether a blocked run lies between free samples.

Frames and units: world frame, metres; arc lengths along the path [m].
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "arc_length_of_projection",
    "blocked_between_free",
    "first_unsafe",
    "sample_polyline",
    "sample_ray",
]


@njit(cache=True)
def arc_length_of_projection(path, cumulative, point) -> float:
    """Arc length [m] along the (K, 3) polyline ``path`` (``cumulative`` (K,) its arc
    length at each vertex) of its closest point to ``point`` (3,) [m]; the first segment
    wins a tie. Needs K >= 2. The dot products are summed in numpy's einsum order here
    ((x0 y0 + x2 y2) + x1 y1), so the result is the numpy version's to the last bit."""
    best = -1
    best_distance = math.inf
    best_fraction = 0.0
    best_squared = 0.0
    for s in range(path.shape[0] - 1):
        e0 = path[s + 1, 0] - path[s, 0]
        e1 = path[s + 1, 1] - path[s, 1]
        e2 = path[s + 1, 2] - path[s, 2]
        squared = max((e0 * e0 + e2 * e2) + e1 * e1, 1e-12)
        p0 = point[0] - path[s, 0]
        p1 = point[1] - path[s, 1]
        p2 = point[2] - path[s, 2]
        fraction = min(max(((p0 * e0 + p2 * e2) + p1 * e1) / squared, 0.0), 1.0)
        c0 = path[s, 0] + fraction * e0 - point[0]
        c1 = path[s, 1] + fraction * e1 - point[1]
        c2 = path[s, 2] + fraction * e2 - point[2]
        distance = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        if distance < best_distance or best < 0:
            best, best_distance = s, distance
            best_fraction, best_squared = fraction, squared
    return cumulative[best] + best_fraction * math.sqrt(best_squared)


@njit(cache=True)
def _interp(x, xp, fp, guess):
    """``np.interp(x, xp, fp)`` for one x and increasing ``xp`` (numpy's formula and special
    cases), and the segment found (the next call's guess: x only grows along a path)."""
    n = xp.shape[0]
    if x < xp[0]:
        return fp[0], 0
    if x > xp[n - 1]:
        return fp[n - 1], guess
    j = min(max(guess, 0), n - 1)
    while j > 0 and xp[j] > x:
        j -= 1
    while j < n - 1 and xp[j + 1] <= x:
        j += 1
    if j == n - 1 or xp[j] == x:
        return fp[j], j
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    value = slope * (x - xp[j]) + fp[j]
    if math.isnan(value):
        value = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(value) and fp[j] == fp[j + 1]:
            value = fp[j]
    return value, j


@njit(cache=True)
def sample_polyline(path, cumulative, start, end, step):
    """(K,) offsets ``0, step, 2 step, ...`` below ``end - start`` [m], and the (K, 2)
    horizontal points of the polyline ``path`` (M, 2+) at arc lengths ``start + offsets``
    (``cumulative`` (M,) increasing, its arc length at each vertex)."""
    span = max(end - start, 0.0)
    count = max(math.ceil(span / step), 0)
    offsets = np.empty(count)
    samples = np.empty((count, 2))
    gx = 0
    gy = 0
    for n in range(count):
        offsets[n] = n * step
        at = start + offsets[n]
        samples[n, 0], gx = _interp(at, cumulative, path[:, 0], gx)
        samples[n, 1], gy = _interp(at, cumulative, path[:, 1], gy)
    return offsets, samples


@njit(cache=True)
def sample_ray(origin, direction, length, step):
    """(K,) offsets ``0, step, 2 step, ...`` below ``length`` [m], and the (K, 2) points
    ``origin[:2] + offset * direction[:2]`` [m] (``direction`` a unit vector)."""
    count = max(math.ceil(length / step), 0)
    offsets = np.empty(count)
    samples = np.empty((count, 2))
    for n in range(count):
        offsets[n] = n * step
        samples[n, 0] = origin[0] + offsets[n] * direction[0]
        samples[n, 1] = origin[1] + offsets[n] * direction[1]
    return offsets, samples


@njit(cache=True)
def first_unsafe(offsets, blocked, seen, blocking, radius) -> float:
    """Distance [m] along the samples at ``offsets`` (K,) to the first one whose column is
    never seen (or blocked, if ``blocking``), less ``radius`` unless that column is blocked
    (a blocked column's inflation holds the radius already); inf if none. A blocked run the
    samples start in, and the first sample, do not count: the vehicle is already there.
    Fewer than 2 samples: inf."""
    count = offsets.shape[0]
    if count < 2:
        return math.inf
    start = count
    for n in range(count):
        if not blocked[n]:
            start = n
            break
    for n in range(max(start, 1), count):
        if not seen[n] or (blocking and blocked[n]):
            return offsets[n] - (0.0 if blocking and blocked[n] else radius)
    return math.inf


@njit(cache=True)
def blocked_between_free(blocked) -> bool:
    """Whether a blocked sample lies between the first and the last free ones of ``blocked``
    (K,) bool (blocked runs at either end do not count)."""
    first = -1
    last = -1
    for n in range(blocked.shape[0]):
        if not blocked[n]:
            if first < 0:
                first = n
            last = n
    for n in range(first + 1, last):  # noqa: SIM110 (numba compiles loops, not any())
        if blocked[n]:
            return True
    return False
