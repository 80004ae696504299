"""Lean PPO rollout collection: each observation encoded once, infos built only at episode ends.

SB3's ``collect_rollouts`` turns every step's raw ``Dict`` batch (64 point clouds of
1,440 x 3) into torch tensors, lets the policy's extractor encode it (tensors back to
numpy), then lets :class:`train.buffers.EncodedRolloutBuffer` encode the same batch a
second time; the vec env meanwhile copies the batch and builds ~25-entry info dicts for
every env. :class:`EncodedPPO` collects the same rollout with a
:class:`uav_nav_gym.vec_env.BatchedVecEnv` in :meth:`~uav_nav_gym.vec_env.BatchedVecEnv.
lean_steps` mode: the batch is encoded once (:class:`planners.ppo.features.
ObservationEncoder`), the (B, D) encodings go to the policy (which takes a tensor as
already encoded, :class:`planners.ppo.features.LidarActorCriticPolicy`) and to the buffer,
and only finished envs get info dicts (what SB3 reads: ``episode``, ``is_success``,
``terminal_observation``, ``TimeLimit.truncated``).

Same math: the policy sees the same encodings, draws its actions in the same order from
the same generator, and the truncation bootstrap evaluates each truncated env's terminal
observation on its own as SB3 does, so with the same optimizer a run gives the parameters
of SB3's collection bit for bit (``tests/test_rollout.py``). With any other vec env or
buffer it falls back to SB3's ``collect_rollouts``.

**CAPS** (Mysore et al. 2021, "Regularizing Action Policies for Smooth Control with
Reinforcement Learning"): with ``caps_temporal`` or ``caps_spatial`` above 0 the update
adds, to each minibatch's PPO loss, two penalties on the policy's *mean* action
``mu(s)`` (the Gaussian's mean before the clip to [-1, 1], the action space's own units):

- temporal: ``caps_temporal * mean_t ||mu(s_t) - mu(s_(t+1))||_2`` over the samples whose
  next step (the same env's, from the rollout buffer) continues their episode;
- spatial: ``caps_spatial * mean ||mu(s) - mu(s + n)||_2``, ``n ~ N(0, caps_sigma^2)`` on
  each number of the observation's *encoding* (:class:`planners.ppo.features.
  ObservationEncoder`: closeness in [0, 1], unit directions, velocities in 3 m/s units,
  the position in half-extents of the flight volume), the policy's normalised input, but
  the commanded speed (a command, not a measurement: :func:`train.caps.spatial_noise_mask`).

The mean, not the sampled action: an env reward on the change of the clipped sample is
escaped by pushing the mean beyond the bound, where the clip stops the noise
(``docs/training.md``); the mean itself has no such exit. Both weights 0 (the default)
runs SB3's own ``PPO.train``, unchanged.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import explained_variance
from stable_baselines3.common.vec_env import VecEnv
from torch.distributions import Distribution
from torch.nn import functional

from train.buffers import EncodedRolloutBuffer, SuccessorSamples
from train.caps import (
    caps_spatial_distance,
    caps_temporal_distance,
    check_caps_weights,
    mean_actions,
    spatial_noise_mask,
)
from uav_nav_gym.vec_env import BatchedVecEnv


@contextlib.contextmanager
def unchecked_distributions() -> Iterator[None]:
    """Within the block, torch distributions skip their argument checks.

    The checks (finite means, positive scales, samples in the support) are about a fifth
    of the policy's forward pass at a 64-env batch and change no number; a NaN policy
    still fails loudly, at the env's action validation.
    """
    previous = Distribution._validate_args
    Distribution.set_default_validate_args(False)
    try:
        yield
    finally:
        Distribution.set_default_validate_args(previous)


def use_fused_adam(model: PPO) -> None:
    """Rebuild ``model``'s Adam (same class, settings and learning rate) on torch's fused
    CPU kernel: the Adam update of the per-tensor loop SB3 gets by default (equal up to
    float rounding), in one pass per tensor (saves under a tenth of the update's time).
    Left as it is when the optimizer is not Adam or this torch has no fused CPU Adam
    (before 2.4).

    Set on the live model only, not in its ``policy_kwargs``, so a saved model still
    loads on any torch the project supports.
    """
    policy = model.policy
    if policy.optimizer_class is not torch.optim.Adam:
        return
    kwargs = {**policy.optimizer_kwargs, "fused": True}
    try:
        policy.optimizer = torch.optim.Adam(
            policy.parameters(),
            lr=model.lr_schedule(1),  # type: ignore[arg-type]
            **kwargs,
        )
    except (RuntimeError, TypeError, ValueError):  # no fused CPU kernel in this torch
        return


class EncodedPPO(PPO):
    """SB3's ``PPO`` with the lean rollout collection of the module docstring, Adam's
    fused kernel (:func:`use_fused_adam`) and torch distributions' argument checks off
    during collection and update (:func:`unchecked_distributions`).

    Args:
        caps_temporal, caps_spatial: weights of CAPS's temporal and spatial smoothness
            terms on the policy mean (module docstring); 0 (the default) turns a term off,
            and with both 0 the update is SB3's own.
        caps_sigma: standard deviation of the spatial term's noise on the observation
            encoding (its units).
        caps_spare_velocity: the spatial term does not perturb the velocity entries
            (:func:`train.caps.spatial_noise_mask`).
        update_threads: torch intra-op threads during the PPO update (``train``), restored
            afterwards; ``None`` leaves torch's setting alone. Collection's forward passes
            are 64-row batches that a second thread only slows down, but the update's
            1,024-row minibatches gain from it on an otherwise idle machine (see
            ``PpoHyperparameters.update_threads`` for the cost beside other work). The
            thread count changes float rounding in the matrix products, not the algorithm.
        *args, **kwargs: SB3's ``PPO`` arguments.

    Saved files are ordinary SB3 PPO files (``PPO.load`` reads them; so does
    ``EncodedPPO.load``). Between rollouts ``_last_obs`` holds the (B, D) encoding of the
    current observations instead of the raw ``Dict`` batch.
    """

    def __init__(
        self,
        *args: Any,
        update_threads: int | None = None,
        caps_temporal: float = 0.0,
        caps_spatial: float = 0.0,
        caps_sigma: float = 0.05,
        caps_spare_velocity: bool = False,
        **kwargs: Any,
    ) -> None:
        if update_threads is not None and update_threads < 1:
            raise ValueError(
                f"update_threads={update_threads} is invalid: expected a thread count >= 1, "
                "or None to leave torch's setting alone."
            )
        check_caps_weights(caps_temporal, caps_spatial, caps_sigma)
        self.update_threads = update_threads
        self.caps_temporal = float(caps_temporal)
        self.caps_spatial = float(caps_spatial)
        self.caps_sigma = float(caps_sigma)
        self.caps_spare_velocity = bool(caps_spare_velocity)
        super().__init__(*args, **kwargs)

    @property
    def caps(self) -> bool:
        """Whether the update adds a CAPS term (either weight above 0)."""
        # getattr: a model saved before the CAPS fields existed loads without them.
        return getattr(self, "caps_temporal", 0.0) > 0 or getattr(self, "caps_spatial", 0.0) > 0

    def _setup_model(self) -> None:
        super()._setup_model()
        use_fused_adam(self)

    def train(self) -> None:
        threads = torch.get_num_threads()
        if self.update_threads is not None:
            torch.set_num_threads(self.update_threads)
        try:
            with unchecked_distributions():
                if self.caps:
                    self._train_caps()
                else:
                    super().train()
        finally:
            torch.set_num_threads(threads)

    def _train_caps(self) -> None:
        """SB3's ``PPO.train`` (copied from stable-baselines3 2.9, statement for
        statement) with the CAPS terms of the module docstring added to each minibatch's
        loss, and their unweighted distances logged as ``train/caps_temporal`` and
        ``train/caps_spatial``. With both weights 0 it gives the installed SB3's update
        bit for bit (``tests/test_caps.py`` checks it, so a change upstream shows there)."""
        buffer = self.rollout_buffer
        if not isinstance(buffer, EncodedRolloutBuffer):
            raise RuntimeError(
                "the CAPS terms need train.buffers.EncodedRolloutBuffer (the encoded "
                f"observations and their successors); this PPO has {type(buffer).__name__}."
            )
        if not isinstance(self.action_space, spaces.Box):
            raise RuntimeError("the CAPS terms need a continuous (Box) action space.")
        buffer.successors = True
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)  # type: ignore[operator]
        if self.clip_range_vf is not None:
            clip_range_vf = self.clip_range_vf(self._current_progress_remaining)  # type: ignore[operator]
        entropy_losses: list[float] = []
        pg_losses: list[float] = []
        value_losses: list[float] = []
        clip_fractions: list[float] = []
        temporal_distances: list[float] = []
        spatial_distances: list[float] = []
        continue_training = True
        for _epoch in range(self.n_epochs):
            approx_kl_divs = []
            for rollout_data in buffer.get(self.batch_size):
                assert isinstance(rollout_data, SuccessorSamples)
                actions = rollout_data.actions
                values, log_prob, entropy = self.policy.evaluate_actions(
                    rollout_data.observations, actions
                )
                values = values.flatten()
                advantages = rollout_data.advantages
                if self.normalize_advantage and len(advantages) > 1:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
                ratio = torch.exp(log_prob - rollout_data.old_log_prob)
                policy_loss_1 = advantages * ratio
                policy_loss_2 = advantages * torch.clamp(ratio, 1 - clip_range, 1 + clip_range)
                policy_loss = -torch.min(policy_loss_1, policy_loss_2).mean()
                pg_losses.append(policy_loss.item())
                clip_fraction = torch.mean((torch.abs(ratio - 1) > clip_range).float()).item()
                clip_fractions.append(clip_fraction)
                if self.clip_range_vf is None:
                    values_pred = values
                else:
                    values_pred = rollout_data.old_values + torch.clamp(
                        values - rollout_data.old_values, -clip_range_vf, clip_range_vf
                    )
                value_loss = functional.mse_loss(rollout_data.returns, values_pred)
                value_losses.append(value_loss.item())
                # No analytical entropy: approximated by the log-probabilities, as SB3 does.
                entropy_loss = -torch.mean(-log_prob if entropy is None else entropy)
                entropy_losses.append(entropy_loss.item())

                loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
                caps = self._caps_loss(rollout_data, temporal_distances, spatial_distances)
                if caps is not None:
                    loss = loss + caps

                with torch.no_grad():
                    log_ratio = log_prob - rollout_data.old_log_prob
                    approx_kl_div = torch.mean((torch.exp(log_ratio) - 1) - log_ratio).cpu().numpy()
                    approx_kl_divs.append(approx_kl_div)
                if self.target_kl is not None and approx_kl_div > 1.5 * self.target_kl:
                    continue_training = False
                    break
                self.policy.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()
            self._n_updates += 1
            if not continue_training:
                break
        explained_var = explained_variance(buffer.values.flatten(), buffer.returns.flatten())
        self.logger.record("train/entropy_loss", np.mean(entropy_losses))
        self.logger.record("train/policy_gradient_loss", np.mean(pg_losses))
        self.logger.record("train/value_loss", np.mean(value_losses))
        if temporal_distances:
            self.logger.record("train/caps_temporal", np.mean(temporal_distances))
        if spatial_distances:
            self.logger.record("train/caps_spatial", np.mean(spatial_distances))
        self.logger.record("train/approx_kl", np.mean(approx_kl_divs))
        self.logger.record("train/clip_fraction", np.mean(clip_fractions))
        self.logger.record("train/loss", loss.item())
        self.logger.record("train/explained_variance", explained_var)
        if hasattr(self.policy, "log_std"):
            self.logger.record("train/std", torch.exp(self.policy.log_std).mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
        if self.clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)

    def _caps_noise_mask(self) -> torch.Tensor:
        """:func:`train.caps.spatial_noise_mask` of the buffer's encoder (the commanded
        speed is not perturbed, nor the velocity with ``caps_spare_velocity``)."""
        buffer = self.rollout_buffer
        assert isinstance(buffer, EncodedRolloutBuffer)
        # getattr: a model saved before the field existed loads without it.
        return spatial_noise_mask(buffer.encoder, getattr(self, "caps_spare_velocity", False))

    def _caps_loss(
        self,
        samples: SuccessorSamples,
        temporal_distances: list[float],
        spatial_distances: list[float],
    ) -> torch.Tensor | None:
        """The minibatch's weighted CAPS terms (None when both weights are 0: nothing is
        computed or drawn); appends each active term's unweighted distance for the log."""
        temporal, spatial = self.caps_temporal, self.caps_spatial
        terms: list[torch.Tensor] = []
        if temporal <= 0 and spatial <= 0:
            return None
        mean = mean_actions(self.policy, samples.observations)
        if temporal > 0:
            next_mean = mean_actions(self.policy, samples.next_observations)
            distance = caps_temporal_distance(mean, next_mean, samples.next_valid)
            temporal_distances.append(distance.item())
            terms.append(temporal * distance)
        if spatial > 0:
            noise = torch.randn_like(samples.observations) * self._caps_noise_mask()
            noisy_mean = mean_actions(self.policy, samples.observations + self.caps_sigma * noise)
            distance = caps_spatial_distance(mean, noisy_mean)
            spatial_distances.append(distance.item())
            terms.append(spatial * distance)
        return torch.stack(terms).sum()

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        rollout_buffer: RolloutBuffer,
        n_rollout_steps: int,
    ) -> bool:
        batched = env.unwrapped
        lean = (
            isinstance(batched, BatchedVecEnv)
            and isinstance(rollout_buffer, EncodedRolloutBuffer)
            and not self.use_sde
        )
        if not lean:
            if isinstance(self._last_obs, np.ndarray):
                raise RuntimeError(
                    "EncodedPPO holds an encoded observation but the env or buffer changed to "
                    "one it cannot collect from lean; call learn(reset_num_timesteps=True)."
                )
            return super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)
        assert isinstance(batched, BatchedVecEnv) and isinstance(
            rollout_buffer, EncodedRolloutBuffer
        )
        with batched.lean_steps(), unchecked_distributions():
            return self._collect_encoded(env, callback, rollout_buffer, n_rollout_steps)

    def _values(self, encoded: np.ndarray) -> torch.Tensor:
        """``policy.predict_values`` of an encoded batch (B, D) -> (B, 1); that method
        itself bypasses the policy's ``extract_features``, so it would not take encodings."""
        policy = self.policy
        features = policy.vf_features_extractor.forward_encoded(torch.from_numpy(encoded))  # type: ignore[operator]
        return policy.value_net(policy.mlp_extractor.forward_critic(features))

    def _collect_encoded(
        self,
        env: VecEnv,
        callback: BaseCallback,
        rollout_buffer: EncodedRolloutBuffer,
        n_rollout_steps: int,
    ) -> bool:
        """SB3's ``OnPolicyAlgorithm.collect_rollouts`` (same order of every draw and
        callback), on encodings."""
        assert self._last_obs is not None, "No previous observation was provided"
        encoder = rollout_buffer.encoder
        self.policy.set_training_mode(False)
        n_steps = 0
        rollout_buffer.reset()
        callback.on_rollout_start()
        last = self._last_obs
        encoded = last if isinstance(last, np.ndarray) else encoder.encode(last)
        low, high = self.action_space.low, self.action_space.high  # type: ignore[union-attr]
        new_obs: Mapping[str, np.ndarray] = {}
        dones = np.zeros(env.num_envs, dtype=bool)
        while n_steps < n_rollout_steps:
            with torch.no_grad():
                actions, values, log_probs = self.policy(torch.from_numpy(encoded))
            actions = actions.cpu().numpy()
            # Not squashed (SB3's default Gaussian): clipped to the bounds as SB3 does.
            clipped_actions = np.clip(actions, low, high)
            # new_obs is the env's own buffer until the next step (lean_steps).
            new_obs, rewards, dones, infos = env.step(clipped_actions)
            self.num_timesteps += env.num_envs
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            finished = np.flatnonzero(dones)
            # Only finished envs have info entries (lean_steps), so this is SB3's update.
            self._update_info_buffer([infos[i] for i in finished], dones[finished])
            n_steps += 1
            # Timeout bootstrap (SB3 issue #633), one env at a time as SB3 does it.
            for idx in finished:
                terminal = infos[idx].get("terminal_observation")
                if terminal is not None and infos[idx].get("TimeLimit.truncated", False):
                    batch = {key: value[None] for key, value in terminal.items()}
                    with torch.no_grad():
                        terminal_value = self._values(encoder.encode(batch))[0]
                    rewards[idx] += self.gamma * terminal_value
            rollout_buffer.add_encoded(
                encoded,
                actions,
                rewards,
                self._last_episode_starts,  # type: ignore[arg-type]
                values,
                log_probs,
            )
            encoded = encoder.encode(new_obs)
            self._last_obs = encoded  # type: ignore[assignment]
            self._last_episode_starts = dones
        with torch.no_grad():
            values = self._values(encoded)
        rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
        rollout_buffer.set_final(encoded, dones)  # the last step's successors (CAPS)
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True
