"""Which way the lidar cannot see: a dead azimuth sector found from the pilot's own scans.

A beam of a dead sector never returns, not even a spurious return; a live beam in a forest
returns sooner or later, as trunks pass within range. :class:`BlindSectorMonitor` counts,
per azimuth bin of the scan (all channels of a bin together), the scans in which any beam
of the bin returned. Once ``min_scans`` scans have been seen, the longest circular run of
bins that never returned is taken as the blind sector if it spans at least
``min_width`` and at most ``max_width`` (a wider silence is open space, not a fault), and
its centre azimuth (body frame) is reported.

What a pilot does with it: :func:`yaw_to_see_ahead` turns the held yaw only when the blind
sector faces the forward half of the direction of travel, to the yaw that points its
centre straight back (:func:`yaw_away_from`), so the vehicle sees where it goes. The lidar
covers 360 degrees of azimuth, so when every beam works the yaw is irrelevant to what the
vehicle sees; a silence in open space (common: the forest's edge, a clearing) can look
like a dead sector, and then the vehicle only turns, once, if the silence is ahead.

Reads only ``obs["points"]`` and ``obs["hits"]`` (the beam directions are those of the
points, in the body frame, returns or not).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planners.base import Observation

__all__ = ["BlindSectorMonitor", "BlindSectorParameters", "yaw_away_from", "yaw_to_see_ahead"]


@dataclass(frozen=True)
class BlindSectorParameters:
    """When a silent run of azimuth bins counts as a dead sector.

    Attributes:
        min_scans: scans seen before any verdict (at 10 Hz, 1.5 s of flight).
        min_width: narrowest silent run taken as a dead sector [rad].
        max_width: widest one [rad] (wider: open space).
    """

    min_scans: int = 15
    min_width: float = math.radians(20.0)
    max_width: float = math.radians(120.0)

    def __post_init__(self) -> None:
        if not (isinstance(self.min_scans, int) and self.min_scans >= 1):
            raise ValueError(f"min_scans={self.min_scans!r} is invalid: expected an int >= 1.")
        if not (0.0 < self.min_width <= self.max_width <= 2.0 * math.pi):
            raise ValueError(
                f"min_width={self.min_width!r}, max_width={self.max_width!r} are invalid: "
                "expected 0 < min_width <= max_width <= 2 pi [rad]."
            )


class BlindSectorMonitor:
    """Per-flight record of which azimuth bins of the lidar ever returned."""

    def __init__(self, azimuth_bins: int, parameters: BlindSectorParameters | None = None):
        if azimuth_bins < 2:
            raise ValueError(f"azimuth_bins={azimuth_bins!r} is invalid: expected >= 2.")
        self.bins = int(azimuth_bins)
        self.parameters = parameters or BlindSectorParameters()
        self.reset()

    def reset(self) -> None:
        """Forget the flight."""
        self._returned = np.zeros(self.bins, dtype=np.bool_)
        self._scans = 0
        self._bin_of_beam: np.ndarray | None = None
        self._blind = np.zeros(self.bins, dtype=np.bool_)
        self._judged: int | None = None  # live bins when the verdict was last made
        self.centre: float | None = None

    @property
    def blind_beams(self) -> np.ndarray:
        """(N,) bool: the beams of the last scan that lie in the blind sector (all False
        before a verdict, or without one)."""
        if self._bin_of_beam is None:
            return np.zeros(0, dtype=np.bool_)
        return self._blind[self._bin_of_beam]

    def update(self, obs: Observation) -> float | None:
        """Fold in one scan; the blind sector's centre azimuth [rad], body frame (None if
        there is none, or not yet)."""
        points = np.asarray(obs["points"], dtype=np.float64)
        hits = np.asarray(obs["hits"]) > 0.5
        if self._bin_of_beam is None or self._bin_of_beam.shape[0] != points.shape[0]:
            azimuth = np.arctan2(points[:, 1], points[:, 0]) % (2.0 * math.pi)
            self._bin_of_beam = np.minimum(
                (azimuth / (2.0 * math.pi) * self.bins).astype(np.int64), self.bins - 1
            )
        self._returned[self._bin_of_beam[hits]] = True
        self._scans += 1
        if self._scans < self.parameters.min_scans:
            self.centre = None
            return None
        # The verdict depends on the live bins only, and they change rarely: made again
        # when a bin has come alive since.
        live = int(np.count_nonzero(self._returned))
        if live != self._judged:
            self.centre = self._blind_centre()
            self._judged = live
        return self.centre

    def _blind_centre(self) -> float | None:
        self._blind[:] = False
        silent = ~self._returned
        if silent.all() or not silent.any():
            return None
        # The longest circular run of silent bins: start the walk just after a live bin.
        start = int(np.flatnonzero(~silent)[0]) + 1
        order = (start + np.arange(self.bins)) % self.bins
        best_length, best_end, length = 0, 0, 0
        for position, b in enumerate(order):
            length = length + 1 if silent[b] else 0
            if length > best_length:
                best_length, best_end = length, position
        width = best_length * 2.0 * math.pi / self.bins
        p = self.parameters
        if not (p.min_width <= width <= p.max_width):
            return None
        self._blind[order[best_end - best_length + 1 : best_end + 1]] = True
        middle = order[best_end] - (best_length - 1) / 2.0
        return ((middle + 0.5) * 2.0 * math.pi / self.bins) % (2.0 * math.pi)


def yaw_away_from(blind_centre: float, heading: float) -> float:
    """The yaw [rad] that puts a blind sector centred at body azimuth ``blind_centre``
    [rad] straight behind world ``heading`` [rad]: ``yaw + centre = heading + pi``."""
    return (heading + math.pi - blind_centre + math.pi) % (2.0 * math.pi) - math.pi


def yaw_to_see_ahead(blind_centre: float | None, yaw: float, heading: float) -> float:
    """The yaw to hold [rad]: ``yaw`` unchanged unless a blind sector (body azimuth
    ``blind_centre`` [rad], None for none) faces the forward half of world ``heading``
    [rad] at ``yaw``; then :func:`yaw_away_from`."""
    if blind_centre is None or math.cos(yaw + blind_centre - heading) <= 0.0:
        return yaw
    return yaw_away_from(blind_centre, heading)
