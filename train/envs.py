"""Training and evaluation envs: the plain ``UAVForest-v0`` (or ``UAVForest3D-v0``) with a
tree-density curriculum.

The agent observes the env's own ``Dict`` observation unchanged (no observation wrapper);
the only wrapper, :class:`DensityCurriculum`, changes the *next* forest's tree density.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import gymnasium as gym
import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from train.hyperparameters import PpoHyperparameters
from train.memory import MemoryVecEnv
from uav_nav_gym.config import EnvConfig, RewardConfig, robust_training_config, with_forest
from uav_nav_gym.config import preset as env_preset
from uav_nav_gym.env import UAVForestEnv
from uav_nav_gym.vec_env import BatchedVecEnv


class DensityCurriculum(
    gym.Wrapper[dict[str, np.ndarray], np.ndarray, dict[str, np.ndarray], np.ndarray]
):
    """Lets a callback set the tree density [trees/m^2] used from the next ``reset`` on."""

    def set_density(self, density: float) -> None:
        """Forests generated from the next reset have ``density`` trees per m^2 (trunks
        per m^2 of ``config.forest3d`` in the 3D world)."""
        base = self.env.unwrapped
        # EnvConfig is frozen; the env reads config.forest at every reset, so swapping the
        # config changes the next forest and nothing else (spaces do not depend on density).
        base.config = with_density(base.config, float(density))

    def get_density(self) -> float:
        """Current tree density [trees/m^2] (the 3D world's trunks per m^2)."""
        config = self.env.unwrapped.config
        world = config.forest if config.forest3d is None else config.forest3d
        return float(world.density)


def with_density(config: EnvConfig, density: float) -> EnvConfig:
    """``config`` with its world's density: the 2D forest's, or the 3D forest's trunks."""
    if config.forest3d is not None:
        return dataclasses.replace(
            config, forest3d=dataclasses.replace(config.forest3d, density=density)
        )
    return with_forest(config, density=density)


class ShallowInfoDummyVecEnv(DummyVecEnv):
    """DummyVecEnv that returns the step's info dicts without SB3's ``deepcopy``.

    The env builds fresh info dicts every step, so nothing is shared between steps; the
    deep copy of ~20 numpy-valued entries per env was about a tenth of training time.
    Only the terminal observation is copied (once per episode).
    """

    def step_wait(self) -> VecEnvStepReturn:
        # SB3's DummyVecEnv.step_wait, less the deepcopy of the infos.
        for i, env in enumerate(self.envs):
            obs, self.buf_rews[i], terminated, truncated, self.buf_infos[i] = env.step(
                self.actions[i]
            )
            self.buf_dones[i] = terminated or truncated
            self.buf_infos[i]["TimeLimit.truncated"] = truncated and not terminated
            if self.buf_dones[i]:
                # Copied: the reset below may reuse the env's observation arrays.
                self.buf_infos[i]["terminal_observation"] = {k: v.copy() for k, v in obs.items()}
                obs, self.reset_infos[i] = env.reset()
            self._save_obs(i, obs)
        return (
            self._obs_from_buf(),
            np.copy(self.buf_rews),
            np.copy(self.buf_dones),
            list(self.buf_infos),
        )


def training_config(hp: PpoHyperparameters, base: EnvConfig | None = None) -> EnvConfig:
    """The env config trained on: ``base`` (the default preset of ``hp.world``: ``default``
    in 2D, ``forest3d`` in 3D) with the training reward weights,
    commanded speeds drawn from ``[target_speed_low, target_speed_high]``, the curriculum's
    starting density and, with ``robust_training``, the robust training distribution
    (:func:`uav_nav_gym.config.robust_training_config`)."""
    base = base if base is not None else world_base_config(hp)
    reward = dataclasses.replace(
        base.reward if base.reward is not None else RewardConfig(),
        collision=hp.reward_collision,
        success=hp.reward_success,
        speed=hp.reward_speed,
        energy=hp.reward_energy,
        action_rate=hp.reward_action_rate,
    )
    speed = (
        hp.target_speed_low
        if hp.target_speed_low == hp.target_speed_high
        else (hp.target_speed_low, hp.target_speed_high)
    )
    config = dataclasses.replace(base, reward=reward, target_speed=speed)
    if hp.robust_training:
        config = robust_training_config(config)
    return with_density(config, hp.density_start)


def world_base_config(hp: PpoHyperparameters) -> EnvConfig:
    """The env preset of ``hp.world``: ``default`` (``UAVForest-v0``) or ``forest3d``
    (``UAVForest3D-v0``)."""
    return env_preset("forest3d" if hp.world == "3d" else "default")


def make_training_vec_env(hp: PpoHyperparameters, config: EnvConfig) -> VecEnv:
    """``hp.num_envs`` monitored, curriculum-wrapped envs, env i seeded with ``hp.seed + i``.

    ``hp.vec_env`` picks how they are stepped: ``"batched"`` (all in one compiled call,
    :class:`uav_nav_gym.vec_env.BatchedVecEnv`, episode statistics from a ``VecMonitor``),
    ``"dummy"`` (one ``env.step`` after the other) or ``"subproc"`` (one process per env);
    all three give the same transitions for the same seed. With ``hp.pilot_memory`` they
    are wrapped in :class:`train.memory.MemoryVecEnv`.
    """
    batched = hp.vec_env == "batched"

    def build() -> gym.Env:
        env = UAVForestEnv(config=config)
        # A batched env never calls the envs' step, so their Monitor would never record.
        return DensityCurriculum(env if batched else Monitor(env))

    factories: list[Callable[[], gym.Env]] = [build] * hp.num_envs
    vec_env: VecEnv
    if batched:
        vec_env = VecMonitor(BatchedVecEnv(factories, threads=hp.env_threads))
    elif hp.vec_env == "subproc":
        vec_env = SubprocVecEnv(factories, start_method="fork")
    else:
        vec_env = ShallowInfoDummyVecEnv(factories)
    vec_env.seed(hp.seed)
    if hp.pilot_memory:
        vec_env = MemoryVecEnv(vec_env)
    return vec_env
