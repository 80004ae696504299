"""The PPO's encoding of the 3D world's observation (``UAVForest3D-v0``): what lies ahead,
at which height, and how far the surface below is.

The 2D encoding (:mod:`planners.ppo.features`) min-pools every ring into one azimuth
profile and drops the flat ground: right for vertical trunks on a flat floor, blind to a
branch overhead, a log under the path or a rise of the terrain. Here the lidar part
keeps the vertical structure; the state part (goal, velocity, attitude, geofence, the
commanded speed) and the networks are the 2D ones
(:func:`planners.ppo.state_encoding.encode_state`, :class:`~planners.ppo.features.
LidarGoalExtractor` with ``encoding="3d"``).

**Per return** (``points`` (N, 3) body frame [m], ``hits`` (N,); beam
``i = channel * azimuth_bins + bin``): its height relative to the vehicle in the world
frame, ``h = up_B . p`` [m] (``up_B``: world up in body components, from ``attitude``),
and its azimuth sector, ``SECTOR_BINS`` neighbouring azimuth bins with sector 0 centred
straight ahead (bins ``-1, 0, 1`` for 3 bins a sector), so mirrored scenes give mirrored
sectors.

**Closeness per sector x height band** (``sectors x len(HEIGHT_EDGES) + 1`` numbers,
band-major: band 0's sectors, then band 1's, ...): the nearest return's
``1 - range / max_range`` in [0, 1] (0: nothing there), ``range = |p|`` in 3D. The bands
split ``h`` at ``HEIGHT_EDGES`` = (-0.5, 0.5, 1.5) m: *below* (logs, bushes, the
terrain ahead), *level* (what the vehicle, radius 0.25 m, meets flying straight on),
*above* (branches, limbs it may climb into) and *high* (canopy). Every return counts,
the terrain's included: in the 3D world the ground is not flat, and hitting it ends the
episode as a trunk does. On the default 3D lidar (32 x 90 beams, +-30 degrees, 5 m):
30 sectors of 12 degrees x 4 bands = 120 numbers.

**The gap below** (1 number): the least ``-h`` [m] over returns below the vehicle
(``h < 0``) within ``BELOW_REACH`` metres horizontally, over ``BELOW_SCALE`` and clipped
to [0, 1] (1: nothing that near below). The lidar sees no lower than 30 degrees down, so
this is the surface nearest below the vehicle's surroundings rather than straight under
it: at 1.5 m over flat ground the lowest ring meets it 2.6 m away, inside the reach.

Together 121 numbers, then the 16 of the state: 137 a sample. One compiled pass over the
2,880 beams a sample (no learnable parameters), as the 2D encoding.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
from gymnasium import spaces
from numba import njit

from planners.ppo.memory import MEMORY_INPUTS, encode_memory, has_memory
from planners.ppo.state_encoding import (
    STATE_INPUTS,
    YAW_COSINE_ENTRY,
    encode_batch,
    encode_state,
    up_in_body,
)

__all__ = [
    "BELOW_REACH",
    "BELOW_SCALE",
    "HEIGHT_EDGES",
    "SECTOR_BINS",
    "Encoder3DSettings",
    "ObservationEncoder3D",
]

SECTOR_BINS = 3
"""Azimuth bins pooled into one sector (12 degrees on the default lidar's 4-degree bins)."""
HEIGHT_EDGES: tuple[float, ...] = (-0.5, 0.5, 1.5)
"""Edges of the height bands, relative to the vehicle, world up [m] (4 bands)."""
BELOW_REACH = 3.0
"""Returns this near horizontally [m] count for the gap below."""
BELOW_SCALE = 3.0
"""The gap below is reported in these units [m] and clipped at 1."""


class Encoder3DSettings(NamedTuple):
    """What :func:`_encode3d_kernel` needs of an :class:`ObservationEncoder3D`.

    Attributes:
        speed_input, volume_centre, volume_half: as
            :class:`planners.ppo.features.EncoderSettings` (the state part's).
        channels: lidar rings; max_range: the lidar's range [m].
        sector_bins: azimuth bins a sector; height_edges: (bands - 1,) float64 [m].
    """

    speed_input: bool
    volume_centre: np.ndarray
    volume_half: np.ndarray
    channels: int
    max_range: float
    sector_bins: int
    height_edges: np.ndarray


@njit(cache=True)
def _encode3d_kernel(
    points: np.ndarray,
    hits: np.ndarray,
    position: np.ndarray,
    velocity: np.ndarray,
    attitude: np.ndarray,
    goal: np.ndarray,
    target_speed: np.ndarray,
    settings: Encoder3DSettings,
    out: np.ndarray,
) -> None:
    """The encoding of a batch (:meth:`ObservationEncoder3D.encode`) into ``out``."""
    max_range, width = settings.max_range, settings.sector_bins
    edges = settings.height_edges
    batch, rays = hits.shape
    bins = rays // settings.channels
    sectors = bins // width
    bands = edges.shape[0] + 1
    cells = sectors * bands
    far2 = max_range * max_range
    reach2 = BELOW_REACH * BELOW_REACH
    nearest2 = np.empty(cells)
    for b in range(batch):
        up0, up1, up2 = up_in_body(attitude, b)
        nearest2[:] = far2
        below = BELOW_SCALE
        for i in range(rays):
            if hits[b, i] <= 0.5:
                continue
            px, py, pz = points[b, i, 0], points[b, i, 1], points[b, i, 2]
            height = up0 * px + up1 * py + up2 * pz
            range2 = px * px + py * py + pz * pz
            # Sector 0 centred ahead: bins -(width // 2) .. width // 2 (mirror-symmetric).
            sector = ((i % bins + width // 2) // width) % sectors
            band = 0
            while band < bands - 1 and height >= edges[band]:
                band += 1
            k = band * sectors + sector
            if range2 < nearest2[k]:
                nearest2[k] = range2
            if height < 0.0 and range2 - height * height <= reach2 and -height < below:
                below = -height
        for k in range(cells):
            out[b, k] = min(max(1.0 - math.sqrt(nearest2[k]) / max_range, 0.0), 1.0)
        out[b, cells] = below / BELOW_SCALE
        encode_state(
            b, position, velocity, attitude, goal, target_speed, settings, out[b, cells + 1 :]
        )


class ObservationEncoder3D:
    """The parameter-free 3D encoding (module docstring) for one observation space; the
    interface of :class:`planners.ppo.features.ObservationEncoder`.

    Args:
        observation_space: the env's ``Dict`` space (``points`` (N, 3) bounded by
            +-max_range, ``goal`` by the flight volume).
        channels: lidar rings; ``azimuth_bins = N / channels`` must be a multiple of
            :data:`SECTOR_BINS`.

    Attributes:
        sectors, bands: the lidar part's grid; lidar_size: ``sectors * bands + 1``.
        speed_input, memory_input, state_size, size: as the 2D encoder's.

    Raises:
        ValueError: ``channels`` does not divide the rays, or the bins do not fill whole
            sectors.
    """

    def __init__(self, observation_space: spaces.Dict, channels: int) -> None:
        num_rays = int(observation_space["points"].shape[0])
        if channels < 1 or num_rays % channels:
            raise ValueError(
                f"channels={channels} does not divide the {num_rays} lidar rays of the "
                "observation; pass features_extractor_kwargs={'channels': spec.lidar.channels}."
            )
        self.channels = channels
        self.azimuth_bins = num_rays // channels
        if self.azimuth_bins % SECTOR_BINS:
            raise ValueError(
                f"the lidar's {self.azimuth_bins} azimuth bins do not fill sectors of "
                f"{SECTOR_BINS} bins: the 3D encoding needs a multiple of {SECTOR_BINS}."
            )
        self.sectors = self.azimuth_bins // SECTOR_BINS
        self.bands = len(HEIGHT_EDGES) + 1
        self.lidar_size = self.sectors * self.bands + 1
        self.speed_input = "target_speed" in observation_space.spaces
        self.memory_input = has_memory(observation_space)
        self.state_size = (
            STATE_INPUTS + int(self.speed_input) + MEMORY_INPUTS * int(self.memory_input)
        )
        self.size = self.lidar_size + self.state_size
        self.max_range = float(observation_space["points"].high.max())
        low = observation_space["goal"].low.astype(np.float64)
        high = observation_space["goal"].high.astype(np.float64)
        self.settings = Encoder3DSettings(
            speed_input=self.speed_input,
            volume_centre=(low + high) / 2,
            volume_half=np.maximum((high - low) / 2, 1e-6),
            channels=channels,
            max_range=self.max_range,
            sector_bins=SECTOR_BINS,
            height_edges=np.array(HEIGHT_EDGES, dtype=np.float64),
        )

    def encode(self, observations: Mapping[str, np.ndarray]) -> np.ndarray:
        """(B, size) float32 encoding of a batch of observations (the keys batched, as
        :meth:`planners.ppo.features.ObservationEncoder.encode` takes them)."""
        out = encode_batch(_encode3d_kernel, observations, self.settings, self.size)
        if self.memory_input:
            start = self.size - MEMORY_INPUTS
            encode_memory(observations, out, start, self.lidar_size + YAW_COSINE_ENTRY)
        return out
