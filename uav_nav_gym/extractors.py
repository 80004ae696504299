"""A stable-baselines3 features extractor for the compact view, for any SB3 algorithm.

:class:`CompactLidarExtractor` reads the observation of
:class:`uav_nav_gym.wrappers.CompactObservation` and works with every algorithm that
takes ``policy_kwargs=dict(features_extractor_class=...)`` on a ``Dict`` observation
(``MultiInputPolicy`` of PPO, A2C, SAC, TD3, TQC, ``MultiInputLstmPolicy`` of
RecurrentPPO)::

    from stable_baselines3 import SAC
    from uav_nav_gym.extractors import CompactLidarExtractor
    from uav_nav_gym.wrappers import CompactObservation

    env = CompactObservation(gym.make("UAVForest-v0"))
    model = SAC("MultiInputPolicy", env, buffer_size=100_000,
                policy_kwargs=dict(features_extractor_class=CompactLidarExtractor))

It follows the shipped PPO pilot's encoding (``planners/ppo/features.py``), in torch
because the compact view has already done the per-ray work:

- *Lidar* (``lidar``, ranges [m], (C * B,) or (C, B)): ``closeness = 1 - range /
  max_range`` (0 for no return), max-pooled (= nearest return) over the elevation rings
  into ``ring_groups`` bands of rings per azimuth bin, so the net can still tell the
  ground (seen by the lowest rings when the nose pitches down) from a trunk ahead; then a
  two-layer MLP.
- *State*: the goal's yaw-frame direction and its distance clipped at 10 m, the velocity
  over 3 m/s (clipped at +-3), ``up``, ``heading``, the position and any other key
  (``target_speed``, keys a later env version adds) scaled by their ``Box`` to about
  [-1, 1]; then a one-layer MLP.

Output: ``(batch, lidar_features + state_features)``.

Threads: the constructor sets ``torch.set_num_threads(torch_threads)`` (1 by default):
on the loaded 2-core machine the shipped rl-zoo3 PPO config trained at 613 env steps/s
with 1 thread against 221 with 2 (``benchmarks/bench_rl_throughput.py --algos ppo --cases
shipped --threads 1,2 --ppo-steps 4096``, one run): the batches are small and the envs
step on the same cores. ``torch_threads=None`` leaves torch's setting alone.
"""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

__all__ = ["CompactLidarExtractor"]

GOAL_DISTANCE_SCALE = 10.0  # m; distances beyond this all read as "far"
VELOCITY_SCALE = 3.0  # m/s; about twice the classical planners' cruise speed
VELOCITY_CLIP = 3.0  # in VELOCITY_SCALE units
BOX_CLIP = 1.5  # in half-extents of a key's Box
_NAMED = ("lidar", "goal", "velocity", "up", "heading")


class CompactLidarExtractor(BaseFeaturesExtractor):
    """See the module docstring.

    Args:
        observation_space: the ``Dict`` space of ``CompactObservation`` (``lidar``,
            ``goal``, ``velocity``, ``up``, ``heading`` and any other ``Box`` keys).
        channels: lidar elevation rings, needed for the flat ``lidar`` layout only
            (``env.unwrapped.vehicle_spec.lidar.channels``, 16 by default).
        ring_groups: bands of adjacent rings the lidar is pooled into (1 = one azimuth
            profile, as the shipped PPO pilot sees it); must not exceed ``channels``.
        lidar_features, state_features: widths of the two branches' outputs.
        torch_threads: passed to ``torch.set_num_threads``; ``None`` leaves it alone.

    Raises:
        ValueError: for a space that is not the compact view, or inconsistent sizes.
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        channels: int = 16,
        ring_groups: int = 4,
        lidar_features: int = 64,
        state_features: int = 64,
        torch_threads: int | None = 1,
    ) -> None:
        missing = [
            k
            for k in _NAMED
            if not isinstance(observation_space, spaces.Dict) or k not in observation_space.spaces
        ]
        if missing:
            raise ValueError(
                f"CompactLidarExtractor reads the observation of "
                f"uav_nav_gym.wrappers.CompactObservation; the space lacks keys {missing}. "
                "Wrap the env: CompactObservation(gym.make('UAVForest-v0'))."
            )
        super().__init__(observation_space, features_dim=lidar_features + state_features)
        if torch_threads is not None:
            torch.set_num_threads(torch_threads)
        lidar = observation_space["lidar"]
        if len(lidar.shape) == 2:
            channels = int(lidar.shape[0])
        rays = int(np.prod(lidar.shape))
        if channels < 1 or rays % channels:
            raise ValueError(
                f"channels={channels} does not divide the {rays} lidar beams; pass "
                "features_extractor_kwargs=dict(channels=spec.lidar.channels)."
            )
        if not 1 <= ring_groups <= channels:
            raise ValueError(f"ring_groups={ring_groups} must lie in [1, channels={channels}].")
        self.channels = channels
        self.azimuth_bins = rays // channels
        self.ring_groups = ring_groups
        self.max_range = float(lidar.high.max())
        self.scaled_keys = [k for k in observation_space.spaces if k not in _NAMED]
        centres, halves = [], []
        for key in self.scaled_keys:
            box = observation_space[key]
            low, high = box.low.astype(np.float64).ravel(), box.high.astype(np.float64).ravel()
            centres.append((low + high) / 2)
            halves.append(np.maximum((high - low) / 2, 1e-6))
        self.register_buffer(
            "box_centre",
            torch.as_tensor(np.concatenate(centres or [np.zeros(0)]), dtype=torch.float32),
        )
        self.register_buffer(
            "box_half",
            torch.as_tensor(np.concatenate(halves or [np.zeros(0)]), dtype=torch.float32),
        )
        state_inputs = 4 + 3 + 3 + 2 + int(self.box_centre.numel())
        self.lidar_net = nn.Sequential(
            nn.Linear(ring_groups * self.azimuth_bins, 2 * lidar_features),
            nn.ReLU(),
            nn.Linear(2 * lidar_features, lidar_features),
            nn.ReLU(),
        )
        self.state_net = nn.Sequential(nn.Linear(state_inputs, state_features), nn.ReLU())

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        lidar, state = self.encode(observations)
        return torch.cat([self.lidar_net(lidar), self.state_net(state)], dim=1)

    def encode(self, observations: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """The parameter-free stage: ((batch, ring_groups * bins) nearness pooled per band of
        rings, band-major; (batch, state inputs) scaled state), as the module docstring says.
        """
        ranges = observations["lidar"].reshape(-1, self.channels, self.azimuth_bins)
        batch = ranges.shape[0]
        # The nearest return per band of rings, pooled on the ranges (closeness falls with
        # range), so the rest works on groups * bins values instead of channels * bins.
        if self.channels % self.ring_groups == 0:
            bands = ranges.reshape(batch, self.ring_groups, -1, self.azimuth_bins)
            nearest = bands.amin(dim=2)  # (batch, groups, bins)
        else:  # uneven bands: adaptive pooling's overlapping bands
            nearest = -nn.functional.adaptive_max_pool1d(
                -ranges.transpose(1, 2), self.ring_groups
            ).transpose(1, 2)
        lidar = (1.0 - nearest.reshape(batch, -1) / self.max_range).clamp(0.0, 1.0)

        goal = observations["goal"]
        distance = goal.norm(dim=1, keepdim=True)
        parts = [
            goal / distance.clamp_min(1e-6),
            (distance / GOAL_DISTANCE_SCALE).clamp_max(1.0),
            (observations["velocity"] / VELOCITY_SCALE).clamp(-VELOCITY_CLIP, VELOCITY_CLIP),
            observations["up"],
            observations["heading"],
        ]
        if self.scaled_keys:
            rest = torch.cat(
                [observations[k].reshape(goal.shape[0], -1) for k in self.scaled_keys], dim=1
            )
            parts.append(((rest - self.box_centre) / self.box_half).clamp(-BOX_CLIP, BOX_CLIP))
        return lidar, torch.cat(parts, dim=1)
