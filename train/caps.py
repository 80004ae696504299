"""CAPS, the smoothness regulariser of the PPO update (Mysore et al. 2021, "Regularizing
Action Policies for Smooth Control with Reinforcement Learning"): its checks and its terms.

The terms are distances between the policy's *mean* actions, the Gaussian's mean before
the sampling noise and the clip to the action bounds (the action space's [-1, 1] units):

- temporal: ``mean_t ||mu(s_t) - mu(s_(t+1))||_2`` over consecutive steps of an episode
  (:func:`caps_temporal_distance`);
- spatial: ``mean ||mu(s) - mu(s~)||_2`` with ``s~ = s + n``, ``n ~ N(0, sigma^2)`` on
  each number of the observation's encoding (:func:`caps_spatial_distance`) but the
  commanded speed (:func:`spatial_noise_mask`): that is the task, not a measurement, and a
  policy must answer a different command with a different action. Optionally the velocity
  is spared too (``spare_velocity``): a term that bounds the mean's gain on the velocity
  also bounds how hard the policy can lean into a steady wind it sees only as drift.

Euclidean distances, not squared, as in the paper: the gradient does not vanish as a
change becomes small. :class:`train.rollout.EncodedPPO` adds them, weighted, to each
minibatch's loss.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from planners.ppo.features import STATE_INPUTS, VELOCITY_ENTRIES


def check_caps_weights(temporal: float, spatial: float, sigma: float) -> None:
    """Raise ``ValueError`` unless the CAPS weights are finite and >= 0 and the noise's
    standard deviation is in (0, 1] (in the encoding's units, whose entries mostly lie in
    [-1, 1]: a larger noise would drown the observation)."""
    for name, value in (("caps_temporal", temporal), ("caps_spatial", spatial)):
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not (math.isfinite(value) and value >= 0)
        ):
            raise ValueError(
                f"{name}={value!r} is invalid: expected a loss weight >= 0 (0 turns the term "
                "off; the distances are in the action space's [-1, 1] units)."
            )
    if (
        isinstance(sigma, bool)
        or not isinstance(sigma, (int, float))
        or not (math.isfinite(sigma) and 0 < sigma <= 1)
    ):
        raise ValueError(
            f"caps_sigma={sigma!r} is invalid: expected the spatial noise's standard "
            "deviation in (0, 1], in units of the observation encoding (whose entries mostly "
            "lie in [-1, 1]; 0.05 perturbs a 3 m/s-scaled velocity by 0.15 m/s)."
        )


def spatial_noise_mask(encoder: Any, spare_velocity: bool = False) -> torch.Tensor:
    """(size,) float32: 1 for each entry of ``encoder``'s encoding
    (:class:`planners.ppo.features.ObservationEncoder`) the spatial term perturbs, 0 for the
    commanded speed (when the encoding has it: the state part's entry after the
    :data:`~planners.ppo.state_encoding.STATE_INPUTS` others) and, with ``spare_velocity``,
    for the three velocity entries and, with the pilot's memory, its three velocity-change
    entries (:mod:`planners.ppo.memory`: the memory's last three)."""
    mask = torch.ones(encoder.size, dtype=torch.float32)
    state = mask[encoder.lidar_size :]
    if encoder.speed_input:
        state[STATE_INPUTS] = 0.0
    if spare_velocity:
        state[VELOCITY_ENTRIES] = 0.0
        if getattr(encoder, "memory_input", False):
            mask[-3:] = 0.0
    return mask


def mean_actions(policy: Any, observations: torch.Tensor) -> torch.Tensor:
    """The actor's Gaussian mean (B, action_dim) of an encoded batch (B, D): the action
    before the sampling noise and the clip to the action bounds."""
    features = policy.extract_features(observations, policy.pi_features_extractor)
    if policy.share_features_extractor:
        latent = policy.mlp_extractor.forward_actor(features)
    else:
        latent = policy.mlp_extractor.forward_actor(features[0])
    return policy.action_net(latent)


def caps_temporal_distance(
    mean: torch.Tensor, next_mean: torch.Tensor, valid: torch.Tensor
) -> torch.Tensor:
    """``mean ||mean - next_mean||_2`` over the rows where ``valid`` is 1 (0 if none)."""
    distance = torch.linalg.vector_norm(mean - next_mean, dim=1)
    return (distance * valid).sum() / valid.sum().clamp(min=1.0)


def caps_spatial_distance(mean: torch.Tensor, noisy_mean: torch.Tensor) -> torch.Tensor:
    """``mean ||mean - noisy_mean||_2`` over the rows."""
    return torch.linalg.vector_norm(mean - noisy_mean, dim=1).mean()
