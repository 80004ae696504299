"""The training rollout buffer: stores each sample's parameter-free encoding, not its cloud.

PPO revisits every sample of a rollout in each of its ``n_epochs``; with SB3's
``DictRolloutBuffer`` each visit gathers the (1,440, 3) point cloud and re-runs the
extractor's encoding. :class:`EncodedRolloutBuffer` encodes once, when the sample is
added, with the same :class:`planners.ppo.features.ObservationEncoder` the extractor
uses, and hands the (D,) encodings to
:class:`planners.ppo.features.LidarActorCriticPolicy`, which skips the encoding for them.
The gradients are the same (the encoding has no parameters); only the work is not redone.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer

from planners.ppo.features import ObservationEncoder


class EncodedRolloutBuffer(RolloutBuffer):
    """``RolloutBuffer`` over encoded ``UAVForest-v0`` observations.

    Args:
        buffer_size, observation_space, action_space, device, gae_lambda, gamma, n_envs:
            as SB3's ``DictRolloutBuffer`` (``observation_space`` is the env's ``Dict``).
        channels, ground_margin: the extractor's settings (its ``features_extractor_kwargs``),
            so the buffer encodes exactly as the extractor would.
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        device: torch.device | str = "auto",
        gae_lambda: float = 1,
        gamma: float = 0.99,
        n_envs: int = 1,
        *,
        channels: int,
        ground_margin: float,
    ) -> None:
        if not isinstance(observation_space, spaces.Dict):
            raise ValueError(
                f"EncodedRolloutBuffer needs the UAVForest-v0 Dict observation space, got "
                f"{observation_space}; use SB3's default buffer for other envs."
            )
        self.encoder = ObservationEncoder(observation_space, channels, ground_margin)
        encoded = spaces.Box(-np.inf, np.inf, shape=(self.encoder.size,), dtype=np.float32)
        super().__init__(buffer_size, encoded, action_space, device, gae_lambda, gamma, n_envs)

    def add(  # type: ignore[override]
        self,
        obs: Mapping[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        episode_start: np.ndarray,
        value: torch.Tensor,
        log_prob: torch.Tensor,
    ) -> None:
        """Add one step of ``n_envs`` samples; ``obs`` is the vec env's raw ``Dict`` batch."""
        super().add(self.encoder.encode(obs), action, reward, episode_start, value, log_prob)

    def add_encoded(
        self,
        encoded: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        episode_start: np.ndarray,
        value: torch.Tensor,
        log_prob: torch.Tensor,
    ) -> None:
        """:meth:`add` for a batch already encoded by ``self.encoder``: (n_envs, size)."""
        super().add(encoded, action, reward, episode_start, value, log_prob)
