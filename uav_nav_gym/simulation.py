"""One control step of the true world, compiled: dynamics plus collision geometry.

The env calls :func:`advance` once per step, so the per-step Python overhead stays small
(the env's throughput target is 10,000 steps/s with the 1,440-ray lidar). Everything here
is a pure function of its arguments; :mod:`uav_nav_gym.dynamics` and
:mod:`uav_nav_gym.world` hold the model and the geometry it combines.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from uav_nav_gym.dynamics import _integrate, quaternion_from_euler, rotation_matrix
from uav_nav_gym.sensors import _faulty_scan_kernel, _scan_kernel
from uav_nav_gym.world import _clearance_kernel, _trunk_distance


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
        d = _clearance_kernel(trees, point)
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
        first[i] = _trunk_distance(trees[i], path[0, 0], path[0, 1], path[0, 2])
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
                d = _trunk_distance(trees[candidates[c]], px, py, pz)
                if d < best:
                    best = d
    return best


@njit(cache=True)
def advance(
    state: np.ndarray,
    commands: np.ndarray,
    wind: np.ndarray,
    gravity: float,
    drag: np.ndarray,
    tau_att: float,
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
        gravity, drag (3,), tau_att: the true vehicle; dt: the substep [s].

    Returns:
        (new state (9,), acceleration (3,) [m/s^2], rotor acceleration (3,) [m/s^2] (the
        mean over the substeps), clearance at the end [m], least clearance along the path
        [m], lowest (3,) and highest (3,) world coordinates along the path [m]).
    """
    acceleration = np.empty(3)
    rotor_acceleration = np.empty(3)
    substeps = commands.shape[0]
    path = np.empty((substeps + 1, 3))
    current = _integrate(
        state,
        commands,
        wind,
        gravity,
        drag,
        tau_att,
        dt,
        acceleration,
        rotor_acceleration,
        path,
    )
    low = path[0].copy()
    high = path[0].copy()
    for k in range(1, substeps + 1):
        for i in range(3):
            low[i] = min(low[i], path[k, i])
            high[i] = max(high[i], path[k, i])
    end_clearance = _clearance_kernel(trees, current[0:3])
    along = path_clearance(trees, path, spacing)
    return current, acceleration, rotor_acceleration, end_clearance, along, low, high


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

    Returns:
        (points (N, 3) float32 body frame [m], hits (N,) float32, ranges (N,) float64 [m]
        (for sensor noise), position (3,) float32
        clipped to [position_low, position_high] [m], velocity (3,) float32 clipped to
        +-velocity_bound [m/s], quaternion (4,) float64 (w, x, y, z) world from body).
    """
    n_rays = body_directions.shape[0]
    points = np.empty((n_rays, 3), dtype=np.float32)
    hits = np.empty(n_rays, dtype=np.float32)
    ranges = np.empty(n_rays)
    position = np.empty(3, dtype=np.float32)
    velocity = np.empty(3, dtype=np.float32)
    quaternion = np.empty(4)
    _observe_into(
        state,
        trees,
        body_directions,
        max_range,
        position_low,
        position_high,
        velocity_bound,
        points,
        hits,
        ranges,
        position,
        velocity,
        quaternion,
    )
    return points, hits, ranges, position, velocity, quaternion


@njit(cache=True)
def observe_faulty(
    state: np.ndarray,
    trees: np.ndarray,
    body_directions: np.ndarray,
    max_range: float,
    sensed_range: float,
    dead: np.ndarray,
    clutter_uniforms: np.ndarray,
    clutter_low: float,
    clutter_high: float,
    position_low: np.ndarray,
    position_high: np.ndarray,
    velocity_bound: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`observe` with an episode's lidar faults (:class:`uav_nav_gym.sensors.
    LidarFaults`), in one compiled call: the scan is cast at ``sensed_range`` only.

    Args:
        max_range: the nominal range [m] (where a lost return is placed).
        sensed_range, dead (N,) bool, clutter_uniforms (2 k,), clutter_low/high [m]: the
            faults, as ``LidarFaults`` holds and draws them.

    Returns:
        As :func:`observe`; ``ranges`` are the faulty (pre-noise) ranges.
    """
    n_rays = body_directions.shape[0]
    points = np.empty((n_rays, 3), dtype=np.float32)
    hits = np.empty(n_rays, dtype=np.float32)
    ranges = np.empty(n_rays)
    position = np.empty(3, dtype=np.float32)
    velocity = np.empty(3, dtype=np.float32)
    quaternion = np.empty(4)
    roll, pitch, yaw = state[6], state[7], state[8]
    _faulty_scan_kernel(
        state[0:3],
        rotation_matrix(roll, pitch, yaw),
        trees,
        body_directions,
        max_range,
        sensed_range,
        dead,
        clutter_uniforms,
        clutter_low,
        clutter_high,
        ranges,
        points,
        hits,
    )
    _own_state_into(
        state, position_low, position_high, velocity_bound, position, velocity, quaternion
    )
    return points, hits, ranges, position, velocity, quaternion


@njit(cache=True)
def _observe_into(
    state: np.ndarray,
    trees: np.ndarray,
    body_directions: np.ndarray,
    max_range: float,
    position_low: np.ndarray,
    position_high: np.ndarray,
    velocity_bound: float,
    points: np.ndarray,
    hits: np.ndarray,
    ranges: np.ndarray,
    position: np.ndarray,
    velocity: np.ndarray,
    quaternion: np.ndarray,
) -> None:
    """:func:`observe`, written into caller-owned arrays (an env's own or a batch's rows)."""
    roll, pitch, yaw = state[6], state[7], state[8]
    _scan_kernel(
        state[0:3],
        rotation_matrix(roll, pitch, yaw),
        trees,
        body_directions,
        max_range,
        ranges,
        points,
        hits,
    )
    _own_state_into(
        state, position_low, position_high, velocity_bound, position, velocity, quaternion
    )


@njit(cache=True)
def _own_state_into(
    state: np.ndarray,
    position_low: np.ndarray,
    position_high: np.ndarray,
    velocity_bound: float,
    position: np.ndarray,
    velocity: np.ndarray,
    quaternion: np.ndarray,
) -> None:
    """The vehicle's own observed state (clipped position, velocity, quaternion)."""
    for i in range(3):
        position[i] = min(max(state[i], position_low[i]), position_high[i])
        velocity[i] = min(max(state[3 + i], -velocity_bound), velocity_bound)
    q = quaternion_from_euler(state[6], state[7], state[8])
    for i in range(4):
        quaternion[i] = q[i]


@njit(cache=True, parallel=True)
def advance_batch(
    states: np.ndarray,
    commands: np.ndarray,
    wind: np.ndarray,
    gravity: float,
    drag: np.ndarray,
    tau_att: np.ndarray,
    dt: float,
    trees: np.ndarray,
    tree_counts: np.ndarray,
    spacing: float,
    body_directions: np.ndarray,
    max_range: float,
    position_low: np.ndarray,
    position_high: np.ndarray,
    velocity_bound: float,
    acceleration: np.ndarray,
    rotor_acceleration: np.ndarray,
    end_clearance: np.ndarray,
    swept: np.ndarray,
    path_low: np.ndarray,
    path_high: np.ndarray,
    points: np.ndarray,
    hits: np.ndarray,
    ranges: np.ndarray,
    position: np.ndarray,
    velocity: np.ndarray,
    quaternion: np.ndarray,
) -> None:
    """:func:`advance` then :func:`observe` for ``B`` independent vehicles, in one call.

    Each row runs the single-vehicle functions themselves, so a batch row equals what one
    env computes, bit for bit (``tests/test_vec_env.py``). One call for the whole batch
    removes the per-env Python work of ``env.step``, which was two thirds of a training
    step. The rows run in parallel over numba's threads (``numba.set_num_threads``;
    :class:`~uav_nav_gym.vec_env.BatchedVecEnv` sets its ``threads``, 1 by default, for
    the call). Rows share no output, so the result does not depend on the thread count.

    Args:
        states: (B, 9) states, overwritten with the new states.
        commands: (B, S, 4) per substep [thrust / mass (m/s^2), roll (rad), pitch (rad),
            yaw rate (rad/s)], as :func:`advance`.
        wind: (B, S, 3) wind per substep [m/s], world frame.
        drag: (B, 3) and tau_att: (B,), each row's true vehicle (model mismatch).
        trees: (B, T, 4) each row's trunks, zero-padded after its ``tree_counts[b]`` first.
        acceleration, ..., quaternion: preallocated outputs, row b for vehicle b:
            acceleration (B, 3) and rotor acceleration (B, 3) [m/s^2], end and swept
            clearance (B,) [m], lowest and highest coordinates along the path (B, 3) [m]
            (as :func:`advance`), then as :func:`observe`: points
            (B, N, 3) float32, hits (B, N) float32, ranges (B, N), position (B, 3) float32,
            velocity (B, 3) float32, quaternion (B, 4).
    """
    for b in prange(states.shape[0]):
        forest = trees[b, : tree_counts[b]]
        state, acc, rotor, end_clearance[b], swept[b], low, high = advance(
            states[b], commands[b], wind[b], gravity, drag[b], tau_att[b], dt, forest, spacing
        )
        for i in range(3):
            acceleration[b, i] = acc[i]
            rotor_acceleration[b, i] = rotor[i]
            path_low[b, i] = low[i]
            path_high[b, i] = high[i]
        for i in range(state.shape[0]):
            states[b, i] = state[i]
        _observe_into(
            state,
            forest,
            body_directions,
            max_range,
            position_low,
            position_high,
            velocity_bound,
            points[b],
            hits[b],
            ranges[b],
            position[b],
            velocity[b],
            quaternion[b],
        )
