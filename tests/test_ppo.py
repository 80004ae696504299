"""PPO pipeline: training runs, saves, reloads bit-identically, is seeded; loading fails clearly.

The training runs use the ``smoke`` preset (a tiny net, 4 envs, 2,048 steps), so the whole
file takes well under a minute and a half on two cores.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from evaluation.cells import Cell
from planners.base import make_policy
from planners.ppo import policy as ppo_policy
from planners.ppo.policy import PpoPolicy, default_model, load_model
from train.envs import DensityCurriculum, make_training_vec_env, training_config
from train.hyperparameters import PpoHyperparameters, preset
from train.model import build_model
from train.ppo import train
from train.validation import validate
from uav_nav_gym.config import EnvConfig, LidarConfig
from uav_nav_gym.config import preset as env_preset
from uav_nav_gym.env import UAVForestEnv
from uav_nav_gym.seeding import VALIDATION
from uav_nav_gym.spec import VehicleSpec

SMOKE = preset("smoke")


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict, PPO]:
    out = tmp_path_factory.mktemp("smoke")
    model, summary = train(SMOKE, out, progress_bar=False, tensorboard=False)
    return out, summary, model


@pytest.fixture(scope="module")
def spec() -> VehicleSpec:
    return VehicleSpec.from_config(EnvConfig())


def _observations(count: int) -> list[dict[str, np.ndarray]]:
    env = UAVForestEnv(preset="default")
    obs, _ = env.reset(seed=VALIDATION.start)
    rng = np.random.default_rng(1)
    observations = [obs]
    for _ in range(count - 1):
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-0.2, 0.2, 4).astype(np.float32))
        if terminated or truncated:
            obs, _ = env.reset()
        observations.append(obs)
    return observations


def test_short_training_run_saves_and_reloads_bit_identically(smoke_run, spec):
    out, summary, trained = smoke_run
    assert summary["timesteps"] >= SMOKE.total_timesteps
    assert (out / "final_model.zip").is_file() and (out / "summary.json").is_file()
    # The in-memory model that was just trained vs. the pilot loading its saved file.
    pilot = PpoPolicy(spec, model=out / "final_model.zip")
    pilot.reset(seed=0)
    for obs in _observations(20):
        expected, _ = trained.predict({k: v[None] for k, v in obs.items()}, deterministic=True)
        action = pilot.act(obs)
        assert action.shape == (4,) and action.dtype == np.float32
        assert np.all(np.abs(action) <= 1.0)
        np.testing.assert_array_equal(action, np.clip(expected.reshape(4), -1, 1))


def test_make_policy_builds_the_ppo_pilot(smoke_run, spec):
    out, _, _ = smoke_run
    pilot = make_policy("ppo", spec, model=str(out / "final_model.zip"), deterministic=True)
    assert pilot.name == "ppo"
    with pytest.raises(ValueError, match="unknown option"):
        make_policy("ppo", spec, modle="x.zip")


def test_two_seeded_runs_give_identical_parameters(tmp_path):
    hp = SMOKE.replace(total_timesteps=2_048, seed=3)
    parameters = []
    for name in ("a", "b"):
        model, _ = train(hp, tmp_path / name, progress_bar=False, tensorboard=False)
        parameters.append(model.policy.state_dict())
    assert parameters[0].keys() == parameters[1].keys()
    for key in parameters[0]:
        assert torch.equal(parameters[0][key], parameters[1][key]), key


def test_corrupt_model_file_is_a_clear_error(tmp_path, spec):
    bad = tmp_path / "corrupt.zip"
    bad.write_bytes(b"this is not a zip file" * 10)
    with pytest.raises(ValueError, match=r"corrupt\.zip.*corrupt"):
        PpoPolicy(spec, model=bad)


def test_missing_model_file_is_a_clear_error(tmp_path, spec):
    missing = tmp_path / "nowhere.zip"
    with pytest.raises(FileNotFoundError, match=r"nowhere\.zip does not exist"):
        PpoPolicy(spec, model=missing)


def _untrained_model(tmp_path: Path, config: EnvConfig, hp: PpoHyperparameters) -> Path:
    env = make_training_vec_env(hp.replace(num_envs=1, batch_size=hp.n_steps), config)
    path = tmp_path / "other.zip"
    build_model(hp.replace(num_envs=1, batch_size=hp.n_steps), env, config, None).save(path)
    env.close()
    return path


def test_model_for_another_lidar_is_a_clear_error(tmp_path, spec):
    config = dataclasses.replace(EnvConfig(), lidar=LidarConfig(channels=8, azimuth_bins=45))
    path = _untrained_model(tmp_path, training_config(SMOKE, config), SMOKE)
    with pytest.raises(ValueError, match=r"other\.zip.*'points' has shape \(360, 3\).*\(1440, 3\)"):
        PpoPolicy(spec, model=path)
    # ... and it loads for the spec it was trained for.
    assert load_model(path, VehicleSpec.from_config(config)) is not None


def test_model_for_another_lidar_range_is_a_clear_error(tmp_path, spec):
    config = dataclasses.replace(EnvConfig(), lidar=LidarConfig(max_range=5.0))
    path = _untrained_model(tmp_path, training_config(SMOKE, config), SMOKE)
    with pytest.raises(ValueError, match=r"max_range 5\.0 m.*3\.0 m"):
        PpoPolicy(spec, model=path)


def test_shipped_model_loads_and_acts_finitely(spec):
    pilot = PpoPolicy(spec)
    for obs in _observations(5):
        action = pilot.act(obs)
        assert action.shape == (4,) and np.all(np.isfinite(action))


def test_the_model_is_loaded_once_per_process_and_shared_read_only(tmp_path, spec):

    copy = tmp_path / "copy.zip"
    copy.write_bytes(ppo_policy.DEFAULT_MODEL.read_bytes())
    first, second = PpoPolicy(spec, model=copy), PpoPolicy(spec, model=tmp_path / "." / "copy.zip")
    assert first is not second and first.model is second.model  # one load, two pilots
    # Flying one pilot leaves the shared model as it was: the other pilot's actions equal
    # those of the same file read independently by stable-baselines3.
    observations = _observations(6)
    for obs in observations:
        first.act(obs)
    reference = PPO.load(copy, device="cpu", custom_objects=ppo_policy._INFERENCE_OBJECTS)
    for obs in observations:
        expected, _ = reference.predict({k: obs[k] for k in second._shapes}, deterministic=True)
        np.testing.assert_array_equal(second.act(obs), np.clip(expected, -1, 1))
    # A rewritten file is read again.
    before = copy.stat().st_mtime_ns
    copy.write_bytes(copy.read_bytes())
    if copy.stat().st_mtime_ns == before:  # a coarse file-system clock
        import os

        os.utime(copy, ns=(before + 10**9, before + 10**9))
    assert PpoPolicy(spec, model=copy).model is not first.model


def test_hyperparameters_validate():
    with pytest.raises(ValueError, match="batch_size"):
        PpoHyperparameters(num_envs=3, n_steps=100, batch_size=64)
    with pytest.raises(ValueError, match="held-out"):
        PpoHyperparameters(seed=VALIDATION.start)


def test_training_resumes_from_a_checkpoint(smoke_run, tmp_path):
    out, _, _ = smoke_run
    _, summary = train(
        SMOKE.replace(total_timesteps=2 * SMOKE.total_timesteps),
        tmp_path,
        resume=out / "final_model.zip",
        progress_bar=False,
        tensorboard=False,
    )
    assert summary["timesteps"] == 2 * SMOKE.total_timesteps
    assert summary["timesteps_this_run"] == SMOKE.total_timesteps


def test_shipped_model_flies_a_smaller_volume_but_refuses_a_larger_one():
    from uav_nav_gym.config import ForestConfig
    from uav_nav_gym.config import preset as env_preset

    smaller = VehicleSpec.from_config(env_preset("paper"))
    assert make_policy("ppo", smaller).name == "ppo"
    wider = VehicleSpec.from_config(EnvConfig(forest=ForestConfig(width=20.0)))
    with pytest.raises(ValueError, match="does not lie inside"):
        make_policy("ppo", wider)


def test_density_curriculum_changes_the_next_forest():
    env = DensityCurriculum(UAVForestEnv(preset="default"))
    env.set_density(0.0)
    env.reset(seed=5)
    assert env.unwrapped.forest.num_trees == 0
    env.set_density(0.2)
    env.reset(seed=5)
    area = env.unwrapped.config.forest.length * env.unwrapped.config.forest.width
    assert env.get_density() == 0.2
    assert env.unwrapped.forest.num_trees > 0.1 * area  # denser than the default 0.1 / m^2


class _ConstantModel:
    """A 'model' whose every action is the same: enough for the evaluation loop."""

    def __init__(self, action: np.ndarray) -> None:
        self.action = action

    def predict(self, batch, deterministic=True):
        return np.tile(self.action, (len(batch["hits"]), 1)), None


def test_validation_cells_fly_each_density_and_commanded_speed_on_the_same_seeds():
    base = EnvConfig()
    seeds = [VALIDATION.start + k for k in range(3)]
    cells = (Cell("default", 1.0, 0.1), Cell("default", 2.5, 0.3))
    hover = _ConstantModel(np.zeros(4, dtype=np.float32))
    validation = validate(hover, seeds, cells, base=dataclasses.replace(base, time_limit=1.0))
    assert list(validation.cells) == list(cells)
    for cell, result in validation.cells.items():
        assert [e.seed for e in result.episodes] == seeds
        assert all(e.cell == cell for e in result.episodes)
        # Hovering at rest for the whole (1 s) flight: the speed error is the commanded
        # speed itself, and the episode times out after time_limit / control_period steps.
        assert all(e.metrics.timeout and e.metrics.steps == 10 for e in result.episodes)
        assert result.speed_error == pytest.approx(cell.target_speed, rel=0.02)
        assert result.success_rate == 0.0 and result.rate("timeout") == 1.0
        # Wilson's interval for 0 of 3 (closed form: [0, z^2 / (n + z^2)]).
        z2 = 1.959963984540054**2
        assert result.success_interval.low == pytest.approx(0.0, abs=1e-12)
        assert result.success_interval.high == pytest.approx(z2 / (3 + z2))
    assert len(validation.pooled.episodes) == 6
    # The cells' forests: the same seed at another density is another forest.
    env = UAVForestEnv(
        config=dataclasses.replace(base, forest=dataclasses.replace(base.forest, density=0.3))
    )
    env.reset(seed=seeds[0])
    dense = len(env.unwrapped.forest.trees)
    env = UAVForestEnv(
        config=dataclasses.replace(base, forest=dataclasses.replace(base.forest, density=0.1))
    )
    env.reset(seed=seeds[0])
    assert dense > 2 * len(env.unwrapped.forest.trees)


def test_the_model_card_lists_every_stage_the_model_descends_from(tmp_path):
    import json

    from train.evaluate_ppo import training_chain

    first, second, third = (tmp_path / name for name in ("first", "second", "third"))
    for run, parent in ((first, None), (second, first), (third, second)):
        run.mkdir()
        summary = {"command": f"train {run.name}", "timesteps": 10, "wall_time_s": 1.0}
        if parent is not None:
            summary["initialised_from"] = str(parent / "selected_model.zip")
        (run / "summary.json").write_text(json.dumps(summary))
    chain = training_chain(third)
    assert [stage["command"] for stage in chain] == ["train first", "train second", "train third"]
    assert training_chain(tmp_path / "missing") == []


SPEC_3D = VehicleSpec.from_config(env_preset("forest3d"))


def test_the_pilot_picks_the_shipped_model_of_its_world(spec):
    assert PpoPolicy(spec).model_path == ppo_policy.DEFAULT_MODEL
    assert default_model(spec) == ppo_policy.DEFAULT_MODEL
    pilot = PpoPolicy(SPEC_3D)
    assert pilot.model_path == ppo_policy.DEFAULT_MODEL_3D
    extractor = pilot.model.policy_kwargs["features_extractor_kwargs"]
    assert extractor["encoding"] == "3d" and extractor["channels"] == 32
    env = UAVForestEnv(preset="forest3d")
    obs, _ = env.reset(seed=VALIDATION.start)
    for _ in range(5):
        action = pilot.act(obs)
        assert action.shape == (4,) and np.all(np.isfinite(action))
        obs, *_ = env.step(action)


def test_an_explicit_2d_model_on_the_3d_lidar_is_refused_with_what_it_expects():
    with pytest.raises(
        ValueError,
        match=r"ppo_uavforest\.zip: observation 'points' has shape \(1440, 3\), but this "
        r"vehicle spec implies \(2880, 3\) \(lidar 32 channels x 90 bins.*python -m train\.ppo",
    ):
        PpoPolicy(SPEC_3D, model=ppo_policy.DEFAULT_MODEL)
    # ... and the 3D model on the 2D lidar likewise.
    with pytest.raises(ValueError, match=r"'points' has shape \(2880, 3\).*\(1440, 3\)"):
        PpoPolicy(VehicleSpec.from_config(EnvConfig()), model=ppo_policy.DEFAULT_MODEL_3D)


def test_a_spec_no_shipped_model_fits_names_both_and_the_fix():
    config = dataclasses.replace(EnvConfig(), lidar=LidarConfig(channels=8, azimuth_bins=45))
    with pytest.raises(ValueError, match=r"no shipped PPO model fits.*8 channels x 45 bins") as e:
        PpoPolicy(VehicleSpec.from_config(config))
    message = str(e.value)
    assert "ppo_uavforest.zip" in message and "ppo_uavforest3d.zip" in message
    assert "--world 3d" in message and "model=PATH" in message
