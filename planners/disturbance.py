"""What the classical pilots believe about the external acceleration acting on them.

A :class:`DisturbanceObserver` estimates ``d`` (3,), world frame [m/s^2]: the part of the
vehicle's acceleration that the nominal model of the :class:`~uav_nav_gym.spec.VehicleSpec`
does not explain (wind drag, a wrong mass, drag or thrust map). It reads only what a pilot
may: two consecutive observations (velocity, attitude) and the action the pilot itself
sent in between.

Model
-----
Over the control period ``tau`` from observation ``k-1`` to ``k`` the nominal model of
eq. (1) predicts the mean acceleration

    a_nom = (T / m) z_B_mean - g z_W - R D R^T v |v|  (mean of both ends)

with ``T`` the thrust of the action sent (``uav_nav_gym.actions``, nominal map) and
``z_B_mean`` the mean body z axis over the period. The attitude follows its command as a
first-order lag of time constant ``tau_a`` (the spec's nominal one), so with
``e = exp(-tau / tau_a)`` and ``f = (tau_a / tau) (1 - e)`` the mean over the period of an
exponential from ``z_0`` to ``z_1`` is ``z_1 + c (z_0 - z_1)``, ``c = (f - e) / (1 - e)``
(0.343 for 0.05 s and 0.1 s): it needs the two observed ends only, not the command, so an
actuation delay does not bias it. The measured mean acceleration is ``(v_k - v_{k-1}) /
tau``; their difference is one measurement of ``d``:

    r_k = (v_k - v_{k-1}) / tau - a_nom.

The disturbance is modelled as a random walk, ``d_k = d_{k-1} + w_k``, measured as
``r_k = d_k + n_k``, and estimated by a scalar Kalman filter per axis (the same gain on
all three): with ``p`` the estimate's variance in units of the measurement variance ``r``,

    p <- p + q,   L_k = p / (p + 1),   d_k = d_{k-1} + L_k (r_k - d_{k-1}),   p <- (1 - L_k) p.

The process variance ``q`` (per period, in units of ``r``) is set by the steady-state gain
``L`` one asks for, ``q = L^2 / (1 - L)``, so the filter settles on the first-order observer
``d_k = d_{k-1} + L (r_k - d_{k-1})``. It starts from ``p_0 = initial_variance`` (100: the
disturbance is unknown at take-off), so its first gains are near 1 (0.99, 0.53, 0.40,
0.34, ...): a wrong thrust map, largest at take-off, is taken in within a few periods
instead of the steady observer's ``1 / L`` (a vehicle 30% too heavy with 30% too little
thrust falls at 6-8 m/s^2 until it is compensated, and starts 1.5 m above the ground).
For a constant disturbance ``d*`` the error after ``k`` periods is ``d* prod (1 - L_i)``;
in steady state it decays as ``(1 - L)^k``: with ``L = 0.3``, a time constant of
``-tau / ln(1 - L)`` = 0.28 s, fast against the wind's 1 s gust correlation time.

Why ``L = 0.3``: on tuning seeds 1000-1009 (``evaluate.py --suite robust --seed 1000
--episodes 10``, steady gains 0.15 / 0.3 / 0.6, before the diffuse start was added), 0.15
lost 2 (APF) to 3 (MPC) more of 10 flights in the 2 m/s wind than 0.3 (it lags the
gusts); 0.6 was within one flight of 10 of 0.3 under the 2 m/s wind, +-30% mismatch and
100 ms delay (MPC 8 / 9 / 10 against 9 / 9 / 10 successes, APF 7 / 9 / 10 against
7 / 8 / 9), so the smoother gain was kept.

Clamps: the horizontal estimate is limited to ``g tan(max_tilt)`` (beyond it the vehicle
could not compensate anyway; a larger estimate only winds up), the vertical one to
``vertical_limit`` (default g: the thrust range 0 .. 2 m g of the nominal map compensates
at most g either way; a 30% heavy vehicle with 30% weak rotors needs
``g (1 - 1.3 / 0.7)`` = -0.86 g while hovering). A
measurement is skipped (the estimate held) when it is not finite or when the velocity jump
is implausibly large (``outlier_acceleration``), e.g. after a reset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from planners.base import Observation
from planners.vectors import norm
from uav_nav_gym.actions import action_to_command
from uav_nav_gym.dynamics import rotation_from_quaternion
from uav_nav_gym.spec import VehicleSpec

__all__ = ["DisturbanceObserver", "DisturbanceParameters", "attitude_mean_weight"]


@dataclass(frozen=True)
class DisturbanceParameters:
    """Tuning of the disturbance observer (see the module docstring).

    Attributes:
        gain: ``L`` in (0, 1), the steady-state fraction of the residual taken per control
            period [-].
        initial_variance: the estimate's variance at take-off, in units of the
            measurement's [-] (large: the first gains are near 1).
        vertical_limit: clamp on ``|d_z|`` [m/s^2].
        horizontal_limit: clamp on ``|d_xy|`` [m/s^2]; None: ``g tan(max_tilt)``.
        outlier_acceleration: a residual larger than this is ignored [m/s^2].
    """

    gain: float = 0.3
    initial_variance: float = 100.0
    vertical_limit: float = 9.81
    horizontal_limit: float | None = None
    outlier_acceleration: float = 30.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gain) and 0.0 < self.gain < 1.0):
            raise ValueError(f"gain={self.gain!r} is invalid: expected a fraction in (0, 1).")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "gain" or value is None:
                continue
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{f.name}={value!r} is invalid: expected a finite value >= 0.")


def attitude_mean_weight(period: float, time_constant: float) -> float:
    """``c`` with ``mean z over the period = z_1 + c (z_0 - z_1)`` for a first-order lag
    of ``time_constant`` [s] over ``period`` [s] (module docstring); 0.5 if no lag."""
    if time_constant <= 0.0:
        return 0.5
    e = math.exp(-period / time_constant)
    f = time_constant / period * (1.0 - e)
    return (f - e) / (1.0 - e)


class DisturbanceObserver:
    """Estimates the external acceleration from the pilot's own observations and commands.

    Call :meth:`update` with each observation before computing the command, and
    :meth:`record` with the action sent; :attr:`estimate` is (3,) world [m/s^2].
    """

    def __init__(self, spec: VehicleSpec, parameters: DisturbanceParameters | None = None):
        self.spec = spec
        self.parameters = parameters or DisturbanceParameters()
        vehicle = spec.vehicle
        horizontal = self.parameters.horizontal_limit
        self._horizontal_limit = (
            vehicle.gravity * math.tan(vehicle.max_tilt) if horizontal is None else horizontal
        )
        self._mean_weight = attitude_mean_weight(
            spec.control_period, vehicle.attitude_time_constant
        )
        self.reset()

    def reset(self) -> None:
        """Forget the episode: estimate 0, no previous observation or action."""
        self.estimate = np.zeros(3)
        self.variance = self.parameters.initial_variance
        self._velocity: np.ndarray | None = None
        self._z_body: np.ndarray | None = None
        self._drag: np.ndarray | None = None
        self._action: np.ndarray | None = None
        self.residual = np.zeros(3)

    def update(self, obs: Observation) -> np.ndarray:
        """Fold in observation ``obs`` (the outcome of the last recorded action); returns
        the (3,) estimate [m/s^2] (a copy)."""
        velocity = np.asarray(obs["velocity"], dtype=np.float64)
        rotation = rotation_from_quaternion(obs["attitude"])
        z_body = rotation[:, 2].copy()
        drag = rotation @ (self.spec.drag * (rotation.T @ velocity)) * norm(velocity)
        if self._velocity is not None and self._action is not None:
            self._fold(velocity, z_body, drag)
        self._velocity, self._z_body, self._drag = velocity, z_body, drag
        return self.estimate.copy()

    def _fold(self, velocity: np.ndarray, z_body: np.ndarray, drag: np.ndarray) -> None:
        assert self._velocity is not None and self._z_body is not None
        assert self._drag is not None and self._action is not None
        vehicle = self.spec.vehicle
        thrust = action_to_command(self._action, vehicle).thrust
        c = self._mean_weight
        period = self.spec.control_period
        # Python floats, with the array form's operations in its order (the same estimate,
        # bit for bit, at a fraction of the cost: this runs every step).
        acceleration = thrust / vehicle.mass
        residual = []
        for axis, (z_now, z_before, drag_now, drag_before, v_now, v_before) in enumerate(
            zip(
                z_body.tolist(),
                self._z_body.tolist(),
                drag.tolist(),
                self._drag.tolist(),
                velocity.tolist(),
                self._velocity.tolist(),
                strict=True,
            )
        ):
            predicted = acceleration * (z_now + c * (z_before - z_now)) - 0.5 * (
                drag_now + drag_before
            )
            if axis == 2:
                predicted -= vehicle.gravity
            residual.append((v_now - v_before) / period - predicted)
        if not all(map(math.isfinite, residual)):
            return
        rx, ry, rz = residual
        if math.sqrt(rx * rx + ry * ry + rz * rz) > self.parameters.outlier_acceleration:
            return
        self.residual = np.array(residual)
        gain = self.parameters.gain
        self.variance += gain * gain / (1.0 - gain)
        step_gain = self.variance / (self.variance + 1.0)
        self.variance *= 1.0 - step_gain
        estimate = self.estimate + step_gain * (self.residual - self.estimate)
        self.estimate = self._clamped(estimate)

    def _clamped(self, estimate: np.ndarray) -> np.ndarray:
        horizontal = float(np.hypot(estimate[0], estimate[1]))
        if horizontal > self._horizontal_limit:
            estimate[:2] *= self._horizontal_limit / horizontal
        limit = self.parameters.vertical_limit
        estimate[2] = min(max(estimate[2], -limit), limit)
        return estimate

    def record(self, action: np.ndarray) -> None:
        """The (4,) action just sent (normalised, as returned by ``act``)."""
        self._action = np.asarray(action, dtype=np.float64).copy()
