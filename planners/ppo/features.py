"""The PPO agent's features extractor: the raw ``UAVForest-v0`` observation -> a feature vector.

The agent sees exactly what the MPC and APF see (the env's ``Dict`` observation); all
processing happens here, so a saved model needs no observation wrapper. The processing has
two stages:

**Encoding** (no learnable parameters, compiled with numba, :class:`ObservationEncoder`),
per sample:

- *Lidar* (``points`` (N, 3) body frame [m], ``hits`` (N,) in {0, 1}): a return counts if
  ``hit`` and it is not the ground, i.e. its world height ``z + up_B . p`` is above
  ``ground_margin`` (``up_B`` is world up in body components), because the ground is
  already known from the altitude and would otherwise look like a wall ahead whenever the
  nose pitches down. Ranges ``|p|`` are min-pooled over the elevation rings per azimuth
  bin (beam ``i = channel * azimuth_bins + bin``) and turned into
  ``closeness = 1 - range / max_range`` in [0, 1] (0 for no return): an azimuth profile of
  the nearest obstacle, ``azimuth_bins`` numbers.
- *State* (``position``, ``velocity``, ``goal`` world frame; ``attitude`` (w, x, y, z)
  world-from-body): the goal direction and clipped distance and the velocity, rotated into
  the *yaw frame* (world rotated by the vehicle's yaw, so "ahead" matches lidar azimuth 0),
  plus ``up_B`` (roll and pitch), the position within the flight volume (the geofence) and
  the heading's cosine and sine: 15 numbers; plus, when the observation space has the
  ``target_speed`` key, the commanded speed in ``VELOCITY_SCALE`` units (16 numbers), so
  the policy is conditioned on the speed it must fly. A model trained before that key
  existed has no such input, and its encoding is unchanged.

One compiled pass over the 1,440 rays costs about 2 us per sample, against 14-30 us for
the same arithmetic as torch tensor operations on one CPU thread (which had been most of
PPO's update time, since the update re-encodes every sample in every epoch; training now
also stores the encodings, see ``train/buffers.py``).

**Networks**: a two-layer MLP on the azimuth profile and a one-layer MLP on the state;
the output is their concatenation, ``(B, lidar_features + state_features)``.

**The 3D world** (``UAVForest3D-v0``): ``encoding="3d"`` swaps the lidar part for
:mod:`planners.ppo.features3d`'s (closeness per azimuth sector x height band, and the gap
to the surface below); the state part and the networks are this module's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Literal, NamedTuple

import numpy as np
import torch
from gymnasium import spaces
from numba import njit
from stable_baselines3.common.policies import MultiInputActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from planners.ppo.features3d import ObservationEncoder3D
from planners.ppo.memory import MEMORY_INPUTS, encode_memory, has_memory
from planners.ppo.state_encoding import (
    GOAL_DISTANCE_SCALE,
    STATE_INPUTS,
    VELOCITY_CLIP,
    VELOCITY_ENTRIES,
    VELOCITY_SCALE,
    VOLUME_CLIP,
    YAW_COSINE_ENTRY,
    encode_batch,
    encode_state,
    up_in_body,
)

__all__ = [
    "ENCODINGS",
    "GOAL_DISTANCE_SCALE",
    "GROUND_MARGIN",
    "STATE_INPUTS",
    "VELOCITY_CLIP",
    "VELOCITY_ENTRIES",
    "VELOCITY_SCALE",
    "VOLUME_CLIP",
    "EncoderSettings",
    "LidarActorCriticPolicy",
    "LidarGoalExtractor",
    "ObservationEncoder",
    "make_encoder",
]

GROUND_MARGIN = 0.15  # m; returns from below this world height are the ground


class EncoderSettings(NamedTuple):
    """What the compiled encoding needs of an :class:`ObservationEncoder` (fixed at its
    construction, passed to :func:`_encode_kernel` as one argument).

    Attributes:
        speed_input: whether the encoding ends with the commanded speed.
        channels: lidar elevation rings.
        max_range: the lidar's range [m].
        ground_margin: returns below this world height are the ground [m].
        volume_centre, volume_half: (3,) float64 centre and half-extents of the flight
            volume [m], world frame.
    """

    speed_input: bool
    channels: int
    max_range: float
    ground_margin: float
    volume_centre: np.ndarray
    volume_half: np.ndarray


@njit(cache=True)
def _encode_kernel(
    points: np.ndarray,
    hits: np.ndarray,
    position: np.ndarray,
    velocity: np.ndarray,
    attitude: np.ndarray,
    goal: np.ndarray,
    target_speed: np.ndarray,
    settings: EncoderSettings,
    out: np.ndarray,
) -> None:
    """The encoding of a batch (:meth:`ObservationEncoder.encode`) into ``out``."""
    channels, max_range = settings.channels, settings.max_range
    ground_margin = settings.ground_margin
    batch, rays = hits.shape
    bins = rays // channels
    far2 = max_range * max_range
    nearest2 = np.empty(bins)
    for b in range(batch):
        up0, up1, up2 = up_in_body(attitude, b)
        clearance = max(position[b, 2] - ground_margin, 0.0)
        nearest2[:] = far2
        for i in range(rays):
            if hits[b, i] <= 0.5:
                continue
            px, py, pz = points[b, i, 0], points[b, i, 1], points[b, i, 2]
            height = up0 * px + up1 * py + up2 * pz
            # Ground: a downward return whose world height is at or below the margin.
            if height < 0.0 and height <= -clearance:
                continue
            range2 = px * px + py * py + pz * pz
            k = i % bins
            if range2 < nearest2[k]:
                nearest2[k] = range2
        for k in range(bins):
            out[b, k] = min(max(1.0 - math.sqrt(nearest2[k]) / max_range, 0.0), 1.0)
        encode_state(b, position, velocity, attitude, goal, target_speed, settings, out[b, bins:])


class ObservationEncoder:
    """The parameter-free encoding stage (module docstring) for one observation space.

    Args:
        observation_space: the env's ``Dict`` space (``points`` (N, 3) with bounds
            +-max_range, ``goal`` bounded by the flight volume, as on the env card).
        channels: lidar elevation rings; ``azimuth_bins = N / channels``.
        ground_margin: returns whose world height is below this are the ground [m].

    Attributes:
        speed_input: the space has ``target_speed``, so the state part has it.
        memory_input: the space has the pilot's memory (:mod:`planners.ppo.memory`), so
            the state part ends with its 7 numbers.
        lidar_size: the lidar part's length (``azimuth_bins``).
        size: ``lidar_size + 15`` (+ 1 with speed_input, + 7 with memory_input).

    Raises:
        ValueError: if ``channels`` does not divide the ray count.
    """

    def __init__(self, observation_space: spaces.Dict, channels: int, ground_margin: float) -> None:
        num_rays = int(observation_space["points"].shape[0])
        if channels < 1 or num_rays % channels:
            raise ValueError(
                f"channels={channels} does not divide the {num_rays} lidar rays of the "
                "observation; pass features_extractor_kwargs={'channels': spec.lidar.channels}."
            )
        self.channels = channels
        self.azimuth_bins = num_rays // channels
        self.lidar_size = self.azimuth_bins  # the lidar part's length, then the state
        self.speed_input = "target_speed" in observation_space.spaces
        self.memory_input = has_memory(observation_space)
        self.state_size = (
            STATE_INPUTS + int(self.speed_input) + MEMORY_INPUTS * int(self.memory_input)
        )
        self.size = self.lidar_size + self.state_size
        self.max_range = float(observation_space["points"].high.max())
        self.ground_margin = float(ground_margin)
        # The goal Box is the flight volume (see the env card), so it normalises position.
        low = observation_space["goal"].low.astype(np.float64)
        high = observation_space["goal"].high.astype(np.float64)
        self.volume_centre = (low + high) / 2
        self.volume_half = np.maximum((high - low) / 2, 1e-6)
        self.settings = EncoderSettings(
            speed_input=self.speed_input,
            channels=self.channels,
            max_range=self.max_range,
            ground_margin=self.ground_margin,
            volume_centre=self.volume_centre,
            volume_half=self.volume_half,
        )

    def encode(self, observations: Mapping[str, np.ndarray]) -> np.ndarray:
        """(B, size) float32 encoding of a batch of observations.

        Args:
            observations: the env's keys batched: ``points`` (B, N, 3), ``hits`` (B, N),
                ``position``/``velocity``/``goal`` (B, 3) world frame, ``attitude`` (B, 4),
                and with ``speed_input`` ``target_speed`` (B, 1) [m/s].
        """
        out = encode_batch(_encode_kernel, observations, self.settings, self.size)
        if self.memory_input:
            start = self.size - MEMORY_INPUTS
            encode_memory(observations, out, start, self.lidar_size + YAW_COSINE_ENTRY)
        return out


Encoding = Literal["2d", "3d"]
ENCODINGS: tuple[str, ...] = ("2d", "3d")


def make_encoder(
    observation_space: spaces.Dict, channels: int, ground_margin: float, encoding: str = "2d"
) -> Any:
    """The encoder of ``encoding``: ``"2d"`` this module's :class:`ObservationEncoder`
    (the azimuth profile), ``"3d"`` :class:`planners.ppo.features3d.ObservationEncoder3D`
    (closeness per azimuth sector x height band, and the gap to the surface below).

    Raises:
        ValueError: an unknown ``encoding``.
    """
    if encoding == "2d":
        return ObservationEncoder(observation_space, channels, ground_margin)
    if encoding == "3d":
        return ObservationEncoder3D(observation_space, channels)
    raise ValueError(f"encoding={encoding!r} is invalid: expected one of {ENCODINGS}.")


class LidarGoalExtractor(BaseFeaturesExtractor):
    """See the module docstring.

    Args:
        observation_space: the env's ``Dict`` space (``points`` (N, 3) with bounds
            +-max_range, ``goal`` bounded by the flight volume).
        channels: lidar elevation rings; ``azimuth_bins = N / channels``.
        lidar_features, state_features: widths of the two branches' outputs.
        elevation_fov: the lidar's half vertical field of view [rad] (spec.lidar); kept
            in the saved kwargs so a model can be checked against a spec.
        ground_margin: returns whose world height is below this are the ground [m] (the
            2D encoding's; the 3D one keeps the terrain, a surface to collide with).
        encoding: ``"2d"`` (the azimuth profile, the shipped 2D model's) or ``"3d"``
            (:mod:`planners.ppo.features3d`, the 3D world's model); see
            :func:`make_encoder`. Kept in the saved kwargs, so a model knows its world.
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        channels: int = 16,
        lidar_features: int = 64,
        state_features: int = 64,
        elevation_fov: float = math.radians(15.0),
        ground_margin: float = GROUND_MARGIN,
        encoding: str = "2d",
    ) -> None:
        super().__init__(observation_space, features_dim=lidar_features + state_features)
        self.encoder = make_encoder(observation_space, channels, ground_margin, encoding)
        self.encoding = encoding
        self.azimuth_bins = self.encoder.azimuth_bins
        self.lidar_size = self.encoder.lidar_size
        self.elevation_fov = elevation_fov
        # An MLP, not a circular CNN: on one CPU thread a 1D conv's backward pass costs
        # about ten times as much per sample, and the profile is only 90 numbers.
        self.lidar_net = nn.Sequential(
            nn.Linear(self.lidar_size, 2 * lidar_features),
            nn.ReLU(),
            nn.Linear(2 * lidar_features, lidar_features),
            nn.ReLU(),
        )
        self.state_net = nn.Sequential(
            nn.Linear(self.encoder.state_size, state_features),
            nn.ReLU(),
        )

    def encode(self, observations: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """(B, encoder.size) encoding (no gradient flows through it: no parameters)."""
        arrays = {key: value.detach().cpu().numpy() for key, value in observations.items()}
        return torch.from_numpy(self.encoder.encode(arrays))

    def forward_encoded(self, encoded: torch.Tensor) -> torch.Tensor:
        """Features of an already encoded batch (B, encoder.size)."""
        encoded = encoded.to(self.lidar_net[0].weight.device)
        profile, state = encoded[:, : self.lidar_size], encoded[:, self.lidar_size :]
        return torch.cat([self.lidar_net(profile), self.state_net(state)], dim=1)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.forward_encoded(self.encode(observations))


class LidarActorCriticPolicy(MultiInputActorCriticPolicy):
    """SB3's ``MultiInputActorCriticPolicy`` that also accepts pre-encoded observations.

    At inference it acts on the raw ``Dict`` observation like its parent. During training,
    ``train.buffers.EncodedRolloutBuffer`` stores each sample's encoding (a (D,) tensor)
    instead of its 1,440-point cloud, because the encoding has no parameters and PPO's
    update would otherwise redo it, and gather the point clouds, in every epoch; a tensor
    observation is therefore taken as already encoded by the extractor's
    :class:`ObservationEncoder`.
    """

    features_extractor: LidarGoalExtractor

    def extract_features(  # type: ignore[override]
        self, obs: Any, features_extractor: BaseFeaturesExtractor | None = None
    ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        if not isinstance(obs, torch.Tensor):
            return super().extract_features(obs, features_extractor)
        if self.share_features_extractor:
            extractor = features_extractor or self.features_extractor
            return extractor.forward_encoded(obs)  # type: ignore[operator]
        return (
            self.pi_features_extractor.forward_encoded(obs),  # type: ignore[operator]
            self.vf_features_extractor.forward_encoded(obs),  # type: ignore[operator]
        )
