"""One control step of the 3D world (``UAVForest3D-v0``), compiled: the same dynamics as
:mod:`uav_nav_gym.simulation`, the collision geometry of :mod:`uav_nav_gym.geometry3d`.

The env's step calls :func:`step3d` once: :func:`advance3d` then :func:`observe3d` of the
new state in one compiled call (the 2D world's step calls
:func:`~uav_nav_gym.simulation.advance` and :func:`~uav_nav_gym.simulation.observe`), since
crossing numba's boundary with the scene, a :class:`~uav_nav_gym.geometry3d.Scene` of
eight arrays, costs some microseconds per call and nothing the env does between the two
needs the observation; its reset calls :func:`observe3d` alone. They take the vehicle, the
lidar's bounds and faults flat, for the reason ``uav_nav_gym.simulation``'s docstring
gives.

**Clearance along the path.** As in the 2D world the path flown in a step is the polyline
through the positions at the start of the period and after each RK4 substep; the clearance
(:func:`uav_nav_gym.geometry3d.clearance`: the exact distance from the vehicle's centre to
the nearest capsule, sphere or terrain surface, negative inside a shape or below the
terrain) is taken at every substep position and, between two, at points at most
``spacing`` apart. Shapes that cannot come nearest anywhere on the path are left out
before the samples are taken, without changing the result: clearance is 1-Lipschitz, so
on a path of length L it stays within L of its value at the start, and a shape whose
bounding sphere lies farther than that value plus 2 L from the start cannot be the
nearest surface at any sample.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numba import prange

from uav_nav_gym.dynamics import rotation_matrix
from uav_nav_gym.geometry3d import Scene, clearance, terrain_height
from uav_nav_gym.lidar3d import Beams, scan3d_into
from uav_nav_gym.simulation import (
    AdvanceResult,
    BatchGeometry,
    BatchVehicles,
    ObservationBounds,
    ObservationBuffers,
    empty_observation,
    integrate_period,
    own_state_into,
    store_advance,
)

__all__ = [
    "FAR",
    "BatchFaults3D",
    "BatchInputs3D",
    "advance3d",
    "observe3d",
    "path_clearance3d",
    "start_clearance",
    "step3d",
    "step3d_batch",
    "step3d_batch_serial",
]

FAR = 1.0e3
"""Clearances are reported up to this distance [m] (only a vehicle far off the terrain's
grid, outside the flight volume, is this far from every surface)."""


@numba.njit(cache=True)
def _capsule_distance(capsules: np.ndarray, k: int, px: float, py: float, pz: float) -> float:
    """Distance from (px, py, pz) to capsule row ``k``'s surface [m] (negative inside)."""
    ax, ay, az = capsules[k, 0], capsules[k, 1], capsules[k, 2]
    bx, by, bz = capsules[k, 3] - ax, capsules[k, 4] - ay, capsules[k, 5] - az
    qx, qy, qz = px - ax, py - ay, pz - az
    ll = bx * bx + by * by + bz * bz
    t = 0.0 if ll <= 0.0 else min(max((qx * bx + qy * by + qz * bz) / ll, 0.0), 1.0)
    dx, dy, dz = qx - t * bx, qy - t * by, qz - t * bz
    return math.sqrt(dx * dx + dy * dy + dz * dz) - capsules[k, 6]


@numba.njit(cache=True)
def _near_scene(scene: Scene, point: np.ndarray, reach: float) -> Scene:
    """The scene with only the shapes whose bounding sphere comes within ``reach`` [m] of
    ``point`` (3,), and all of its terrain."""
    bounds = scene.bounds
    n_caps = scene.capsules.shape[0]
    keep = np.empty(bounds.shape[0], dtype=np.bool_)
    caps = 0
    for k in range(bounds.shape[0]):
        gap = (
            math.sqrt(
                (bounds[k, 0] - point[0]) ** 2
                + (bounds[k, 1] - point[1]) ** 2
                + (bounds[k, 2] - point[2]) ** 2
            )
            - bounds[k, 3]
        )
        keep[k] = gap <= reach
        if keep[k] and k < n_caps:
            caps += 1
    total = 0
    for k in range(bounds.shape[0]):
        if keep[k]:
            total += 1
    capsules = np.empty((caps, 7))
    spheres = np.empty((total - caps, 4))
    near_bounds = np.empty((total, 4))
    c = 0
    s = 0
    for k in range(bounds.shape[0]):
        if not keep[k]:
            continue
        if k < n_caps:
            capsules[c] = scene.capsules[k]
            near_bounds[c] = bounds[k]
            c += 1
        else:
            spheres[s] = scene.spheres[k - n_caps]
            s += 1
    for m in range(s):
        near_bounds[caps + m] = spheres[m]
    return Scene(
        capsules,
        spheres,
        near_bounds,
        scene.heights,
        scene.cell_top,
        scene.terrain_span,
        scene.origin,
        scene.cell,
    )


@numba.njit(cache=True)
def _upper_clearance(scene: Scene, point: np.ndarray) -> float:
    """An upper bound of the clearance at ``point`` [m]: the height above the terrain
    under it (its distance to the terrain is at most that; the height itself when below)
    and the exact distance to every shape whose bounding sphere could beat it; ``FAR``
    when nothing is nearer."""
    best = FAR
    if scene.cell_top.shape[0] > 0:
        under = terrain_height(point[0], point[1], scene)
        if under > -math.inf:
            best = min(best, point[2] - under)
    bounds = scene.bounds
    n_caps = scene.capsules.shape[0]
    for k in range(bounds.shape[0]):
        gap = (
            math.sqrt(
                (bounds[k, 0] - point[0]) ** 2
                + (bounds[k, 1] - point[1]) ** 2
                + (bounds[k, 2] - point[2]) ** 2
            )
            - bounds[k, 3]
        )
        if gap >= best:
            continue
        if k < n_caps:
            d = _capsule_distance(scene.capsules, k, point[0], point[1], point[2])
        else:
            d = gap  # a sphere is its own bounding sphere
        best = min(best, d)
    return best


@numba.njit(cache=True)
def path_clearance3d(scene: Scene, path: np.ndarray, spacing: float) -> tuple[float, float]:
    """The clearance [m] at the path's end and the least one along the polyline through
    ``path`` (K, 3) [m], sampled at every vertex and, between two, at points at most
    ``spacing`` [m] apart (the module docstring says which shapes are left out, and why
    that changes nothing); each value is :func:`uav_nav_gym.geometry3d.clearance`, exact
    up to :data:`FAR`."""
    length = 0.0
    for k in range(path.shape[0] - 1):
        length += math.sqrt(
            (path[k + 1, 0] - path[k, 0]) ** 2
            + (path[k + 1, 1] - path[k, 1]) ** 2
            + (path[k + 1, 2] - path[k, 2]) ** 2
        )
    start = path[0]
    upper = _upper_clearance(scene, start)
    # Anywhere on the path the clearance is at most upper + length (1-Lipschitz); the
    # margins cover rounding.
    reach = min(upper + length + 1e-9, FAR)
    near = _near_scene(scene, start, upper + 2.0 * length + 1e-9)
    best = clearance(start, reach, near)
    end = best
    point = np.empty(3)
    for k in range(path.shape[0] - 1):
        segment = math.sqrt(
            (path[k + 1, 0] - path[k, 0]) ** 2
            + (path[k + 1, 1] - path[k, 1]) ** 2
            + (path[k + 1, 2] - path[k, 2]) ** 2
        )
        samples = max(1, math.ceil(segment / spacing))
        for j in range(1, samples + 1):
            fraction = j / samples
            for i in range(3):
                point[i] = path[k, i] + (path[k + 1, i] - path[k, i]) * fraction
            end = clearance(point, reach, near)
            if end < best:
                best = end
    return end, best


@numba.njit(cache=True)
def advance3d(
    state: np.ndarray,
    commands: np.ndarray,
    wind: np.ndarray,
    gravity: float,
    drag: np.ndarray,
    attitude_time_constant: float,
    dt: float,
    scene: Scene,
    spacing: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float, np.ndarray, np.ndarray]:
    """:func:`uav_nav_gym.simulation.advance` in the 3D world: the same RK4 integration
    (:func:`uav_nav_gym.dynamics.integrate`), then the clearance along the path flown
    against ``scene`` (:func:`path_clearance3d`) and its lowest and highest coordinates.

    Args:
        state, commands, wind, gravity, drag, attitude_time_constant, dt: as
            :func:`~uav_nav_gym.simulation.advance`.
        scene: the 3D forest's shapes and terrain; spacing: the clearance samples'
            spacing [m].

    Returns:
        The fields of :class:`~uav_nav_gym.simulation.AdvanceResult` in order, as a plain
        tuple; its clearances are to the nearest surface of ``scene`` (terrain included).
    """
    current, acceleration, rotor_acceleration, path, low, high = integrate_period(
        state, commands, wind, gravity, drag, attitude_time_constant, dt
    )
    end, swept = path_clearance3d(scene, path, spacing)
    return current, acceleration, rotor_acceleration, end, swept, low, high


@numba.njit(cache=True)
def start_clearance(scene: Scene, point: np.ndarray) -> float:
    """The clearance at ``point`` (3,) [m], as :func:`path_clearance3d` measures it."""
    upper = _upper_clearance(scene, point)
    return clearance(point, min(upper + 1e-9, FAR), _near_scene(scene, point, upper + 1e-9))


@numba.njit(cache=True)
def observe3d(
    state: np.ndarray,
    scene: Scene,
    beams: Beams,
    position_low: np.ndarray,
    position_high: np.ndarray,
    velocity_bound: float,
    faults: tuple,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The observation arrays of ``state`` (9,) in the 3D world, in one compiled call.

    Args:
        beams: the lidar (:class:`~uav_nav_gym.lidar3d.Beams`); position_low,
            position_high, velocity_bound: the fields of
            :class:`~uav_nav_gym.simulation.ObservationBounds`; faults: the episode's lidar
            faults as :func:`~uav_nav_gym.lidar3d.scan3d_into` takes them (without faults:
            ``(max_range, all False, empty, 0, 0)``).

    Returns:
        The fields of :class:`~uav_nav_gym.simulation.ObservationBuffers`, in order.
    """
    bounds = ObservationBounds(position_low, position_high, velocity_bound)
    out = empty_observation(beams.body_directions.shape[0])
    scan3d_into(
        state[0:3],
        rotation_matrix(state[6], state[7], state[8]),
        scene,
        beams,
        faults,
        out.ranges,
        out.points,
        out.hits,
    )
    own_state_into(state, bounds, out)
    return out.points, out.hits, out.ranges, out.position, out.velocity, out.quaternion


@numba.njit(cache=True)
def step3d(
    state: np.ndarray,
    commands: np.ndarray,
    wind: np.ndarray,
    vehicle: tuple,
    scene: Scene,
    spacing: float,
    lidar: tuple,
) -> tuple:
    """:func:`advance3d` and then :func:`observe3d` of the state it reached, in one
    compiled call (the module docstring says why).

    Args:
        state, commands, wind, scene, spacing: as :func:`advance3d`.
        vehicle: the plain tuple ``(gravity, drag, attitude_time_constant, dt)`` of
            :func:`advance3d`'s arguments of those names.
        lidar: the plain tuple ``(beams, position_low, position_high, velocity_bound,
            faults)`` of :func:`observe3d`'s arguments after the scene. Plain tuples, not
            NamedTuples: numba's dispatcher types a NamedTuple argument slower on every
            call (``uav_nav_gym.simulation``'s docstring).

    Returns:
        The 7 fields :func:`advance3d` returns, then the 6 :func:`observe3d` returns: a
        plain tuple of 13.
    """
    gravity, drag, attitude_time_constant, dt = vehicle
    beams, position_low, position_high, velocity_bound, faults = lidar
    current, acceleration, rotor_acceleration, end, swept, low, high = advance3d(
        state, commands, wind, gravity, drag, attitude_time_constant, dt, scene, spacing
    )
    points, hits, ranges, position, velocity, quaternion = observe3d(
        current, scene, beams, position_low, position_high, velocity_bound, faults
    )
    return (
        current,
        acceleration,
        rotor_acceleration,
        end,
        swept,
        low,
        high,
        points,
        hits,
        ranges,
        position,
        velocity,
        quaternion,
    )


class BatchInputs3D(NamedTuple):
    """The rows of one batched 3D step, row b for vehicle b.

    Attributes:
        states: (B, 9) states, overwritten with the new states.
        commands: (B, S, 4), wind: (B, S, 3): as
            :class:`uav_nav_gym.simulation.BatchInputs`.
        scenes: a ``numba.typed.List`` of B :class:`~uav_nav_gym.geometry3d.Scene`, each
            row's forest (a list, not padded arrays: rows differ in shape counts and
            terrain grids, and the scene arrays are passed as the single env has them).
    """

    states: np.ndarray
    commands: np.ndarray
    wind: np.ndarray
    scenes: object


class BatchFaults3D(NamedTuple):
    """Each row's lidar faults for this step, the fields of :func:`observe3d`'s ``faults``
    with a leading batch axis (a row without faults: ``max_range``, no dead beam, no
    clutter).

    Attributes:
        sensed_range: (B,) float64 [m].
        dead: (B, N) bool.
        clutter: (B, K) float64 the spurious returns' uniforms, row b's first
            ``clutter_counts[b]`` (zero-padded after).
        clutter_counts: (B,) int64.
        clutter_low, clutter_high: (B,) float64 the spurious returns' range [m].
    """

    sensed_range: np.ndarray
    dead: np.ndarray
    clutter: np.ndarray
    clutter_counts: np.ndarray
    clutter_low: np.ndarray
    clutter_high: np.ndarray


@numba.njit(cache=True, parallel=True)
def step3d_batch(
    inputs: BatchInputs3D,
    vehicles: BatchVehicles,
    dt: float,
    spacing: float,
    beams: Beams,
    bounds: ObservationBounds,
    faults: BatchFaults3D,
    geometry: BatchGeometry,
    observations: ObservationBuffers,
) -> None:
    """:func:`step3d` for ``B`` independent vehicles in the 3D world, in one call.

    Each row runs :func:`step3d` itself, so a batch row equals what one env computes,
    bit for bit (``tests/test_vec_env.py``); rows run in parallel over numba's threads
    and share no output, so the result does not depend on the thread count.

    Args:
        inputs: the rows' states (overwritten with the new states), commands, wind and
            scenes; vehicles: each row's true vehicle; dt: the substep [s]; spacing: as
            :func:`advance3d`.
        beams, bounds: the lidar and the observation's bounds, shared; faults: each row's
            lidar faults for this step.
        geometry, observations: preallocated outputs with a leading batch axis, row b for
            vehicle b (``observations.ranges`` the faulty, pre-noise ranges).
    """
    # Arrays bound to locals before the parallel loop, as advance_batch does (numba's
    # parfor lowering loses writes through a tuple's field inside prange); the outputs
    # are written by functions of their own (store_advance, _store_observation).
    states, commands, wind, scenes = inputs.states, inputs.commands, inputs.wind, inputs.scenes
    gravity, drag, tau = vehicles.gravity, vehicles.drag, vehicles.attitude_time_constant
    position_low, position_high = bounds.position_low, bounds.position_high
    velocity_bound = bounds.velocity_bound
    sensed, dead, clutter = faults.sensed_range, faults.dead, faults.clutter
    clutter_counts = faults.clutter_counts
    clutter_low, clutter_high = faults.clutter_low, faults.clutter_high
    for b in prange(states.shape[0]):
        _step3d_row(
            b,
            (states, commands, wind, scenes),
            (gravity, drag, tau),
            dt,
            spacing,
            beams,
            (position_low, position_high, velocity_bound),
            (sensed, dead, clutter, clutter_counts, clutter_low, clutter_high),
            geometry,
            observations,
        )


@numba.njit(cache=True)
def step3d_batch_serial(
    inputs: BatchInputs3D,
    vehicles: BatchVehicles,
    dt: float,
    spacing: float,
    beams: Beams,
    bounds: ObservationBounds,
    faults: BatchFaults3D,
    geometry: BatchGeometry,
    observations: ObservationBuffers,
) -> None:
    """:func:`step3d_batch` on the calling thread alone, row after row (the same rows;
    :func:`uav_nav_gym.simulation.advance_batch_serial` says why a twin)."""
    rows = (inputs.states, inputs.commands, inputs.wind, inputs.scenes)
    physics = (vehicles.gravity, vehicles.drag, vehicles.attitude_time_constant)
    shared = (bounds.position_low, bounds.position_high, bounds.velocity_bound)
    f = faults
    drawn = (f.sensed_range, f.dead, f.clutter, f.clutter_counts, f.clutter_low, f.clutter_high)
    out = observations
    for b in range(inputs.states.shape[0]):
        _step3d_row(b, rows, physics, dt, spacing, beams, shared, drawn, geometry, out)


@numba.njit(cache=True)
def _step3d_row(
    b: int,
    inputs: tuple,
    vehicles: tuple,
    dt: float,
    spacing: float,
    beams: Beams,
    bounds: tuple,
    faults: tuple,
    geometry: BatchGeometry,
    observations: ObservationBuffers,
) -> None:
    """Row ``b`` of :func:`step3d_batch` (the same for its parallel and serial loops), the
    batch's arrays in plain tuples: ``inputs`` (states, commands, wind, scenes),
    ``vehicles`` (gravity, drag, tau), ``bounds`` (position low, high, velocity bound),
    ``faults`` (sensed, dead, clutter, clutter counts, clutter low, high)."""
    states, commands, wind, scenes = inputs
    gravity, drag, tau = vehicles
    position_low, position_high, velocity_bound = bounds
    sensed, dead, clutter, clutter_counts, clutter_low, clutter_high = faults
    row_faults = (
        sensed[b],
        dead[b],
        clutter[b, : clutter_counts[b]],
        clutter_low[b],
        clutter_high[b],
    )
    stepped = step3d(
        states[b],
        commands[b],
        wind[b],
        (gravity, drag[b], tau[b], dt),
        scenes[np.int64(b)],  # prange counts unsigned; the list takes int64
        spacing,
        (beams, position_low, position_high, velocity_bound, row_faults),
    )
    step = AdvanceResult(
        stepped[0], stepped[1], stepped[2], stepped[3], stepped[4], stepped[5], stepped[6]
    )
    store_advance(b, step, states, geometry)
    _store_observation(
        b,
        ObservationBuffers(
            stepped[7], stepped[8], stepped[9], stepped[10], stepped[11], stepped[12]
        ),
        observations,
    )


@numba.njit(cache=True)
def _store_observation(b: int, row: ObservationBuffers, out: ObservationBuffers) -> None:
    """Copy one vehicle's observation arrays ``row`` into row ``b`` of the batch's ``out``
    (not inlined, for the reason :func:`uav_nav_gym.simulation.store_advance` gives)."""
    out.points[b] = row.points
    out.hits[b] = row.hits
    out.ranges[b] = row.ranges
    out.position[b] = row.position
    out.velocity[b] = row.velocity
    out.quaternion[b] = row.quaternion
