"""One control step of the true world, compiled: dynamics plus collision geometry.

The env calls :func:`advance` once per step, so the per-step Python overhead stays small
(the env's throughput target is 10,000 steps/s with the 1,440-ray lidar). Everything here
is a pure function of its arguments; :mod:`uav_nav_gym.dynamics` and
:mod:`uav_nav_gym.world` hold the model and the geometry it combines.

**Argument groups.** The kernels take what belongs together as one NamedTuple, so no
call passes a row of same-shaped arrays by position: the true vehicle
(:class:`~uav_nav_gym.dynamics.DynamicsParameters`), the beams
(:class:`~uav_nav_gym.sensors.LidarGeometry`), an episode's lidar faults
(:class:`~uav_nav_gym.sensors.FaultParameters`), the observation's clipping bounds
(:class:`ObservationBounds`), the buffers an observation is written into
(:class:`ObservationBuffers`) and, for :func:`advance_batch`, the rows
(:class:`BatchInputs`, :class:`BatchVehicles`, :class:`BatchGeometry`); what
:func:`advance` measured is an :class:`AdvanceResult`.

Inside compiled code a NamedTuple is free, except that reading an array out of one
counts a reference: a kernel called many times per step (``dynamics._derivative``)
takes the fields unpacked. Across the boundary with Python it costs more: numba's
dispatcher types a NamedTuple argument about 0.7 us slower than a plain tuple (it
fingerprints the class on every call, however long-lived the value), and boxing a
returned one costs about 0.9 us more (it unpickles the class and calls it). With
NamedTuples both ways the single env's step was about 8 us (a tenth) slower, and still
3-5% with plain tuples built once (a tuple argument is typed slower than flat ones). So
the three kernels the env calls once per step take the vehicle, the lidar and the bounds
flat, as the fields of their groups in order, and name them on entry: :func:`advance`
(9 parameters) returns a plain tuple that the env names with ``AdvanceResult._make``,
:func:`observe` (7) and :func:`observe_faulty` (9, its faults a plain tuple of
:class:`~uav_nav_gym.sensors.FaultParameters`). The other kernels take the NamedTuples;
:func:`advance_batch` runs once per step for the whole batch and takes them from Python
(about 5 us per call, under 0.2% of a 64-env step).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from uav_nav_gym.dynamics import (
    DynamicsParameters,
    integrate,
    quaternion_from_euler,
    rotation_matrix,
)
from uav_nav_gym.sensors import FaultParameters, LidarGeometry, faulty_scan_into, scan_into
from uav_nav_gym.world import clearance_kernel, trunk_distance


class ObservationBounds(NamedTuple):
    """Where the observed own state is clipped, so it stays inside the observation space.

    Attributes:
        position_low, position_high: (3,) float64 bounds of the observed position [m],
            world frame.
        velocity_bound: the observed velocity is clipped to +-this, per axis [m/s].
    """

    position_low: np.ndarray
    position_high: np.ndarray
    velocity_bound: float


class AdvanceResult(NamedTuple):
    """What :func:`advance` measured over one control period (SI units, world frame).

    Attributes:
        state: (9,) state at the end of the period.
        acceleration: (3,) acceleration at the end [m/s^2].
        rotor_acceleration: (3,) mean over the substeps of (T/m) z_B - g z_W [m/s^2].
        end_clearance: trunk clearance at the end [m].
        swept_clearance: least trunk clearance along the path flown [m].
        path_low, path_high: (3,) lowest and highest coordinates along the path [m].
    """

    state: np.ndarray
    acceleration: np.ndarray
    rotor_acceleration: np.ndarray
    end_clearance: float
    swept_clearance: float
    path_low: np.ndarray
    path_high: np.ndarray


class ObservationBuffers(NamedTuple):
    """Arrays an observation is written into: one vehicle's, or with a leading batch axis
    B, a batch's (row b for vehicle b).

    Attributes:
        points: (N, 3) float32 lidar returns, body frame [m].
        hits: (N,) float32, 1.0 for a return.
        ranges: (N,) float64 noiseless ranges [m] (for sensor noise and faults).
        position: (3,) float32 [m], velocity: (3,) float32 [m/s], clipped to the bounds.
        quaternion: (4,) float64 (w, x, y, z) world from body.
    """

    points: np.ndarray
    hits: np.ndarray
    ranges: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    quaternion: np.ndarray


class BatchInputs(NamedTuple):
    """The rows of one batched step, row b for vehicle b.

    Attributes:
        states: (B, 9) states, overwritten with the new states.
        commands: (B, S, 4) per substep [thrust / mass (m/s^2), roll (rad), pitch (rad),
            yaw rate (rad/s)], as :func:`advance`.
        wind: (B, S, 3) wind per substep [m/s], world frame.
        trees: (B, T, 4) each row's trunks, zero-padded after its ``tree_counts[b]`` first.
        tree_counts: (B,) int64.
    """

    states: np.ndarray
    commands: np.ndarray
    wind: np.ndarray
    trees: np.ndarray
    tree_counts: np.ndarray


class BatchVehicles(NamedTuple):
    """Each row's true vehicle (model mismatch) as :class:`DynamicsParameters` per row.

    Attributes:
        gravity: g [m/s^2], shared.
        drag: (B, 3) float64 diagonal of D per row [1/m].
        attitude_time_constant: (B,) float64 [s].
    """

    gravity: float
    drag: np.ndarray
    attitude_time_constant: np.ndarray


class BatchGeometry(NamedTuple):
    """What :func:`advance` measured, per row: the fields of :class:`AdvanceResult` but
    the state, with a leading batch axis B: acceleration and rotor acceleration (B, 3)
    [m/s^2], end and swept clearance (B,) [m], path low and high (B, 3) [m]."""

    acceleration: np.ndarray
    rotor_acceleration: np.ndarray
    end_clearance: np.ndarray
    swept_clearance: np.ndarray
    path_low: np.ndarray
    path_high: np.ndarray


@njit(cache=True)
def swept_clearance(trees: np.ndarray, start: np.ndarray, end: np.ndarray, spacing: float) -> float:
    """Least trunk clearance [m] over points at most ``spacing`` apart on [start, end].

    Both ends included; a segment shorter than ``spacing`` is sampled at its ends only.
    """
    length = math.sqrt(
        (end[0] - start[0]) ** 2 + (end[1] - start[1]) ** 2 + (end[2] - start[2]) ** 2
    )
    samples = max(1, math.ceil(length / spacing))
    best = np.inf
    point = np.empty(3)
    for i in range(samples + 1):
        fraction = i / samples
        for j in range(3):
            point[j] = start[j] + (end[j] - start[j]) * fraction
        d = clearance_kernel(trees, point)
        if d < best:
            best = d
    return best


@njit(cache=True)
def path_clearance(trees: np.ndarray, path: np.ndarray, spacing: float) -> float:
    """Least trunk clearance [m] along the polyline through ``path`` (K, 3) [m].

    Sampled at every vertex and, between two, at points at most ``spacing`` apart (the
    samples :func:`swept_clearance` takes on each segment). Trunks that cannot come
    nearest anywhere on the path are skipped without changing the result: a trunk's
    signed distance is 1-Lipschitz, so on a path of length L it stays within L of its
    value at the first vertex.
    """
    length = 0.0
    for k in range(path.shape[0] - 1):
        length += math.sqrt(
            (path[k + 1, 0] - path[k, 0]) ** 2
            + (path[k + 1, 1] - path[k, 1]) ** 2
            + (path[k + 1, 2] - path[k, 2]) ** 2
        )
    first = np.empty(trees.shape[0])
    nearest = np.inf
    for i in range(trees.shape[0]):
        first[i] = trunk_distance(trees[i], path[0, 0], path[0, 1], path[0, 2])
        nearest = min(nearest, first[i])
    # Tree i is at least first[i] - L everywhere on the path and the nearest one at most
    # nearest + L; the margin covers rounding.
    reach = nearest + 2.0 * length + 1e-9
    candidates = np.empty(trees.shape[0], dtype=np.int64)
    count = 0
    for i in range(trees.shape[0]):
        if first[i] <= reach:
            candidates[count] = i
            count += 1
    best = nearest
    for k in range(path.shape[0] - 1):
        segment = math.sqrt(
            (path[k + 1, 0] - path[k, 0]) ** 2
            + (path[k + 1, 1] - path[k, 1]) ** 2
            + (path[k + 1, 2] - path[k, 2]) ** 2
        )
        samples = max(1, math.ceil(segment / spacing))
        for j in range(1, samples + 1):
            fraction = j / samples
            px = path[k, 0] + (path[k + 1, 0] - path[k, 0]) * fraction
            py = path[k, 1] + (path[k + 1, 1] - path[k, 1]) * fraction
            pz = path[k, 2] + (path[k + 1, 2] - path[k, 2]) * fraction
            for c in range(count):
                d = trunk_distance(trees[candidates[c]], px, py, pz)
                if d < best:
                    best = d
    return best


@njit(cache=True, inline="always")
def integrate_period(
    state: np.ndarray,
    commands: np.ndarray,
    wind: np.ndarray,
    gravity: float,
    drag: np.ndarray,
    attitude_time_constant: float,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One control period's RK4 integration and the box of the path flown in it, shared by
    the 2D and 3D worlds' :func:`advance` (arguments as there).

    Returns:
        ``(state, acceleration, rotor_acceleration, path, low, high)``: the (9,) state at
        the end, the (3,) accelerations of its last substep, the (S + 1, 3) positions at
        the start and after each substep [m], and their (3,) lowest and highest
        coordinates [m] (inline: the 2D step is timed in microseconds).
    """
    dynamics = DynamicsParameters(gravity, drag, attitude_time_constant)
    acceleration = np.empty(3)
    rotor_acceleration = np.empty(3)
    substeps = commands.shape[0]
    path = np.empty((substeps + 1, 3))
    current = integrate(state, commands, wind, dynamics, dt, acceleration, rotor_acceleration, path)
    low = path[0].copy()
    high = path[0].copy()
    for k in range(1, substeps + 1):
        for i in range(3):
            low[i] = min(low[i], path[k, i])
            high[i] = max(high[i], path[k, i])
    return current, acceleration, rotor_acceleration, path, low, high


@njit(cache=True)
def advance(
    state: np.ndarray,
    commands: np.ndarray,
    wind: np.ndarray,
    gravity: float,
    drag: np.ndarray,
    attitude_time_constant: float,
    dt: float,
    trees: np.ndarray,
    spacing: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float, np.ndarray, np.ndarray]:
    """Integrate one control period and measure the geometry of the path flown in it.

    The path is the polyline through the positions at the start of the period and after
    each RK4 substep. The trunk clearance is sampled on it at every substep position and,
    between two of them, at points at most ``spacing`` apart (:func:`path_clearance`), so
    a fast vehicle cannot tunnel through a thin trunk between two control steps; the
    lowest and highest coordinates are taken over the substep positions (the polyline's
    extremes), so a dip below the ground or a hop over the ceiling inside a period is
    seen even when the vehicle is back in the volume at its end.

    Args:
        state: (9,) state at the start of the period.
        commands: (S, 4) per substep [thrust / mass (m/s^2), roll (rad), pitch (rad),
            yaw rate (rad/s)]; S = substeps. All rows equal without an actuation delay.
        wind: (S, 3) wind per substep [m/s], world frame (zeros in still air).
        gravity, drag (3,), attitude_time_constant: the true vehicle, the fields of
            :class:`~uav_nav_gym.dynamics.DynamicsParameters` passed flat (the env calls
            this per step: the module docstring says why); dt: the substep [s].
        trees: (M, 4) trunks [m]; spacing: the clearance samples' spacing [m].

    Returns:
        The fields of :class:`AdvanceResult` in order, as a plain tuple (the module
        docstring says why): name them with ``AdvanceResult._make(...)`` from Python,
        ``AdvanceResult(*...)`` in compiled code.
    """
    current, acceleration, rotor_acceleration, path, low, high = integrate_period(
        state, commands, wind, gravity, drag, attitude_time_constant, dt
    )
    return (
        current,
        acceleration,
        rotor_acceleration,
        clearance_kernel(trees, current[0:3]),
        path_clearance(trees, path, spacing),
        low,
        high,
    )


@njit(cache=True)
def empty_observation(n_rays: int) -> ObservationBuffers:
    return ObservationBuffers(
        np.empty((n_rays, 3), dtype=np.float32),
        np.empty(n_rays, dtype=np.float32),
        np.empty(n_rays),
        np.empty(3, dtype=np.float32),
        np.empty(3, dtype=np.float32),
        np.empty(4),
    )


@njit(cache=True)
def observe(
    state: np.ndarray,
    trees: np.ndarray,
    body_directions: np.ndarray,
    max_range: float,
    position_low: np.ndarray,
    position_high: np.ndarray,
    velocity_bound: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The noiseless observation arrays of ``state`` (9,), in one compiled call.

    Args:
        body_directions (N, 3), max_range: the fields of
            :class:`~uav_nav_gym.sensors.LidarGeometry`; position_low (3,),
            position_high (3,), velocity_bound: those of :class:`ObservationBounds`;
            passed flat (the env calls this per step: the module docstring says why).

    Returns:
        The fields of :class:`ObservationBuffers`, in their order, as a plain tuple
        (numba boxes it faster than the NamedTuple).
    """
    lidar = LidarGeometry(body_directions, max_range)
    bounds = ObservationBounds(position_low, position_high, velocity_bound)
    out = empty_observation(lidar.body_directions.shape[0])
    observe_into(state, trees, lidar, bounds, out)
    return out.points, out.hits, out.ranges, out.position, out.velocity, out.quaternion


@njit(cache=True)
def observe_faulty(
    state: np.ndarray,
    trees: np.ndarray,
    body_directions: np.ndarray,
    max_range: float,
    position_low: np.ndarray,
    position_high: np.ndarray,
    velocity_bound: float,
    faults: FaultParameters,
    clutter_uniforms: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`observe` with an episode's lidar faults (:class:`uav_nav_gym.sensors.
    LidarFaults`), in one compiled call: the scan is cast at ``sensed_range`` only.

    Args:
        faults, clutter_uniforms (2 k,): the faults, as ``LidarFaults`` holds and draws
            them (``LidarFaults.parameters``, or a plain tuple of its fields, the per-step
            form; ``LidarFaults.clutter_draws``). The rest as :func:`observe`.

    Returns:
        As :func:`observe`; ``ranges`` are the faulty (pre-noise) ranges.
    """
    lidar = LidarGeometry(body_directions, max_range)
    bounds = ObservationBounds(position_low, position_high, velocity_bound)
    faults = FaultParameters(*faults)
    out = empty_observation(lidar.body_directions.shape[0])
    roll, pitch, yaw = state[6], state[7], state[8]
    faulty_scan_into(
        state[0:3],
        rotation_matrix(roll, pitch, yaw),
        trees,
        lidar,
        faults,
        clutter_uniforms,
        out.ranges,
        out.points,
        out.hits,
    )
    own_state_into(state, bounds, out)
    return out.points, out.hits, out.ranges, out.position, out.velocity, out.quaternion


@njit(cache=True)
def observe_into(
    state: np.ndarray,
    trees: np.ndarray,
    lidar: LidarGeometry,
    bounds: ObservationBounds,
    out: ObservationBuffers,
) -> None:
    """:func:`observe`, written into caller-owned arrays (an env's own or a batch's rows)."""
    roll, pitch, yaw = state[6], state[7], state[8]
    scan_into(
        state[0:3],
        rotation_matrix(roll, pitch, yaw),
        trees,
        lidar,
        out.ranges,
        out.points,
        out.hits,
    )
    own_state_into(state, bounds, out)


@njit(cache=True)
def own_state_into(state: np.ndarray, bounds: ObservationBounds, out: ObservationBuffers) -> None:
    """The vehicle's own observed state (clipped position, velocity, quaternion)."""
    position_low = bounds.position_low
    position_high = bounds.position_high
    velocity_bound = bounds.velocity_bound
    for i in range(3):
        out.position[i] = min(max(state[i], position_low[i]), position_high[i])
        out.velocity[i] = min(max(state[3 + i], -velocity_bound), velocity_bound)
    q = quaternion_from_euler(state[6], state[7], state[8])
    for i in range(4):
        out.quaternion[i] = q[i]


@njit(cache=True)
def store_advance(b: int, step: AdvanceResult, states: np.ndarray, geometry: BatchGeometry) -> None:
    """Write one row's :class:`AdvanceResult` into row ``b`` of a batch's ``states``
    (B, 9) and ``geometry``; shared by the 2D and 3D worlds' batched steps
    (:func:`advance_batch`, :func:`uav_nav_gym.simulation3d.step3d_batch`).

    Not inlined, on purpose: called inside a ``prange`` loop, it reads the NamedTuple's
    fields in a function of its own, which numba's parfor lowering does not rewrite (it
    loses writes made through a tuple's field inside the loop itself, numba 0.68)."""
    geometry.end_clearance[b] = step.end_clearance
    geometry.swept_clearance[b] = step.swept_clearance
    for i in range(3):
        geometry.acceleration[b, i] = step.acceleration[i]
        geometry.rotor_acceleration[b, i] = step.rotor_acceleration[i]
        geometry.path_low[b, i] = step.path_low[i]
        geometry.path_high[b, i] = step.path_high[i]
    for i in range(step.state.shape[0]):
        states[b, i] = step.state[i]


@njit(cache=True)
def _advance_row(
    b: int,
    inputs: tuple,
    vehicles: tuple,
    dt: float,
    spacing: float,
    lidar: LidarGeometry,
    bounds: ObservationBounds,
    geometry: BatchGeometry,
    outputs: tuple,
) -> None:
    """Row ``b`` of :func:`advance_batch` (the same for its parallel and serial loops).
    ``inputs`` = (states, commands, wind, trees, tree_counts), ``vehicles`` = (gravity,
    drag, tau), ``outputs`` = the :class:`ObservationBuffers` arrays: plain tuples of the
    arrays the loops bound to locals."""
    states, commands, wind, trees, tree_counts = inputs
    gravity, drag, tau = vehicles
    points, hits, ranges, position, velocity, quaternion = outputs
    forest = trees[b, : tree_counts[b]]
    step = AdvanceResult(
        *advance(states[b], commands[b], wind[b], gravity, drag[b], tau[b], dt, forest, spacing)
    )
    store_advance(b, step, states, geometry)
    row = ObservationBuffers(points[b], hits[b], ranges[b], position[b], velocity[b], quaternion[b])
    observe_into(step.state, forest, lidar, bounds, row)


@njit(cache=True, parallel=True)
def advance_batch(
    inputs: BatchInputs,
    vehicles: BatchVehicles,
    dt: float,
    spacing: float,
    lidar: LidarGeometry,
    bounds: ObservationBounds,
    geometry: BatchGeometry,
    observations: ObservationBuffers,
) -> None:
    """:func:`advance` then :func:`observe` for ``B`` independent vehicles, in one call.

    Each row runs the single-vehicle functions themselves, so a batch row equals what one
    env computes, bit for bit (``tests/test_vec_env.py``). One call for the whole batch
    removes the per-env Python work of ``env.step``, which was two thirds of a training
    step. The rows run in parallel over numba's threads (``numba.set_num_threads``;
    :class:`~uav_nav_gym.vec_env.BatchedVecEnv` sets its ``threads`` for the call, and
    with one thread calls :func:`advance_batch_serial` instead). Rows share no output, so
    the result does not depend on the thread count.

    Args:
        inputs: the rows' states (overwritten with the new states), commands, wind and
            trunks.
        vehicles: each row's true vehicle; dt: the substep [s]; spacing: as
            :func:`advance`; lidar, bounds: shared, as :func:`observe`.
        geometry, observations: preallocated outputs with a leading batch axis, row b
            for vehicle b.
    """
    # Every array is bound to a local before the parallel loop: numba's parfor lowering
    # loses writes made through a tuple's field inside prange (numba 0.68).
    states, commands, wind = inputs.states, inputs.commands, inputs.wind
    trees, tree_counts = inputs.trees, inputs.tree_counts
    gravity, drag, tau = vehicles.gravity, vehicles.drag, vehicles.attitude_time_constant
    points, hits, ranges = observations.points, observations.hits, observations.ranges
    position, velocity = observations.position, observations.velocity
    quaternion = observations.quaternion
    for b in prange(states.shape[0]):
        _advance_row(
            b,
            (states, commands, wind, trees, tree_counts),
            (gravity, drag, tau),
            dt,
            spacing,
            lidar,
            bounds,
            geometry,
            (points, hits, ranges, position, velocity, quaternion),
        )


@njit(cache=True)
def advance_batch_serial(
    inputs: BatchInputs,
    vehicles: BatchVehicles,
    dt: float,
    spacing: float,
    lidar: LidarGeometry,
    bounds: ObservationBounds,
    geometry: BatchGeometry,
    observations: ObservationBuffers,
) -> None:
    """:func:`advance_batch` on the calling thread alone, row after row (the same rows).

    Why a twin and not ``advance_batch`` on one thread: with numba's OpenMP layer,
    ``numba.set_num_threads`` sets the calling thread's OpenMP thread count, which
    torch's MKL reads too (the same libgomp), so restoring numba's count after a
    one-thread call left a training's policy forward passes on two spinning OpenMP
    threads: two one-thread trainings side by side ran at about a fifth of their speed.
    This twin never enters an OpenMP region."""
    o = observations
    outputs = (o.points, o.hits, o.ranges, o.position, o.velocity, o.quaternion)
    rows = (inputs.states, inputs.commands, inputs.wind, inputs.trees, inputs.tree_counts)
    physics = (vehicles.gravity, vehicles.drag, vehicles.attitude_time_constant)
    for b in range(inputs.states.shape[0]):
        _advance_row(b, rows, physics, dt, spacing, lidar, bounds, geometry, outputs)
