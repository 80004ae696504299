"""Training under the robust distribution (issue 27): the hyperparameters reach the env
config, the command line sets them, and the model card records what was drawn."""

from __future__ import annotations

import pytest

from train.envs import training_config
from train.evaluate_ppo import training_env_card
from train.hyperparameters import PpoHyperparameters, preset
from train.ppo import _parser
from uav_nav_gym.config import EnvConfig, robust_training_config

SMOKE = preset("smoke")
ROBUST_FIELDS = (
    "wind",
    "sensor_faults",
    "action_delay",
    "action_delay_probability",
    "mismatch",
)


def test_robust_training_draws_the_robust_distribution_and_nominal_does_not() -> None:
    robust = training_config(SMOKE.replace(robust_training=True, reward_action_rate=0.1))
    reference = robust_training_config()
    nominal = training_config(SMOKE)
    plain = EnvConfig()
    for name in ROBUST_FIELDS:
        assert getattr(robust, name) == getattr(reference, name), name
        assert getattr(nominal, name) == getattr(plain, name), name
    assert robust.reward.action_rate == 0.1 and nominal.reward.action_rate == 0.0
    # The rest of the training config is the nominal one's.
    assert robust.reward.energy == nominal.reward.energy
    assert robust.forest == nominal.forest
    assert robust.target_speed == nominal.target_speed


def test_the_command_line_sets_both_knobs() -> None:
    args = _parser().parse_args(["--robust-training", "--reward-action-rate", "0.25"])
    assert args.robust_training is True and args.reward_action_rate == 0.25
    args = _parser().parse_args([])
    assert args.robust_training is False and args.reward_action_rate is None


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"reward_action_rate": -0.1}, "reward_action_rate"),
        ({"robust_training": 1}, "robust_training"),
    ],
)
def test_bad_values_are_refused(changes: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        PpoHyperparameters(**changes)


def test_the_card_records_the_robustness_drawn() -> None:
    nominal = training_env_card(SMOKE.as_dict())
    assert nominal["robustness"] is None
    card = training_env_card(SMOKE.replace(robust_training=True).as_dict())
    robustness = card["robustness"]
    assert robustness["wind"]["speed_range"] == list(robust_training_config().wind.speed_range)
    assert robustness["action_delay_probability"] == 0.5
    assert robustness["mismatch"]["probability"] == 0.5
