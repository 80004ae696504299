"""Per-episode draws of the robustness options: which an episode has, and how severe.

Every robustness option of :class:`~uav_nav_gym.config.EnvConfig` (wind, lidar faults,
actuation delay, model mismatch) is drawn the same way at reset, after the forest and the
target speed, in the order wind, mismatch, faults, delay, from ``env.np_random``:

1. whether the episode has the option: with a ``probability`` below 1 one uniform ``u``
   is drawn and the option is on when ``u < probability`` (:func:`episode_has`); at
   probability 1 nothing is drawn. An episode without it is nominal for that option and
   draws nothing else for it;
2. its severities: a fixed number is flown as it is and draws nothing; a (low, high)
   range draws one value uniformly (:func:`draw_severity`; ``low == high`` draws nothing),
   in the order each option's config documents;
3. the option's own random parts (the wind's direction and gusts, the dead sector's
   bearing, the mismatch's ``u``), as before.

So a config whose options are all fixed and certain (the defaults, and every config
written before the ranges existed) draws exactly what it drew before, and each seed keeps
its forest under any option. :class:`~uav_nav_gym.vec_env.BatchedVecEnv` resets through
each sub-env, so its draws are the single env's.
"""

from __future__ import annotations

import numpy as np

from uav_nav_gym.config import Severity, severity_range


def draw_severity(value: Severity, rng: np.random.Generator) -> float:
    """The episode's value of a severity: ``value`` itself if fixed (or ``low == high``,
    nothing drawn), else one ``rng.uniform(low, high)``."""
    low, high = severity_range(value)
    if low == high:
        return low
    return float(rng.uniform(low, high))


def episode_has(enabled: bool, probability: float, rng: np.random.Generator) -> bool:
    """Whether this episode has an option that is ``enabled`` in the config with chance
    ``probability``: False without a draw when it is off, True without a draw at
    probability 1, else one ``rng.random() < probability``."""
    if not enabled:
        return False
    if probability >= 1.0:
        return True
    return bool(rng.random() < probability)
