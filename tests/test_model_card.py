"""The shipped model's card is generated from the training run, reward terms included."""

from __future__ import annotations

import dataclasses
import json

from train import evaluate_ppo
from train.hyperparameters import preset
from uav_nav_gym.config import RewardConfig


def test_the_card_names_every_reward_term_with_the_weight_the_run_used(tmp_path, monkeypatch):
    hp = preset("smoke").replace(reward_speed=3.0, reward_energy=0.05, reward_collision=7.0)
    run = tmp_path / "run"
    run.mkdir()
    summary = {
        "command": "python -m train.ppo --preset smoke --reward-speed 3 --reward-energy 0.05",
        "timesteps": 128,
        "wall_time_s": 1.0,
        "env_steps_per_s": 128.0,
        "hyperparameters": dataclasses.asdict(hp),
    }
    (run / "summary.json").write_text(json.dumps(summary))
    model = run / "model.zip"
    model.write_bytes(b"not a real model")
    monkeypatch.setattr(evaluate_ppo, "DEFAULT_MODEL", tmp_path / "shipped" / "ppo.zip")
    card = json.loads(evaluate_ppo.ship(model, run, {"success_rate": 1.0}).read_text())
    reward = card["training_env"]["reward"]
    assert set(reward) == {f.name for f in dataclasses.fields(RewardConfig)}
    assert (reward["speed"], reward["energy"], reward["collision"]) == (3.0, 0.05, 7.0)
    assert reward["success"] == hp.reward_success
    defaults = RewardConfig()
    untouched = {"progress", "control_effort", "proximity", "proximity_distance", "time"}
    assert all(reward[name] == getattr(defaults, name) for name in untouched)
    assert card["training_env"]["target_speed"] == [hp.target_speed_low, hp.target_speed_high]


def test_the_shipped_card_matches_its_own_hyperparameters():
    card = json.loads(evaluate_ppo.DEFAULT_MODEL.with_suffix(".json").read_text())
    assert card["training_env"] == evaluate_ppo.training_env_card(card["hyperparameters"])
    assert card["training_env"]["reward"]["energy"] == card["hyperparameters"]["reward_energy"]
