"""The pilot's memory for a batch of training envs: :class:`MemoryVecEnv`.

:mod:`planners.ppo.memory` says what the memory is and why; this wrapper keeps it for
every env of a ``VecEnv`` as :class:`planners.ppo.memory.PilotMemory` keeps it for one
pilot, so a model trained on it sees at training what :class:`planners.ppo.policy.PpoPolicy`
gives it in flight (``tests/test_pilot_memory.py`` checks the two step for step).
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from planners.ppo.memory import with_memory_space


class MemoryVecEnv(VecEnvWrapper):
    """``venv`` with ``previous_action`` and ``velocity_change`` added to its ``Dict``
    observations (:mod:`planners.ppo.memory`).

    Each env's memory starts over at its episodes' first observation (after ``reset`` and
    after an automatic reset at a done): previous action zeros, velocity change zeros. A
    finished episode's ``terminal_observation`` (in its info) gets the memory of that last
    step, so a truncated episode's value is bootstrapped on what the policy would have seen.

    The wrapped env's arrays are passed through as they are (``BatchedVecEnv`` reuses
    its buffers, so copy what must outlive the next step); the memory's are new arrays.
    """

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv, observation_space=with_memory_space(venv.observation_space))
        self._actions = np.zeros((self.num_envs, 4), dtype=np.float32)
        self._velocity = np.zeros((self.num_envs, 3), dtype=np.float32)

    def _first(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        self._velocity[:] = obs["velocity"]
        return {
            **obs,
            "previous_action": np.zeros((self.num_envs, 4), dtype=np.float32),
            "velocity_change": np.zeros((self.num_envs, 3), dtype=np.float32),
        }

    def reset(self) -> dict[str, np.ndarray]:  # type: ignore[override]
        return self._first(self.venv.reset())  # type: ignore[arg-type]

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.clip(np.asarray(actions, dtype=np.float32), -1.0, 1.0).reshape(
            self.num_envs, 4
        )
        self.venv.step_async(actions)

    def step_wait(self):  # type: ignore[override]
        obs, rewards, dones, infos = self.venv.step_wait()
        velocity = np.asarray(obs["velocity"], dtype=np.float32)
        change = (velocity - self._velocity).astype(np.float32)
        previous = self._actions.copy()
        for i in np.flatnonzero(dones):
            terminal = infos[i].get("terminal_observation")
            if terminal is not None:
                last = np.asarray(terminal["velocity"], dtype=np.float32)
                infos[i]["terminal_observation"] = {
                    **terminal,
                    "previous_action": previous[i].copy(),
                    "velocity_change": (last - self._velocity[i]).astype(np.float32),
                }
            # The returned observation is the next episode's first.
            previous[i] = 0.0
            change[i] = 0.0
        self._velocity = velocity.copy()
        return (
            {**obs, "previous_action": previous, "velocity_change": change},
            rewards,
            dones,
            infos,
        )
