"""The quadrotor model of Bui et al. 2024, eq. (1), as pure functions.

    p' = v
    v' = -g z_W + (T / m) z_B - R D R^T (v - w) |v - w|
    roll'  = (roll_cmd  - roll)  / tau_att      (first-order attitude response)
    pitch' = (pitch_cmd - pitch) / tau_att
    yaw'   = yaw_rate_cmd

R = Rz(yaw) Ry(pitch) Rx(roll) is world-from-body (Euler ZYX), z_B = R e_z, z_W = e_z,
w the wind (world frame, 0 without wind: the drag then acts on v itself, bit for bit).
The state is integrated with classical RK4 at the physics rate; the command
(T / m, roll_cmd, pitch_cmd, yaw_rate_cmd) and the wind are held over each substep and may
change between substeps (an actuation delay switches the command mid-period).

State layout (a plain (9,) float64 array so the integrator can run compiled):
``[px, py, pz, vx, vy, vz, roll, pitch, yaw]``; use :class:`StateView` / the ``*_SLICE``
names, never bare indices.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from uav_nav_gym.actions import AttitudeCommand
from uav_nav_gym.config import MISMATCH_PARAMETERS, MismatchConfig, VehicleConfig
from uav_nav_gym.randomization import draw_severity

STATE_DIM = 9
POSITION_SLICE = slice(0, 3)
VELOCITY_SLICE = slice(3, 6)
EULER_SLICE = slice(6, 9)


class StepResult(NamedTuple):
    """What one control period produced.

    Attributes:
        state: (9,) state at the end of the period.
        acceleration: (3,) world-frame acceleration v' at the end of the period [m/s^2].
        rotor_acceleration: (3,) mean over the period of (T/m) z_B - g z_W [m/s^2], the
            acceleration the rotors produce beyond hovering (the paper's energy term).
    """

    state: np.ndarray
    acceleration: np.ndarray
    rotor_acceleration: np.ndarray


class PhysicalParameters(NamedTuple):
    """The true vehicle an episode flies (nominal unless ``EnvConfig.mismatch`` is on).

    Attributes:
        mass: [kg].
        drag: (3,) float64 diagonal of D [1/m].
        thrust_scale: the rotors' thrust is ``thrust_scale`` times the commanded thrust of
            the nominal action map (so the thrust limits scale by it too).
        attitude_time_constant: [s].
    """

    mass: float
    drag: np.ndarray
    thrust_scale: float
    attitude_time_constant: float

    def dynamics(self, gravity: float) -> DynamicsParameters:
        """The parameters eq. (1) reads of this vehicle, for :func:`integrate`."""
        return DynamicsParameters(
            gravity=float(gravity),
            drag=self.drag,
            attitude_time_constant=float(self.attitude_time_constant),
        )


class DynamicsParameters(NamedTuple):
    """What eq. (1) needs of the vehicle beyond the command, as :func:`integrate` takes it
    (build it once per episode: :meth:`PhysicalParameters.dynamics`).

    Attributes:
        gravity: g [m/s^2].
        drag: (3,) float64 C-contiguous diagonal of D [1/m].
        attitude_time_constant: tau_att [s].
    """

    gravity: float
    drag: np.ndarray
    attitude_time_constant: float


def nominal_parameters(vehicle: VehicleConfig) -> PhysicalParameters:
    """The parameters of ``vehicle`` itself (thrust scale 1)."""
    return PhysicalParameters(
        mass=vehicle.mass,
        drag=np.asarray(vehicle.drag, dtype=np.float64),
        thrust_scale=1.0,
        attitude_time_constant=vehicle.attitude_time_constant,
    )


def perturbed_parameters(
    vehicle: VehicleConfig, mismatch: MismatchConfig, rng: np.random.Generator
) -> PhysicalParameters:
    """One episode's true vehicle: each parameter ``nominal * (1 + bound * u)``.

    When ``mismatch`` is on, draws from ``rng`` each bound given as a range (mass, drag,
    thrust, attitude time constant; :func:`uav_nav_gym.randomization.draw_severity`), then
    four ``u ~ U(-1, 1)`` in the same order; nothing otherwise (then the nominal
    parameters). Whether the episode is perturbed at all (``mismatch.probability``) is
    the caller's draw.
    """
    if not mismatch.enabled:
        return nominal_parameters(vehicle)
    mass, drag, thrust, tau = (
        draw_severity(getattr(mismatch, name), rng) for name in MISMATCH_PARAMETERS
    )
    u = rng.uniform(-1.0, 1.0, size=4)
    return PhysicalParameters(
        mass=vehicle.mass * (1.0 + mass * u[0]),
        drag=np.asarray(vehicle.drag, dtype=np.float64) * (1.0 + drag * u[1]),
        thrust_scale=1.0 + thrust * u[2],
        attitude_time_constant=vehicle.attitude_time_constant * (1.0 + tau * u[3]),
    )


def make_state(position: np.ndarray, velocity: np.ndarray, euler: np.ndarray) -> np.ndarray:
    """(9,) state from position (3,) [m], velocity (3,) [m/s], euler (roll, pitch, yaw) [rad]."""
    state = np.empty(STATE_DIM, dtype=np.float64)
    state[POSITION_SLICE] = position
    state[VELOCITY_SLICE] = velocity
    state[EULER_SLICE] = euler
    return state


@njit(cache=True)
def rotation_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(3, 3) world-from-body rotation Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    r = np.empty((3, 3))
    r[0, 0] = cy * cp
    r[0, 1] = cy * sp * sr - sy * cr
    r[0, 2] = cy * sp * cr + sy * sr
    r[1, 0] = sy * cp
    r[1, 1] = sy * sp * sr + cy * cr
    r[1, 2] = sy * sp * cr - cy * sr
    r[2, 0] = -sp
    r[2, 1] = cp * sr
    r[2, 2] = cp * cr
    return r


@njit(cache=True)
def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(4,) unit quaternion (w, x, y, z), world-from-body, of Euler ZYX angles [rad]."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    q = np.empty(4)
    q[0] = cr * cp * cy + sr * sp * sy
    q[1] = sr * cp * cy - cr * sp * sy
    q[2] = cr * sp * cy + sr * cp * sy
    q[3] = cr * cp * sy - sr * sp * cy
    return q


@njit(cache=True)
def _derivative(
    s: np.ndarray,
    thrust_per_mass: float,
    roll_cmd: float,
    pitch_cmd: float,
    yaw_rate_cmd: float,
    wind: np.ndarray,
    gravity: float,
    drag: np.ndarray,
    tau_att: float,
    out: np.ndarray,
) -> None:
    """v' of eq. (1) at state ``s`` (9,) under the held command and ``wind`` (3,) [m/s],
    written into ``out`` (9,). The parameters come unpacked: read from a NamedTuple in each
    of its 4 S + 1 calls, ``drag`` would be reference-counted every time (about 2% of a
    batched step)."""
    roll, pitch, yaw = s[6], s[7], s[8]
    r = rotation_matrix(roll, pitch, yaw)
    vx, vy, vz = s[3], s[4], s[5]
    # Air-relative velocity; v - 0.0 is v exactly, so no wind changes nothing.
    ax = vx - wind[0]
    ay = vy - wind[1]
    az = vz - wind[2]
    speed = math.sqrt(ax * ax + ay * ay + az * az)
    # R D R^T (v - w) |v - w|: body-frame drag rotated back to the world frame.
    bx = r[0, 0] * ax + r[1, 0] * ay + r[2, 0] * az
    by = r[0, 1] * ax + r[1, 1] * ay + r[2, 1] * az
    bz = r[0, 2] * ax + r[1, 2] * ay + r[2, 2] * az
    bx *= drag[0] * speed
    by *= drag[1] * speed
    bz *= drag[2] * speed
    out[0] = vx
    out[1] = vy
    out[2] = vz
    out[3] = thrust_per_mass * r[0, 2] - (r[0, 0] * bx + r[0, 1] * by + r[0, 2] * bz)
    out[4] = thrust_per_mass * r[1, 2] - (r[1, 0] * bx + r[1, 1] * by + r[1, 2] * bz)
    out[5] = thrust_per_mass * r[2, 2] - gravity - (r[2, 0] * bx + r[2, 1] * by + r[2, 2] * bz)
    out[6] = (roll_cmd - roll) / tau_att
    out[7] = (pitch_cmd - pitch) / tau_att
    out[8] = yaw_rate_cmd


@njit(cache=True)
def integrate(
    state: np.ndarray,
    commands: np.ndarray,
    wind: np.ndarray,
    parameters: DynamicsParameters,
    dt: float,
    acceleration: np.ndarray,
    rotor_acceleration: np.ndarray,
    path: np.ndarray,
) -> np.ndarray:
    """RK4 over ``commands.shape[0]`` substeps of ``dt`` [s]; row j of ``commands`` (S, 4)
    [T/m, roll, pitch, yaw rate] and of ``wind`` (S, 3) [m/s] act over substep j. The end
    state is returned, acceleration (3,) and rotor acceleration (3,) written, and ``path``
    (S + 1, 3) receives the position at the start and after each substep (for the
    geometry checks along it).

    Compiled, run by :func:`uav_nav_gym.simulation.advance`.
    """
    gravity = parameters.gravity
    drag = parameters.drag
    tau_att = parameters.attitude_time_constant
    substeps = commands.shape[0]
    s = state.copy()
    for i in range(3):
        path[0, i] = s[i]
    k1 = np.empty(9)
    k2 = np.empty(9)
    k3 = np.empty(9)
    k4 = np.empty(9)
    tmp = np.empty(9)
    rotor_acceleration[:] = 0.0
    for step in range(substeps):
        thrust_per_mass = commands[step, 0]
        roll_cmd = commands[step, 1]
        pitch_cmd = commands[step, 2]
        yaw_rate_cmd = commands[step, 3]
        w = wind[step]
        _derivative(
            s, thrust_per_mass, roll_cmd, pitch_cmd, yaw_rate_cmd, w, gravity, drag, tau_att, k1
        )
        for i in range(9):
            tmp[i] = s[i] + 0.5 * dt * k1[i]
        _derivative(
            tmp, thrust_per_mass, roll_cmd, pitch_cmd, yaw_rate_cmd, w, gravity, drag, tau_att, k2
        )
        for i in range(9):
            tmp[i] = s[i] + 0.5 * dt * k2[i]
        _derivative(
            tmp, thrust_per_mass, roll_cmd, pitch_cmd, yaw_rate_cmd, w, gravity, drag, tau_att, k3
        )
        for i in range(9):
            tmp[i] = s[i] + dt * k3[i]
        _derivative(
            tmp, thrust_per_mass, roll_cmd, pitch_cmd, yaw_rate_cmd, w, gravity, drag, tau_att, k4
        )
        for i in range(9):
            s[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        for i in range(3):
            path[step + 1, i] = s[i]
        r = rotation_matrix(s[6], s[7], s[8])
        rotor_acceleration[0] += thrust_per_mass * r[0, 2]
        rotor_acceleration[1] += thrust_per_mass * r[1, 2]
        rotor_acceleration[2] += thrust_per_mass * r[2, 2] - gravity
    for i in range(3):
        rotor_acceleration[i] /= substeps
    last = substeps - 1
    _derivative(
        s,
        commands[last, 0],
        commands[last, 1],
        commands[last, 2],
        commands[last, 3],
        wind[last],
        gravity,
        drag,
        tau_att,
        k1,
    )
    acceleration[0] = k1[3]
    acceleration[1] = k1[4]
    acceleration[2] = k1[5]
    return s


def step(
    state: np.ndarray,
    command: AttitudeCommand,
    vehicle: VehicleConfig,
    duration: float,
    substeps: int,
    wind: np.ndarray | None = None,
) -> StepResult:
    """Integrate eq. (1) over ``duration`` [s] in ``substeps`` RK4 steps, command held.

    Args:
        state: (9,) float64 state (not modified).
        command: thrust [N] (clipped to the vehicle's thrust limits), roll/pitch commands
            [rad], yaw-rate command [rad/s].
        vehicle: mass, gravity, drag, attitude time constant.
        duration: the control period [s].
        substeps: RK4 steps, duration / substeps <= 1 / physics_rate.
        wind: (3,) constant wind [m/s], world frame, or None for still air.
    """
    thrust = min(max(command.thrust, vehicle.min_thrust), vehicle.max_thrust)
    commands = np.empty((substeps, 4))
    commands[:] = (thrust / vehicle.mass, command.roll, command.pitch, command.yaw_rate)
    winds = np.zeros((substeps, 3))
    if wind is not None:
        winds[:] = np.asarray(wind, dtype=np.float64)
    acceleration = np.empty(3)
    rotor_acceleration = np.empty(3)
    new_state = integrate(
        np.asarray(state, dtype=np.float64),
        commands,
        winds,
        nominal_parameters(vehicle).dynamics(vehicle.gravity),
        duration / substeps,
        acceleration,
        rotor_acceleration,
        np.empty((substeps + 1, 3)),
    )
    return StepResult(new_state, acceleration, rotor_acceleration)


def wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi) [rad]."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def rotation_from_quaternion(quaternion: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix of a (4,) quaternion (w, x, y, z), normalised first."""
    # Python floats, not numpy scalars: the same IEEE operations in the same order (so the
    # same matrix, bit for bit) at a fifth of the cost; the pilots call this every step.
    w, x, y, z = (np.asarray(quaternion, dtype=np.float64) / np.linalg.norm(quaternion)).tolist()
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def yaw_from_quaternion(quaternion: np.ndarray) -> float:
    """Yaw (Euler ZYX) [rad] of a (4,) quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in quaternion)
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
