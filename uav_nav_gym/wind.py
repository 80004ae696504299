"""The wind an episode flies in: a mean vector plus Ornstein-Uhlenbeck gusts.

Model (see :class:`uav_nav_gym.config.WindConfig`): ``w(t) = mean + g(t)``, each gust
component an OU process ``dg = -g / T dt + sigma sqrt(2 / T) dW`` with stationary standard
deviation ``sigma`` and correlation time ``T``. It is sampled exactly at the physics
substep ``dt``: ``g_{j+1} = a g_j + sigma sqrt(1 - a^2) n_j``, ``a = exp(-dt / T)``,
``n_j ~ N(0, 1)``, so the statistics do not depend on ``dt`` (autocorrelation
``exp(-|lag| / T)``, variance ``sigma^2``). Substep ``j`` flies in ``mean + g_j``.

All draws come from the env's ``np_random``, in a fixed order: at reset the mean's speed
and direction (only for a speed range) then the first gust (only with gusts; its standard
deviation per axis is ``gust_std + gust_fraction * |mean|``, fixed for the episode); with
gusts,
at the first step of every block of ``GUST_BLOCK`` control periods, the
``(GUST_BLOCK * substeps, 3)`` standard normals of the whole block (one draw and one
compiled call per block instead of per step keeps the env's throughput). Without wind
nothing is drawn.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from uav_nav_gym.config import WindConfig

GUST_BLOCK = 64
"""Control periods of gusts drawn at once."""


@njit(cache=True)
def _gust_rows(
    gust: np.ndarray,
    normals: np.ndarray,
    decay: float,
    scale: np.ndarray,
    mean: np.ndarray,
    out: np.ndarray,
) -> None:
    """Row j of ``out`` (S, 3) = ``mean + g_j``; ``gust`` (3,) advances to ``g_S`` in place."""
    for j in range(out.shape[0]):
        for i in range(3):
            out[j, i] = mean[i] + gust[i]
            gust[i] = decay * gust[i] + scale[i] * normals[j, i]


class WindField:
    """One episode's wind (mutable: the gust state; owned by one env).

    Args:
        config: the wind model.
        substep_duration: physics substep dt [s].
        substeps: substeps per control period.
        rng: the env's ``np_random``; the episode's draws are made here.
    """

    def __init__(
        self,
        config: WindConfig,
        substep_duration: float,
        substeps: int,
        rng: np.random.Generator,
    ) -> None:
        if config.speed_range is not None:
            speed = float(rng.uniform(*config.speed_range))
            heading = float(rng.uniform(0.0, 2.0 * math.pi))
            mean = np.array([speed * math.cos(heading), speed * math.sin(heading), 0.0])
        else:
            mean = np.asarray(config.mean, dtype=np.float64)
            speed = math.hypot(*config.mean)
        self.mean: np.ndarray = mean
        """(3,) this episode's mean wind [m/s], world frame."""
        std = np.asarray(config.gust_std, dtype=np.float64)
        if any(config.gust_fraction):
            std = std + np.asarray(config.gust_fraction, dtype=np.float64) * speed
        self.gust_std: np.ndarray = std
        """(3,) this episode's stationary gust standard deviation per world axis [m/s]."""
        self._gusty = config.gusty
        self._gust = std * rng.standard_normal(3) if self._gusty else np.zeros(3)
        decay = math.exp(-substep_duration / config.gust_time_constant)
        self._decay = decay
        self._scale = std * math.sqrt(1.0 - decay * decay)
        self._substeps = substeps
        # Row b of the block: the wind over each substep of control period b of the block.
        self._block = np.empty((GUST_BLOCK if self._gusty else 1, substeps, 3))
        self._block[:] = mean + self._gust
        self._next = GUST_BLOCK if self._gusty else 0
        self._rows = self._block[0]

    @property
    def current(self) -> np.ndarray:
        """(3,) the wind over the last substep flown (at reset: the first one) [m/s]."""
        return self._rows[-1].copy()

    def advance(self, rng: np.random.Generator) -> np.ndarray:
        """(S, 3) the wind over each substep of the coming control period [m/s].

        With gusts, draws a block's normals from ``rng`` every ``GUST_BLOCK`` calls;
        without, draws nothing. The rows stay valid until the next call.
        """
        if self._gusty:
            if self._next == GUST_BLOCK:
                normals = rng.standard_normal((GUST_BLOCK * self._substeps, 3))
                flat = self._block.reshape(GUST_BLOCK * self._substeps, 3)
                _gust_rows(self._gust, normals, self._decay, self._scale, self.mean, flat)
                self._next = 0
            self._rows = self._block[self._next]
            self._next += 1
        return self._rows
