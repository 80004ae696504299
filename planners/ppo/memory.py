"""The PPO pilot's memory of its last step: its previous action and the velocity change
since the previous observation, fed to the policy beside the observation.

Why: a memoryless policy sees a steady wind, a heavier vehicle or an actuation delay
only through the drift they cause, so it must react to the drift with a high gain, which
a smoothness loss (CAPS, ``train/caps.py``) takes away. The MPC carries a disturbance
estimate for this (``planners/mpc/observer.py``). With its previous action ``a_(t-1)``
and the velocity change ``v_t - v_(t-1)`` over the last control period, a policy can
compare what it commanded with what the vehicle did, which is what the disturbance is
(Kalman-free, one step of history, as legged-robot policies are fed their previous action).

Nothing here reads ground truth: both come from the pilot's own outputs and the
observations it was given. The env is unchanged; the pilot keeps the memory
(:class:`PilotMemory`, one episode at a time, as :class:`planners.ppo.policy.PpoPolicy`
flies) and training keeps it for a batch of envs (``train.memory.MemoryVecEnv``), the two
written to agree step for step (``tests/test_pilot_memory.py``).

Keys added to the observation (:data:`MEMORY_KEYS`):

- ``previous_action``: (4,) float32, the action the pilot sent before this observation,
  clipped to [-1, 1] as the env applies it; zeros at an episode's first step;
- ``velocity_change``: (3,) float32 [m/s], world frame, ``velocity - previous velocity``
  of the observations (the float32 values the pilot saw); zeros at the first step.

The encoders (:mod:`planners.ppo.features`, :mod:`planners.ppo.features3d`) append them to
the state part when the model's observation space has them (:func:`encode_memory`): the
previous action as it is, the velocity change in the yaw frame in units of
:data:`VELOCITY_CHANGE_SCALE`, clipped to +-:data:`VELOCITY_CHANGE_CLIP`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from gymnasium import spaces

MEMORY_KEYS: tuple[str, ...] = ("previous_action", "velocity_change")
MEMORY_INPUTS = 7
"""The numbers the memory adds to the encoding's state part."""
VELOCITY_CHANGE_SCALE = 0.25  # m/s: 5 m/s^2 over a 0.05 s control period
VELOCITY_CHANGE_CLIP = 3.0  # in VELOCITY_CHANGE_SCALE units
_VELOCITY_CHANGE_BOUND = 20.0  # m/s; the space's bound (twice the env's velocity bound)


def memory_spaces() -> dict[str, spaces.Box]:
    """The observation entries :data:`MEMORY_KEYS` add (float32 Boxes)."""
    return {
        "previous_action": spaces.Box(-1.0, 1.0, (4,), np.float32),
        "velocity_change": spaces.Box(
            -_VELOCITY_CHANGE_BOUND, _VELOCITY_CHANGE_BOUND, (3,), np.float32
        ),
    }


def with_memory_space(observation_space: spaces.Dict) -> spaces.Dict:
    """``observation_space`` with the memory's entries added (ValueError if present)."""
    clash = sorted(set(MEMORY_KEYS) & set(observation_space.spaces))
    if clash:
        raise ValueError(f"the observation space already has {clash}: wrap an env only once.")
    return spaces.Dict({**observation_space.spaces, **memory_spaces()})


def has_memory(observation_space: spaces.Space) -> bool:
    """Whether a model's observation space holds the memory's entries."""
    return isinstance(observation_space, spaces.Dict) and all(
        key in observation_space.spaces for key in MEMORY_KEYS
    )


class PilotMemory:
    """The memory of one pilot over one episode at a time.

    Call :meth:`reset` at the episode's start, :meth:`augment` on each observation before
    acting and :meth:`record` with the action taken.
    """

    def __init__(self) -> None:
        self._action = np.zeros(4, dtype=np.float32)
        self._velocity: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the last episode: the next observation is a first step."""
        self._action = np.zeros(4, dtype=np.float32)
        self._velocity = None

    def augment(self, obs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """``obs`` with ``previous_action`` and ``velocity_change`` added (a new dict;
        ``obs`` itself is not changed)."""
        velocity = np.asarray(obs["velocity"], dtype=np.float32)
        change = (
            np.zeros(3, dtype=np.float32)
            if self._velocity is None
            else (velocity - self._velocity).astype(np.float32)
        )
        self._velocity = velocity.copy()
        return {**obs, "previous_action": self._action.copy(), "velocity_change": change}

    def record(self, action: np.ndarray) -> None:
        """The action (4,) sent to the env after the last :meth:`augment`."""
        self._action = np.clip(np.asarray(action, dtype=np.float32).reshape(4), -1.0, 1.0)


def encode_memory(
    observations: Mapping[str, np.ndarray], out: np.ndarray, start: int, yaw_column: int
) -> None:
    """Write the memory's :data:`MEMORY_INPUTS` numbers of a batch into ``out[:, start:
    start + 7]`` (float32), the yaw's cosine and sine read from the state part's columns
    ``yaw_column`` and ``yaw_column + 1`` (already written; the float32 values, so the
    numbers do not depend on the batch).

    Args:
        observations: the batch, with ``previous_action`` (B, 4) and ``velocity_change``
            (B, 3) [m/s] world frame.
        out: (B, D) the encoding.
        start: the first of the memory's columns.
        yaw_column: where the state part holds the yaw's cosine (its sine next).
    """
    action = np.asarray(observations["previous_action"], dtype=np.float32)
    change = np.asarray(observations["velocity_change"], dtype=np.float32)
    cos, sin = out[:, yaw_column], out[:, yaw_column + 1]
    out[:, start : start + 4] = action
    forward = cos * change[:, 0] + sin * change[:, 1]
    left = -sin * change[:, 0] + cos * change[:, 1]
    scale = np.float32(VELOCITY_CHANGE_SCALE)
    for k, value in enumerate((forward, left, change[:, 2])):
        out[:, start + 4 + k] = np.clip(value / scale, -VELOCITY_CHANGE_CLIP, VELOCITY_CHANGE_CLIP)
