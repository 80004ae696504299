"""CAPS, the smoothness terms on the policy mean (train/caps.py, train.rollout.EncodedPPO):
the distances against hand computations, the buffer's successors against a hand-laid
rollout, zero weights against SB3's own update bit for bit, a large temporal weight
against a run without it, and the checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from gymnasium import spaces

import train.ppo
from train.buffers import EncodedRolloutBuffer, SuccessorSamples
from train.caps import (
    caps_spatial_distance,
    caps_temporal_distance,
    mean_actions,
    spatial_noise_mask,
)
from train.evaluate_ppo import training_loss_card
from train.hyperparameters import PpoHyperparameters, preset
from train.model import build_model
from train.ppo import _parser
from train.rollout import EncodedPPO
from uav_nav_gym.config import preset as env_preset

# 3 s episodes (30 steps): rollouts hold episode ends, so the successor mask matters.
SHORT = dataclasses.replace(env_preset("default"), time_limit=3.0)
SMOKE = preset("smoke")


def _train(tmp_path, name, hp):
    model, _ = train.ppo.train(
        hp, tmp_path / name, progress_bar=False, tensorboard=False, base_config=SHORT
    )
    return model


# The distances, by hand ------------------------------------------------------------------


def test_temporal_distance_is_the_mean_euclidean_change_over_valid_pairs():
    mean = torch.tensor([[0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0], [0.0, 0.0, 0.0, 0.0]])
    following = torch.tensor([[3.0, 4.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0], [0.0, 0.0, 0.0, 12.0]])
    # ||(3, 4, 0, 0)|| = 5, 0, 12
    assert caps_temporal_distance(mean, following, torch.tensor([1.0, 1.0, 1.0])) == 17 / 3
    assert caps_temporal_distance(mean, following, torch.tensor([1.0, 1.0, 0.0])) == 2.5
    assert caps_temporal_distance(mean, following, torch.tensor([0.0, 0.0, 1.0])) == 12.0
    assert caps_temporal_distance(mean, following, torch.zeros(3)) == 0.0  # no pair: no term


def test_spatial_distance_is_the_mean_euclidean_distance():
    mean = torch.tensor([[1.0, 2.0, 2.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    noisy = torch.tensor([[0.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.5, 0.5]])
    assert caps_spatial_distance(mean, noisy) == pytest.approx((3.0 + 1.0) / 2)


def _tiny_model(hp: PpoHyperparameters | None = None) -> EncodedPPO:
    hp = hp or SMOKE
    from train.envs import make_training_vec_env, training_config

    config = training_config(hp, SHORT)
    model = build_model(hp, make_training_vec_env(hp, config), config, None)
    assert isinstance(model, EncodedPPO)
    return model


def test_mean_actions_is_the_gaussians_mean_before_the_clip():
    model = _tiny_model()
    policy = model.policy
    with torch.no_grad():  # a mean well beyond the action bounds, to see no clip
        policy.action_net.bias.copy_(torch.tensor([3.0, -2.0, 0.5, 0.0]))
    encoded = torch.from_numpy(np.random.default_rng(0).uniform(0, 1, (5, 106)).astype("f4"))
    mean = mean_actions(policy, encoded)
    # SB3's own path: the policy's deterministic action (its forward pass, unclipped).
    expected, _, _ = policy(encoded, deterministic=True)
    assert torch.equal(mean, expected)
    assert (mean[:, 0] > 1.5).all()


def test_caps_loss_is_the_weighted_sum_of_both_terms_computed_by_hand():
    model = _tiny_model(SMOKE.replace(caps_temporal=0.3, caps_spatial=2.0, caps_sigma=0.1))
    policy = model.policy
    rng = np.random.default_rng(1)
    observations = torch.from_numpy(rng.uniform(0, 1, (6, 106)).astype("f4"))
    following = torch.from_numpy(rng.uniform(0, 1, (6, 106)).astype("f4"))
    valid = torch.tensor([1.0, 0.0, 1.0, 1.0, 0.0, 1.0])
    samples = SuccessorSamples(
        observations, torch.zeros(6, 4), *([torch.zeros(6)] * 4), following, valid
    )
    torch.manual_seed(3)
    temporal, spatial = [], []
    with torch.no_grad():
        loss = model._caps_loss(samples, temporal, spatial)
    torch.manual_seed(3)  # the same noise, drawn again
    noise = torch.randn(6, 106)
    noise[:, -1] = 0.0  # the commanded speed, the encoding's last entry, is not perturbed
    with torch.no_grad():
        mean = policy(observations, deterministic=True)[0].numpy()
        after = policy(following, deterministic=True)[0].numpy()
        noisy = policy(observations + 0.1 * noise, deterministic=True)[0].numpy()
    changes = [np.sqrt(np.sum((mean[i] - after[i]) ** 2)) for i in (0, 2, 3, 5)]
    offsets = [np.sqrt(np.sum((mean[i] - noisy[i]) ** 2)) for i in range(6)]
    assert temporal == [pytest.approx(np.mean(changes), rel=1e-5)]
    assert spatial == [pytest.approx(np.mean(offsets), rel=1e-5)]
    expected = 0.3 * np.mean(changes) + 2.0 * np.mean(offsets)
    assert float(loss) == pytest.approx(expected, rel=1e-5)
    model.caps_temporal = model.caps_spatial = 0.0
    assert model._caps_loss(samples, [], []) is None  # nothing computed, nothing drawn


def test_the_spatial_noise_spares_the_commanded_speed_only():
    model = _tiny_model()
    encoder = model.rollout_buffer.encoder
    assert encoder.speed_input and encoder.size == 106
    mask = spatial_noise_mask(encoder)
    assert mask[:-1].eq(1).all() and mask[-1] == 0
    without = type("Encoder", (), {"size": 105, "speed_input": False, "lidar_size": 90})()
    assert spatial_noise_mask(without).eq(1).all()


def test_spare_velocity_leaves_exactly_the_entries_the_velocity_moves():
    model = _tiny_model()
    encoder = model.rollout_buffer.encoder
    # The independent answer: which entries change when only the velocity changes.
    observation = {key: space.sample()[None] for key, space in encoder_space(model).items()}
    observation["attitude"] = np.array([[1.0, 0.0, 0.0, 0.0]], dtype=np.float32)
    observation["velocity"] = np.array([[0.3, -0.2, 0.1]], dtype=np.float32)  # within the clip
    moved = observation | {"velocity": observation["velocity"] + np.float32(0.7)}
    changed = encoder.encode(moved)[0] != encoder.encode(observation)[0]
    mask = spatial_noise_mask(encoder, spare_velocity=True)
    assert changed.sum() == 3
    assert (mask[torch.from_numpy(changed)] == 0).all()
    assert mask[-1] == 0 and mask.eq(1).sum() == encoder.size - 4


def encoder_space(model: EncodedPPO) -> dict:
    return dict(model.observation_space.spaces)


# The successors --------------------------------------------------------------------------


def test_the_buffer_pairs_each_sample_with_the_same_envs_next_step_within_its_episode():
    space = spaces.Dict(
        {
            "points": spaces.Box(-20, 20, (32, 3), np.float32),
            "hits": spaces.Box(0, 1, (32,), np.float32),
            "position": spaces.Box(-50, 50, (3,), np.float32),
            "velocity": spaces.Box(-10, 10, (3,), np.float32),
            "attitude": spaces.Box(-1, 1, (4,), np.float32),
            "goal": spaces.Box(-50, 50, (3,), np.float32),
        }
    )
    action_space = spaces.Box(-1, 1, (4,), np.float32)
    buffer = EncodedRolloutBuffer(
        3, space, action_space, "cpu", n_envs=2, channels=2, ground_margin=0.15
    )
    size = buffer.encoder.size
    # Sample (step t, env e) is the encoding filled with 10 t + e; env 0's episode ends at
    # step 0 (a new one starts at step 1), env 1's at step 2 (the rollout's last).
    starts = np.array([[1, 1], [1, 0], [0, 0]], dtype=np.float32)
    for step in range(3):
        encoded = np.stack([np.full(size, 10.0 * step + env, np.float32) for env in range(2)])
        buffer.add_encoded(
            encoded, np.zeros((2, 4)), np.zeros(2), starts[step], torch.zeros(2, 1), torch.zeros(2)
        )
    buffer.set_final(np.stack([np.full(size, 30.0), np.full(size, 31.0)]), np.array([0, 1]))
    buffer.compute_returns_and_advantage(torch.zeros(2, 1), np.zeros(2))
    buffer.successors = True
    (batch,) = list(buffer.get())
    assert isinstance(batch, SuccessorSamples)
    pairs = {
        int(obs[0]): (int(following[0]), bool(valid))
        for obs, following, valid in zip(
            batch.observations, batch.next_observations, batch.next_valid, strict=True
        )
    }
    assert pairs == {
        0: (10, False),  # env 0: step 1 starts a new episode
        10: (20, True),
        20: (30, True),  # the final observation, the episode goes on
        1: (11, True),
        11: (21, True),
        21: (31, False),  # env 1 ended at the last step: the final observation is a reset's
    }
    buffer.reset()  # without a final observation the last step has no successor
    buffer.successors = False
    for step in range(3):
        encoded = np.full((2, size), 10.0 * step, np.float32)
        buffer.add_encoded(
            encoded, np.zeros((2, 4)), np.zeros(2), np.zeros(2), torch.zeros(2, 1), torch.zeros(2)
        )
    buffer.compute_returns_and_advantage(torch.zeros(2, 1), np.zeros(2))
    (plain,) = list(buffer.get())
    assert not isinstance(plain, SuccessorSamples)  # SB3's samples when off
    assert buffer._successor_arrays()[1][-1].tolist() == [0.0, 0.0]


# Zero weights: SB3's update --------------------------------------------------------------


def test_zero_weights_through_the_caps_update_give_sb3s_update_bit_for_bit(tmp_path, monkeypatch):
    hp = SMOKE.replace(total_timesteps=3_072, seed=5, update_threads=1)
    plain = _train(tmp_path, "plain", hp)
    # The same run, forced through _train_caps (SB3's train copied, the CAPS terms added)
    # with both weights 0.
    monkeypatch.setattr(EncodedPPO, "caps", property(lambda self: True))
    called = []
    original = EncodedPPO._train_caps

    def spy(self):
        called.append(True)
        original(self)

    monkeypatch.setattr(EncodedPPO, "_train_caps", spy)
    forced = _train(tmp_path, "forced", hp)
    assert called
    expected, got = plain.policy.state_dict(), forced.policy.state_dict()
    for key in expected:
        assert torch.equal(expected[key], got[key]), key
    for key in ("train/policy_gradient_loss", "train/value_loss", "train/approx_kl"):
        assert plain.logger.name_to_value[key] == forced.logger.name_to_value[key], key
    assert "train/caps_temporal" not in forced.logger.name_to_value


# A large temporal weight smooths the mean ------------------------------------------------


def _mean_change(model: EncodedPPO, batch: SuccessorSamples) -> float:
    with torch.no_grad():
        mean = mean_actions(model.policy, batch.observations)
        following = mean_actions(model.policy, batch.next_observations)
        return float(caps_temporal_distance(mean, following, batch.next_valid))


def test_a_large_temporal_weight_cuts_the_means_step_to_step_change(tmp_path):
    # A larger step size than the smoke preset's, so that the plain run's mean moves.
    hp = SMOKE.replace(total_timesteps=4_096, seed=9, learning_rate=1e-3, n_epochs=4)
    plain = _train(tmp_path, "plain", hp)
    smooth = _train(tmp_path, "smooth", hp.replace(caps_temporal=5.0))
    logged = smooth.logger.name_to_value["train/caps_temporal"]
    assert logged >= 0 and "train/caps_spatial" not in smooth.logger.name_to_value
    # A fixed batch of consecutive steps: the plain run's last rollout.
    buffer = plain.rollout_buffer
    buffer.successors = True
    (batch,) = list(buffer.get())
    assert isinstance(batch, SuccessorSamples) and batch.next_valid.sum() > 100
    initial = _tiny_model(hp)
    before = _mean_change(initial, batch)
    without, with_caps = _mean_change(plain, batch), _mean_change(smooth, batch)
    assert without > 2 * before  # learning moved the plain mean
    assert with_caps < 0.5 * without
    # The saved model is an ordinary SB3 file and keeps its weights for a resume.
    reloaded = EncodedPPO.load(tmp_path / "smooth" / "final_model.zip", device="cpu")
    assert (reloaded.caps_temporal, reloaded.caps_spatial) == (5.0, 0.0)
    assert _mean_change(reloaded, batch) == with_caps


# The checks and the records --------------------------------------------------------------


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"caps_temporal": -0.1}, "caps_temporal=-0.1 is invalid: expected a loss weight >= 0"),
        ({"caps_spatial": float("nan")}, "caps_spatial=nan is invalid"),
        ({"caps_spatial": float("inf")}, "caps_spatial=inf is invalid"),
        ({"caps_temporal": True}, "caps_temporal=True is invalid"),
        ({"caps_sigma": 0.0}, r"caps_sigma=0.0 is invalid: expected .* in \(0, 1\]"),
        ({"caps_sigma": 1.5}, "caps_sigma=1.5 is invalid"),
        ({"caps_sigma": "0.1"}, "caps_sigma='0.1' is invalid"),
        ({"caps_spare_velocity": 1}, "caps_spare_velocity=1 is invalid: expected True or False"),
    ],
)
def test_bad_caps_values_are_refused(changes, message):
    with pytest.raises(ValueError, match=message):
        PpoHyperparameters(**changes)


def test_encoded_ppo_refuses_a_negative_weight():
    model = _tiny_model()
    with pytest.raises(ValueError, match="caps_spatial=-1 is invalid"):
        EncodedPPO("MultiInputPolicy", model.env, caps_spatial=-1)


def test_the_legacy_pipeline_refuses_the_caps_terms(tmp_path, capsys):
    from train.envs import make_training_vec_env, training_config

    hp = SMOKE.replace(caps_temporal=0.1)
    config = training_config(hp, SHORT)
    with pytest.raises(ValueError, match="drop --legacy-pipeline"):
        build_model(hp, make_training_vec_env(hp, config), config, None, legacy=True)
    code = train.ppo.main(
        ["--preset", "smoke", "--legacy-pipeline", "--caps-temporal", "0.1", "--out", str(tmp_path)]
    )
    assert code == 2 and "--legacy-pipeline" in capsys.readouterr().err


def test_the_command_line_sets_the_caps_fields():
    args = _parser().parse_args(
        ["--caps-temporal", "0.5", "--caps-spatial", "0.25", "--caps-sigma", "0.1"]
    )
    assert (args.caps_temporal, args.caps_spatial, args.caps_sigma) == (0.5, 0.25, 0.1)
    args = _parser().parse_args([])
    assert (args.caps_temporal, args.caps_spatial, args.caps_sigma) == (None, None, None)
    assert not args.caps_spare_velocity
    assert _parser().parse_args(["--caps-spare-velocity"]).caps_spare_velocity
    assert (SMOKE.caps_temporal, SMOKE.caps_spatial, SMOKE.caps_sigma) == (0.0, 0.0, 0.05)


def test_the_model_has_the_hyperparameters_caps_weights_and_the_card_records_them():
    hp = SMOKE.replace(
        caps_temporal=0.5, caps_spatial=0.25, caps_sigma=0.1, caps_spare_velocity=True
    )
    model = _tiny_model(hp)
    assert (model.caps_temporal, model.caps_spatial, model.caps_sigma) == (0.5, 0.25, 0.1)
    assert model.caps_spare_velocity and model._caps_noise_mask().eq(0).sum() == 4
    card = training_loss_card(hp.as_dict())
    assert card["caps"] == {"temporal": 0.5, "spatial": 0.25, "sigma": 0.1, "spare_velocity": True}
    assert training_loss_card(SMOKE.as_dict())["caps"] is None
    # A summary written before the CAPS fields existed (the shipped v3's) reads as none.
    old = {k: v for k, v in SMOKE.as_dict().items() if not k.startswith("caps_")}
    assert training_loss_card(old)["caps"] is None
