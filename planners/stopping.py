"""How fast a classical pilot may fly: the speed from which it can still stop in time.

Both classical pilots cap their speed by the same rule (issue 24): the vehicle must be
able to stop before the first point ahead that it has not seen free (unknown space, or an
obstacle). Each pilot measures that *free distance* in its own terms (the MPC along its
path on its map, :mod:`planners.mpc.policy`; the APF in a corridor of the current scan,
:mod:`planners.apf`); this module turns a free distance into a speed.

Model of a stop (what the pilot knows from its :class:`~uav_nav_gym.spec.VehicleSpec`):
from speed ``v`` the vehicle keeps its speed for a reaction time ``t_r`` (one control
period: the command that brakes is sent at the next step; plus the attitude time
constant: the tilt lags the command), then decelerates along its path with

    a(t) = min(j t, a_b) + k v(t)^2,

a jerk-limited ramp (``j``: the planner's jerk bound, ``inf`` for a pilot without one) to
the braking authority of the tilt limit ``a_b = g tan(max_tilt)`` (less the horizontal
disturbance the pilot estimates, which the rotors must also hold against), plus the
quadratic drag ``k = max(drag)`` [1/m], which in still air always helps a stop. The
distance to rest, ``s(v)``, is integrated once (:func:`stopping_distances`, 5 ms steps)
and inverted by interpolation: ``safe_speed(d)`` is the largest ``v`` with
``s(v) <= d``. It is exact for this model up to the time step (the integration
over-estimates each distance by at most ``v dt``: the rule errs on the safe side).

What it does not cover: the model ignores the wind's own drag relative to the air beyond
the estimated disturbance, and a pilot that tracks its speed reference with soft costs
(the MPC) may lag it; the tests (``tests/test_safe_speed.py``) fly the stop itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uav_nav_gym.spec import VehicleSpec

__all__ = ["TRUSTED_RANGE", "StoppingModel", "stopping_distances"]

TRUSTED_RANGE = 2.0
"""[m] how far a beam without a return is trusted to have seen free space: 2 m of the
nominal 3 m, since a range cut by a sensor fault also reads "no return" (the MPC's map
carves that far, ``planners.mpc.voxel_map.OccupancyParameters.free_range``; the APF sees
that far ahead at most)."""

# Integration step [s] of the stop and the speed grid [m/s] of the table.
_STEP = 0.005
_SPEED_STEP = 0.02
# The disturbance's share of the braking authority is rounded to this [m/s^2], so that a
# flight in gusts builds a few tables, not one per step.
_BRAKING_STEP = 0.25


def stopping_distances(
    speeds: np.ndarray,
    *,
    reaction_time: float,
    braking: float,
    jerk: float,
    drag: float,
) -> np.ndarray:
    """(N,) distance [m] to rest from each of ``speeds`` (N,) [m/s] under the module's model.

    Args:
        speeds: initial speeds >= 0 [m/s].
        reaction_time: ``t_r`` [s] at constant speed before braking starts.
        braking: ``a_b`` > 0 [m/s^2], the deceleration the rotors can give at most.
        jerk: ``j`` > 0 [m/s^3], how fast the deceleration builds up (``math.inf``: at once).
        drag: ``k`` >= 0 [1/m], quadratic drag coefficient (deceleration ``k v^2``).
    """
    if not braking > 0:
        raise ValueError(f"braking={braking!r} is invalid: expected a deceleration > 0 m/s^2.")
    if not jerk > 0:
        raise ValueError(f"jerk={jerk!r} is invalid: expected a jerk bound > 0 m/s^3 (or inf).")
    v = np.asarray(speeds, dtype=np.float64).copy()
    distance = v * max(reaction_time, 0.0)
    t = 0.0
    moving = v > 0
    while moving.any():
        t += _STEP
        deceleration = min(jerk * t, braking) + drag * v * v
        # Exact distance of the last partial step: v^2 / (2 a) once v < a dt.
        stopping = moving & (v <= deceleration * _STEP)
        distance[stopping] += v[stopping] ** 2 / (2.0 * deceleration[stopping])
        going = moving & ~stopping
        distance[going] += v[going] * _STEP
        v = np.where(going, v - deceleration * _STEP, 0.0)
        moving = going
    return distance


@dataclass(frozen=True)
class StoppingModel:
    """A pilot's stopping distance as a function of its speed, and its inverse.

    Attributes:
        reaction_time: ``t_r`` [s].
        braking: ``a_b`` [m/s^2] in calm conditions (``g tan(max_tilt)``).
        jerk: ``j`` [m/s^3] (``math.inf``: no jerk bound).
        drag: ``k`` [1/m].
        max_speed: the table covers speeds up to this [m/s].
    """

    reaction_time: float
    braking: float
    jerk: float
    drag: float
    max_speed: float = 8.0

    @classmethod
    def for_vehicle(
        cls, spec: VehicleSpec, *, jerk: float = math.inf, max_speed: float = 8.0
    ) -> StoppingModel:
        """The model of the spec's vehicle: reaction = control period + attitude time
        constant, braking = ``g tan(max_tilt)``, drag = the largest drag coefficient."""
        vehicle = spec.vehicle
        return cls(
            reaction_time=spec.control_period + vehicle.attitude_time_constant,
            braking=vehicle.gravity * math.tan(vehicle.max_tilt),
            jerk=jerk,
            drag=float(max(vehicle.drag)),
            max_speed=max_speed,
        )

    def distance(self, speed: float, disturbance: float = 0.0) -> float:
        """Distance [m] to rest from ``speed`` [m/s] while holding against a horizontal
        disturbance of norm ``disturbance`` [m/s^2] (interpolated in the table, on the safe
        side: the braking authority is rounded down to a table's)."""
        speeds, distances = self._table(self._braking(disturbance))
        if speed > speeds[-1]:
            return float(
                stopping_distances(
                    np.array([speed]),
                    reaction_time=self.reaction_time,
                    braking=self._braking(disturbance),
                    jerk=self.jerk,
                    drag=self.drag,
                )[0]
            )
        return float(np.interp(max(speed, 0.0), speeds, distances))

    def safe_speed(self, free_distance: float, disturbance: float = 0.0) -> float:
        """The largest speed [m/s] (at most ``max_speed``) from which the vehicle stops
        within ``free_distance`` [m] (0 for a distance <= 0)."""
        if not free_distance > 0:
            return 0.0
        speeds, distances = self._table(self._braking(disturbance))
        return float(np.interp(free_distance, distances, speeds))

    def cruise_limit(self, reserve: float) -> float:
        """The fastest cruise [m/s] whose drag ``k v^2`` leaves ``reserve`` (a share in
        [0, 1)) of the braking authority ``a_b`` free: ``sqrt((1 - reserve) a_b / k)``
        (inf without drag)."""
        if not 0.0 <= reserve < 1.0:
            raise ValueError(f"reserve={reserve!r} is invalid: expected a share in [0, 1).")
        if self.drag <= 0:
            return math.inf
        return math.sqrt((1.0 - reserve) * self.braking / self.drag)

    def _braking(self, disturbance: float) -> float:
        # Authority left after holding against the disturbance; never below 10% of it, so
        # a wrong estimate cannot stop the vehicle for good.
        return max(0.1 * self.braking, self.braking - max(disturbance, 0.0))

    def _table(self, braking: float) -> tuple[np.ndarray, np.ndarray]:
        """(speeds, distances) for the braking authority rounded down to a multiple of
        ``_BRAKING_STEP`` (never above the calm one): one table per step, built once."""
        braking = min(
            self.braking, max(_BRAKING_STEP, _BRAKING_STEP * math.floor(braking / _BRAKING_STEP))
        )
        cache = self.__dict__.setdefault("_tables", {})
        if braking not in cache:
            speeds = np.arange(0.0, self.max_speed + _SPEED_STEP, _SPEED_STEP)
            distances = stopping_distances(
                speeds,
                reaction_time=self.reaction_time,
                braking=braking,
                jerk=self.jerk,
                drag=self.drag,
            )
            cache[braking] = (speeds, np.maximum.accumulate(distances))
        return cache[braking]
