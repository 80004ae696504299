"""The training rollout buffer: stores each sample's parameter-free encoding, not its cloud.

PPO revisits every sample of a rollout in each of its ``n_epochs``; with SB3's
``DictRolloutBuffer`` each visit gathers the (1,440, 3) point cloud and re-runs the
extractor's encoding. :class:`EncodedRolloutBuffer` encodes once, when the sample is
added, with the same :class:`planners.ppo.features.ObservationEncoder` the extractor
uses, and hands the (D,) encodings to
:class:`planners.ppo.features.LidarActorCriticPolicy`, which skips the encoding for them.
The gradients are the same (the encoding has no parameters); only the work is not redone.

With ``successors`` on (:class:`train.rollout.EncodedPPO` turns it on for the CAPS
temporal term), each minibatch also carries every sample's successor: the encoding of the
next step of the same env, and whether that step belongs to the same episode
(:class:`SuccessorSamples`).
"""

from __future__ import annotations

from collections.abc import Generator, Mapping
from typing import NamedTuple

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.type_aliases import RolloutBufferSamples
from stable_baselines3.common.vec_env import VecNormalize

from planners.ppo.features import make_encoder


class SuccessorSamples(NamedTuple):
    """SB3's ``RolloutBufferSamples`` (the same first six fields, in its order) plus each
    sample's successor.

    Attributes:
        next_observations: (B, D) the encoding of the same env's next step (zeros where
            there is none).
        next_valid: (B,) 1.0 where that next step continues the sample's episode, 0.0
            where the episode ended at the sample (the next observation is a reset's) or
            the rollout ended without a final observation
            (:meth:`EncodedRolloutBuffer.set_final`).
    """

    observations: torch.Tensor
    actions: torch.Tensor
    old_values: torch.Tensor
    old_log_prob: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor
    next_observations: torch.Tensor
    next_valid: torch.Tensor


class EncodedRolloutBuffer(RolloutBuffer):
    """``RolloutBuffer`` over encoded ``UAVForest-v0`` observations.

    Args:
        buffer_size, observation_space, action_space, device, gae_lambda, gamma, n_envs:
            as SB3's ``DictRolloutBuffer`` (``observation_space`` is the env's ``Dict``).
        channels, ground_margin, encoding: the extractor's settings (its
            ``features_extractor_kwargs``), so the buffer encodes exactly as the extractor
            would (``encoding``: ``"2d"`` or ``"3d"``, :func:`planners.ppo.features.
            make_encoder`).

    Attributes:
        successors: when True, :meth:`get` yields :class:`SuccessorSamples` instead of
            SB3's ``RolloutBufferSamples`` (same minibatches, same order of draws).
            False by default.
    """

    successors: bool = False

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
        encoding: str = "2d",
    ) -> None:
        if not isinstance(observation_space, spaces.Dict):
            raise ValueError(
                f"EncodedRolloutBuffer needs the UAVForest-v0 Dict observation space, got "
                f"{observation_space}; use SB3's default buffer for other envs."
            )
        self.encoder = make_encoder(observation_space, channels, ground_margin, encoding)
        encoded = spaces.Box(-np.inf, np.inf, shape=(self.encoder.size,), dtype=np.float32)
        super().__init__(buffer_size, encoded, action_space, device, gae_lambda, gamma, n_envs)

    def reset(self) -> None:
        super().reset()
        self.final_observation: np.ndarray | None = None
        self.final_dones: np.ndarray | None = None
        self.next_observations: np.ndarray | None = None  # flattened, set by get
        self.next_valid: np.ndarray | None = None

    def set_final(self, encoded: np.ndarray, dones: np.ndarray) -> None:
        """The observation after the rollout's last step, (n_envs, size) encoded, and
        whether each env's episode ended at that step (its observation is then a reset's).
        Without it, the last step's successors are marked invalid."""
        self.final_observation = np.array(encoded, dtype=np.float32).reshape(
            self.n_envs, *self.obs_shape
        )
        self.final_dones = np.array(dones, dtype=bool).reshape(self.n_envs)

    def _successor_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(buffer_size, n_envs, size) successor encodings and (buffer_size, n_envs) validity,
        in the buffer's unflattened layout (step, env)."""
        if self.generator_ready:  # flattened env-major by SB3's get: back to (step, env)
            observations = self.observations.reshape(self.n_envs, self.buffer_size, -1)
            observations = observations.swapaxes(0, 1)
        else:
            observations = self.observations.reshape(self.buffer_size, self.n_envs, -1)
        successors = np.zeros_like(observations)
        valid = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        successors[:-1] = observations[1:]
        # Step t+1 continues step t's episode unless an episode started at t+1.
        valid[:-1] = 1.0 - self.episode_starts[1:]
        if self.final_observation is not None and self.final_dones is not None:
            successors[-1] = self.final_observation.reshape(self.n_envs, -1)
            valid[-1] = 1.0 - self.final_dones.astype(np.float32)
        return successors, valid

    def get(  # type: ignore[override]
        self, batch_size: int | None = None
    ) -> Generator[RolloutBufferSamples | SuccessorSamples, None, None]:
        if self.successors and self.next_observations is None:
            # Flattened to env-major rows as SB3's get flattens the rest.
            successors, valid = self._successor_arrays()
            self.next_observations = self.swap_and_flatten(successors)
            self.next_valid = self.swap_and_flatten(valid)
        yield from super().get(batch_size)

    def _get_samples(  # type: ignore[override]
        self, batch_inds: np.ndarray, env: VecNormalize | None = None
    ) -> RolloutBufferSamples | SuccessorSamples:
        samples = super()._get_samples(batch_inds, env)
        if not self.successors:
            return samples
        assert self.next_observations is not None and self.next_valid is not None
        return SuccessorSamples(
            *samples,
            self.to_torch(self.next_observations[batch_inds]),
            self.to_torch(self.next_valid[batch_inds].flatten()),
        )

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
