"""The paper's Control module: a flat-output reference -> collective thrust, roll, pitch.

By differential flatness, the thrust vector the rotors must produce is

    f = m (a_ref + Kp (p_ref - p) + Kv (v_ref - v) + g z_W + R D R^T v |v|)

(the last term cancels the drag of eq. (1) at the current velocity), minus ``m d`` for an
estimated external acceleration ``d`` (:mod:`planners.disturbance`) if the caller passes
one, so that a constant wind or a wrong thrust map leaves no steady error. Its norm is the
collective thrust, its direction the body z axis; with the yaw psi the vehicle has over the
control period this fixes roll and pitch: with f' = Rz(-psi) f / |f|, roll = asin(-f'_y)
and pitch = atan2(f'_x, f'_z). Roll and pitch act in the frame of the vehicle's actual yaw
(the dynamics' Rz(yaw) Ry(pitch) Rx(roll)), so psi is the observed yaw advanced by half a
period of the yaw-rate command (limited to the vehicle's), not the reference yaw: while a
large yaw change is under way (a turn of the held yaw, at most 1.5 rad/s), the reference
yaw would tilt the thrust in the wrong direction.
The tilt is limited to the vehicle's max tilt by shortening the horizontal part of f
(vertical authority first, so a saturated manoeuvre never costs altitude), and yaw is
held by a proportional yaw-rate command. The result goes through
:mod:`uav_nav_gym.actions`, so it always lies in the action space.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planners.base import Observation
from planners.vectors import norm
from uav_nav_gym.actions import AttitudeCommand, command_to_action
from uav_nav_gym.dynamics import rotation_from_quaternion, wrap_angle, yaw_from_quaternion
from uav_nav_gym.spec import VehicleSpec


@dataclass(frozen=True)
class ControllerGains:
    """Feedback gains of the tracking controller.

    Attributes:
        position: Kp [1/s^2] on the position error.
        velocity: Kv [1/s] on the velocity error (critically damped with Kp by default).
        yaw: yaw-rate command per radian of yaw error [1/s].
        max_feedback_acceleration: clamp on |Kp e_p + Kv e_v| [m/s^2], so a large error
            (after a disturbance or a replanned reference) gives a firm, not violent, reply.
    """

    position: float = 2.0
    velocity: float = 2.8
    yaw: float = 1.5
    max_feedback_acceleration: float = 4.0

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "yaw", "max_feedback_acceleration"):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                raise ValueError(f"{name}={value!r} is invalid: expected a finite gain >= 0.")


@dataclass(frozen=True)
class Reference:
    """A flat-output reference, world frame: position [m], velocity [m/s],
    acceleration [m/s^2] (all (3,)), yaw [rad]."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    yaw: float


class AttitudeThrustController:
    """Tracks a :class:`Reference` with attitude and collective thrust commands."""

    def __init__(self, spec: VehicleSpec, gains: ControllerGains | None = None) -> None:
        self.spec = spec
        self.gains = gains or ControllerGains()
        self._drag = spec.drag

    def desired_acceleration(self, obs: Observation, reference: Reference) -> np.ndarray:
        """(3,) world acceleration a_ref + clamped PD feedback [m/s^2] (before gravity/drag)."""
        position = np.asarray(obs["position"], dtype=np.float64)
        velocity = np.asarray(obs["velocity"], dtype=np.float64)
        feedback = self.gains.position * (reference.position - position) + self.gains.velocity * (
            reference.velocity - velocity
        )
        size = float(np.linalg.norm(feedback))
        limit = self.gains.max_feedback_acceleration
        if size > limit:
            feedback *= limit / size
        return np.asarray(reference.acceleration, dtype=np.float64) + feedback

    def command_for_acceleration(
        self,
        obs: Observation,
        acceleration: np.ndarray,
        yaw: float,
        disturbance: np.ndarray | None = None,
    ) -> AttitudeCommand:
        """Thrust/roll/pitch/yaw-rate that produce world ``acceleration`` [m/s^2] at ``yaw``.

        ``disturbance`` (3,) world [m/s^2] is the estimated external acceleration
        (:mod:`planners.disturbance`); the rotors are asked for ``acceleration -
        disturbance``, so the vehicle's total acceleration is ``acceleration``.
        """
        vehicle = self.spec.vehicle
        velocity = np.asarray(obs["velocity"], dtype=np.float64)
        rotation = rotation_from_quaternion(obs["attitude"])
        body_velocity = rotation.T @ velocity
        drag = rotation @ (self._drag * body_velocity) * norm(velocity)
        # From here on Python floats, with the array form's operations in its order (the
        # same command, bit for bit, at a fraction of the cost: this runs every step).
        wanted = np.asarray(acceleration, dtype=np.float64)
        if disturbance is not None:
            wanted = wanted - np.asarray(disturbance, dtype=np.float64)
        (wx, wy, wz), (dx, dy, dz) = wanted.tolist(), drag.tolist()
        mass = vehicle.mass
        force = _limit_tilt(
            mass * (wx + dx), mass * (wy + dy), mass * (wz + dz) + mass * vehicle.gravity,
            vehicle.max_tilt,
        )  # fmt: skip
        thrust = math.sqrt(force[0] * force[0] + force[1] * force[1] + force[2] * force[2])
        current_yaw = yaw_from_quaternion(obs["attitude"])
        yaw_rate = self.gains.yaw * wrap_angle(yaw - current_yaw)
        limit = vehicle.max_yaw_rate
        heading = current_yaw + 0.5 * self.spec.control_period * max(-limit, min(limit, yaw_rate))
        cos_yaw, sin_yaw = math.cos(heading), math.sin(heading)
        direction = (force[0] / thrust, force[1] / thrust, force[2] / thrust)
        # Rz(-yaw) applied to the thrust direction.
        fx = cos_yaw * direction[0] + sin_yaw * direction[1]
        fy = -sin_yaw * direction[0] + cos_yaw * direction[1]
        fz = direction[2]
        roll = math.asin(max(-1.0, min(1.0, -fy)))
        pitch = math.atan2(fx, fz)
        return AttitudeCommand(thrust=thrust, roll=roll, pitch=pitch, yaw_rate=yaw_rate)

    def action(
        self, obs: Observation, reference: Reference, disturbance: np.ndarray | None = None
    ) -> np.ndarray:
        """(4,) float32 action in [-1, 1] tracking ``reference`` (compensating the estimated
        external acceleration ``disturbance`` (3,) [m/s^2], if given)."""
        acceleration = self.desired_acceleration(obs, reference)
        command = self.command_for_acceleration(obs, acceleration, reference.yaw, disturbance)
        return command_to_action(command, self.spec.vehicle)


def _limit_tilt(fx: float, fy: float, fz: float, max_tilt: float) -> tuple[float, float, float]:
    """The force (fx, fy, fz) [N] with its angle from world z at most ``max_tilt`` [rad];
    vertical part kept.

    A downward or zero vertical demand is raised to a small upward thrust: a quadrotor
    cannot push down, and a finite direction keeps the attitude well defined.
    """
    vertical = max(fz, 1e-3)
    horizontal_norm = math.sqrt(fx * fx + fy * fy)
    limit = vertical * math.tan(max_tilt)
    scale = limit / horizontal_norm if horizontal_norm > limit else 1.0
    return fx * scale, fy * scale, vertical
