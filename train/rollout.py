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
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv
from torch.distributions import Distribution

from train.buffers import EncodedRolloutBuffer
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

    def __init__(self, *args: Any, update_threads: int | None = None, **kwargs: Any) -> None:
        if update_threads is not None and update_threads < 1:
            raise ValueError(
                f"update_threads={update_threads} is invalid: expected a thread count >= 1, "
                "or None to leave torch's setting alone."
            )
        self.update_threads = update_threads
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        use_fused_adam(self)

    def train(self) -> None:
        threads = torch.get_num_threads()
        if self.update_threads is not None:
            torch.set_num_threads(self.update_threads)
        try:
            with unchecked_distributions():
                super().train()
        finally:
            torch.set_num_threads(threads)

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
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True
