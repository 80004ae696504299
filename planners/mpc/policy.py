"""The MPC motion planner of Bui et al. 2024 (section III) as a :class:`~planners.base.Policy`.

Each control step, from the observation and the vehicle spec only:

1. **Mapping**: the lidar beams go to the world frame with the vehicle's own attitude
   and position and are integrated, once per scan, into a probabilistic voxel grid
   (:mod:`planners.mpc.voxel_map`: log-odds, returns raise a cell, every beam carves the
   cells it passed, so one spurious return never blocks a path) inflated by the vehicle
   radius plus a margin. Only occupied cells block the path search; unknown space is told
   from space seen free, for the safe speed (step 3). The grid spans the flight volume
   horizontally and vertically from ``ground_margin`` above the ground (returns below are
   the ground) to the higher of the start and goal altitudes + ``altitude_band`` (coarser
   than ``resolution`` only if the flight volume is too large for a dense grid): the lidar
   is body-fixed, so at speed, pitched forward, it meets the trunks ahead below the flight
   altitude. An occupied voxel blocks its whole column: the lidar
   (+-15 degrees) sees only a band of each trunk, and diving under or climbing over the
   part it has seen would plan through trunk it has not. Memory is bounded by those
   extents, however long the flight.
2. **Global reference**: planning at flight altitude on the occupied columns. The
   inflated map's occupied (X, Y) columns form a 2D obstacle map; Jump Point Search
   (:mod:`planners.mpc.jps`, a 3D implementation, run here on three identical layers of
   that 2D map, so in effect a 2D 8-connected search) goes from the vehicle's column to the
   goal's, and every waypoint's height is set to the goal's altitude. Unlike the paper's
   3D JPS, it never plans over or under an obstacle. Re-run every ``replan_every`` steps,
   whenever the current path crosses newly occupied columns, and whenever there is no path
   yet, and whenever the path ahead of the vehicle (sampled every half cell from its
   projection on the path) crosses a blocked column.
3. **Safe speed** (``safe_speed``, issue 24): the plan the vehicle commits to must be able
   to stop inside space it has seen. The *free distance* is the shortest of: along the
   path, to the first column that is blocked or never seen
   (:meth:`~planners.mpc.voxel_map.VoxelMap.columns_seen`); along the straight line of
   the horizontal velocity (the line a stop brakes along), to the first column never seen
   and to the first occupied column the vehicle's disk would touch. Never-seen space
   counts from the vehicle's front (its radius is subtracted). The speed is then
   ``min(v_ref, v_safe)``, with ``v_safe`` the largest speed from which
   :class:`~planners.stopping.StoppingModel` (one period of reaction plus the attitude lag,
   a ramp at the plan's jerk bound to the tilt limit's deceleration less the estimated
   disturbance, and the drag) stops within the free distance. Rule chosen: space *seen
   free* rather than "not yet contradicted within range", because the lidar is body-fixed
   and pitched at speed, so a direction it has not swept is not known to be empty.
   Assumptions: the world is static, an obstacle within range in a swept direction is hit
   by a beam (the beam gap, ``r dphi``, is narrower than the thinnest trunk), and the plan
   tracks its reference speed; the speed caps the reference and the speed term of the
   cost, which the SLSQP trades softly, so it is a guarantee on the reference, and the
   flown stop is what the tests check (``tests/test_safe_speed.py``).
4. **Local reference**: ``P`` points along the path at spacing ``v * tau`` (``v`` the
   speed of step 3).
5. **Optimisation** (:mod:`planners.mpc.problem`): eqs. (4)-(9) over the linear
   jerk-input model with drag, SLSQP with analytic gradients, warm-started from the
   previous plan shifted by one step; the collision term uses the observed (raw, not
   inflated) voxels near the vehicle.
6. **Control** (:mod:`planners.control`): the plan's first interval (mean acceleration of
   the model, ``a - D v + d``) becomes a thrust/attitude command; yaw is held.

With ``probabilistic_map=False`` (the default with ``settings="paper"``) every return is
inserted as an obstacle for good, as in the paper's grid, and there is no safe speed.
A beam without a return carves free space unless it lies in the dead sector the
:class:`~planners.blind_sector.BlindSectorMonitor` has found (before its verdict every
beam is trusted: in open space most beams never return). With ``blind_sector_yaw`` (the
default with ``settings="tuned"``) the held yaw turns a dead lidar sector, found by
:class:`~planners.blind_sector.BlindSectorMonitor`, away from the goal's direction when it
faces forward.

With ``planning="3d"`` (:mod:`planners.mpc.planning3d`, for ``UAVForest3D-v0``) the map
spans the whole flight band, JPS runs on the inflated 3D voxels and keeps each waypoint's
altitude, the path check and the safe speed read voxel states along 3D samples, and the
collision cost measures 3D distances; the column mode above is the default.

With ``estimate_disturbance`` (default with ``settings="tuned"``), the external
acceleration ``d`` estimated by :class:`~planners.disturbance.DisturbanceObserver` enters
the prediction as a constant over the horizon (offset-free MPC: ``v' = a - D v + d``, so
the plan's rotor acceleration ``a`` settles at ``-d`` in a steady wind) and the controller
asks the rotors for the plan's acceleration minus ``d``.

Failures (no path, solver failure, non-finite numbers) fall back safely (previous plan
shifted, or braking, or hovering toward the goal) and are recorded in ``diagnostics``;
nothing raises into the episode loop. SciPy's SLSQP calls LAPACK, whose OpenBLAS threads
cost 40x on these tiny problems when both cores are busy; each decision runs with BLAS
limited to one thread (:mod:`planners.blas_threads`).
"""

from __future__ import annotations

import functools
import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any, Literal

import numpy as np
from scipy.ndimage import distance_transform_edt

from planners.base import Observation, target_speed_of
from planners.blas_threads import one_blas_thread
from planners.blind_sector import BlindSectorMonitor, yaw_to_see_ahead
from planners.control import AttitudeThrustController
from planners.disturbance import DisturbanceObserver
from planners.mpc.jps import jps_search, line_is_free
from planners.mpc.lookahead import (
    arc_length_of_projection,
    blocked_between_free,
    first_unsafe,
    sample_polyline,
    sample_ray,
)
from planners.mpc.planning3d import (
    PLANNING_MODES,
    clear_along_velocity,
    floor_and_ceiling_blocked,
    nearest_free_cell,
    obstacle_ahead,
    sample_polyline3d,
    sample_ray3d,
)
from planners.mpc.problem import ACCELERATION, MpcParameters, MpcSolution, MpcSolver
from planners.mpc.voxel_map import OccupancyParameters, VoxelMap
from planners.stopping import StoppingModel
from planners.vectors import norm
from uav_nav_gym.actions import command_to_action
from uav_nav_gym.dynamics import rotation_from_quaternion, yaw_from_quaternion
from uav_nav_gym.spec import VehicleSpec

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class MpcPlannerParameters:
    """The planner around the optimisation (the optimisation's own are MpcParameters).

    Attributes:
        resolution: voxel edge [m].
        inflation_margin: the JPS grid is inflated by vehicle radius + this [m].
        altitude_band: the map spans the start-to-goal altitudes +- this [m] (see the
            module docstring).
        replan_every: JPS is re-run at least every this many steps.
        obstacle_radius: observed voxels within this distance of the vehicle enter the
            collision cost [m] (the horizon covers at most v_max * P * tau = 4 m).
        ground_margin: the grid starts this far above the flight volume's floor (the
            ground); returns below it are the ground and left out [m].
        stop_margin: the safe speed's stop keeps this much clearance beyond the vehicle's
            radius from an occupied column along the line of travel [m].
        steering_reserve: the share of the tilt limit's horizontal acceleration the safe
            speed keeps free of the drag at cruise, for steering: it cruises at most at
            ``sqrt((1 - reserve) g tan(max_tilt) / k)`` (3.3 m/s for this vehicle with
            0.2; without a reserve, at 3.7 m/s, it flies at the tilt limit and cannot turn
            without slowing first), while an occupied column lies within lidar range
            ahead. Must be < 1.
        disturbance_jerk_gain: under an estimated external acceleration ``d`` the jerk
            bound is raised to at least this times ``|d|`` [1/s] (:meth:`MpcPolicy.
            _solver_for`; 0 turns it off). On tuning seeds 1000-1019 in the 3 m/s wind:
            without it 8 of 20 flights, 4 /s 16, 8 /s 15 (2 m/s wind: 19, 20, 20).
    """

    resolution: float = 0.1
    inflation_margin: float = 0.15
    altitude_band: float = 0.6
    replan_every: int = 5
    obstacle_radius: float = 2.5
    ground_margin: float = 0.2
    stop_margin: float = 0.0
    steering_reserve: float = 0.2
    disturbance_jerk_gain: float = 4.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            floor_ok = value >= 0 if f.name in _MARGINS else value > 0
            if not (math.isfinite(value) and floor_ok):
                bound = ">= 0" if f.name in _MARGINS else "> 0"
                raise ValueError(f"{f.name}={value!r} is invalid: expected a finite value {bound}.")
        if not self.steering_reserve < 1.0:
            raise ValueError(
                f"steering_reserve={self.steering_reserve!r} is invalid: expected a share in "
                "[0, 1) of the tilt limit's acceleration (0 keeps none for steering)."
            )


# MpcPlannerParameters fields that may be 0 (the rest must be > 0).
_MARGINS = ("ground_margin", "stop_margin", "steering_reserve", "disturbance_jerk_gain")

Settings = Literal["tuned", "paper"]
"""Which values the options not given explicitly take (see :class:`MpcPolicy`)."""
SETTINGS: tuple[Settings, ...] = ("tuned", "paper")

# settings="tuned": where the planner departs from the paper's values (MpcParameters keeps
# the paper's own; settings="paper" flies them all). Each was measured on tuning forests
# (the paper forest, default/dense seeds 1000-1019) and checked on development-test ones
# (2,000,000+, which that check made a development range); docs/pilots.md, "MPC", table
# "Where the defaults depart from the paper", has the numbers and commands.
TUNED_DEPARTURES: dict[str, Any] = {
    "max_jerk": 3.0,
    "tracking_weight": 10.0,
    "jerk_weight": 1.0,
    "safety_distance": None,  # vehicle radius + 0.1 m (needs the spec): _tuned_values
    "collision_steepness": 25.0,
    "obstacle_shape": "column",
}


def speed_rule(reference_speed: float, values: Mapping[str, Any]) -> dict[str, float]:
    """Options that follow the commanded speed ``v_ref`` [m/s] (``adapt_to_speed``).

    ``values`` are the options at 1 m/s (the paper's v_ref, where they were chosen). With
    ``s = max(1, v_ref / 1 m/s)``: ``w_s / s^2``, since ``(|v|^2 - v_ref^2)^2 ~ 4 v_ref^2
    (|v| - v_ref)^2`` and so the speed error [m/s] costs the same at every speed (without
    it the speed term outweighs tracking 9x at 3 m/s and the plan cuts through trunks to
    keep its speed); ``u_max x s^2``, the acceleration needed to follow the same curve at
    s times the speed growing as s^2, with ``w_j / s^4`` so that the jerk term at the
    bound, ``w_j u_max^2``, is unchanged; and ``obstacle_radius x s``, as the horizon
    covers s times more path. Unchanged at 1 m/s and below. Chosen on seeds 1000-1004 of
    ``default`` and ``dense`` at 2, 3 and 4 m/s against a rule in s^3 / s^-6 / s^-4 and
    the jerk bound alone (docs/pilots.md, "MPC").
    """
    scale = max(1.0, reference_speed / MpcParameters.reference_speed)
    return {
        "max_jerk": values["max_jerk"] * scale**2,
        "jerk_weight": values["jerk_weight"] / scale**4,
        "speed_weight": values["speed_weight"] / scale**2,
        "obstacle_radius": values["obstacle_radius"] * scale,
    }


# A dense grid beyond this many cells (bytes per layer) is mapped more coarsely.
_MAX_MAP_CELLS = 8_000_000

# MpcParameters fields the spec fixes: the control period and the drag.
_FIXED_FIELDS = ("period", "drag")
_PLANNER_FIELDS = tuple(f.name for f in fields(MpcPlannerParameters))
_SOLVER_FIELDS = tuple(f.name for f in fields(MpcParameters) if f.name not in _FIXED_FIELDS)


class MpcPolicy:
    """The paper's planner; ``diagnostics`` holds its last belief and plan.

    Options (``make_policy("mpc", spec, **options)``) are the fields of
    :class:`MpcPlannerParameters` and of :class:`~planners.mpc.problem.MpcParameters`
    (except ``period`` and ``drag``, which come from the spec), plus ``settings``:

    - ``settings="tuned"`` (default): the departures from the paper in
      ``TUNED_DEPARTURES``, each measured (docs/pilots.md, "MPC"), and above 1 m/s
      :func:`speed_rule` (``adapt_to_speed=False`` turns it off);
    - ``settings="paper"``: every value of Bui et al. 2024: ``MpcParameters``' defaults
      (u_max 1 m/s^3, w_t 1, w_s 1, w_c 10, w_j 0.1, kappa 10 /m, d_safe 0.5 m from the
      observed 3D points, the paper's discrete model eq. (3), P 20), at every speed
      (no speed rule unless ``adapt_to_speed=True``).

    The reference speed is the task's: each episode, ``v_ref = obs["target_speed"]`` (read
    at the episode's first ``act``) and ``v_max = 2 v_ref`` as in the paper (1 and 2 m/s in
    the paper). An explicit ``reference_speed`` or ``max_speed`` overrides it (an explicit
    ``max_speed`` below the commanded speed caps ``v_ref`` at it). Without the key in the
    observation, ``v_ref`` is ``MpcParameters.reference_speed`` (1 m/s, the paper's).
    Every other option given explicitly overrides the settings.

    ``planning``: ``"columns"`` (default: on occupied columns at one altitude) or
    ``"3d"`` (on the voxels, free to change altitude; :mod:`planners.mpc.planning3d`).

    ``estimate_disturbance`` (offset-free prediction and compensation of the estimated
    external acceleration), ``probabilistic_map`` (the log-odds map), ``blind_sector_yaw``
    and ``safe_speed`` (the speed from which it can stop inside seen space; needs the
    log-odds map) are on with ``settings="tuned"`` and off with ``settings="paper"``
    unless given. ``diagnostics`` reports ``free_distance`` [m] and ``safe_speed`` [m/s].
    """

    name = "mpc"
    OPTIONS = (
        "settings",
        "adapt_to_speed",
        "estimate_disturbance",
        "probabilistic_map",
        "blind_sector_yaw",
        "safe_speed",
        "planning",
        *_PLANNER_FIELDS,
        *_SOLVER_FIELDS,
    )

    def __init__(
        self,
        spec: VehicleSpec,
        *,
        settings: Settings = "tuned",
        adapt_to_speed: bool | None = None,
        estimate_disturbance: bool | None = None,
        probabilistic_map: bool | None = None,
        blind_sector_yaw: bool | None = None,
        safe_speed: bool | None = None,
        planning: str = "columns",
        **options: Any,
    ) -> None:
        unknown = sorted(set(options) - set(self.OPTIONS))
        if unknown:
            raise ValueError(
                f"unknown option(s) {unknown}: valid options are {sorted(self.OPTIONS)}."
            )
        if settings not in SETTINGS:
            raise ValueError(
                f"settings={settings!r} is invalid: expected one of {SETTINGS} ('tuned' for "
                "the measured departures, 'paper' for every value of Bui et al. 2024)."
            )
        if adapt_to_speed not in (None, True, False):
            raise ValueError(
                f"adapt_to_speed={adapt_to_speed!r} is invalid: expected True, False or None "
                "(None: True with settings='tuned', False with settings='paper')."
            )
        for flag, value in (
            ("estimate_disturbance", estimate_disturbance),
            ("probabilistic_map", probabilistic_map),
            ("blind_sector_yaw", blind_sector_yaw),
            ("safe_speed", safe_speed),
        ):
            if value not in (None, True, False):
                raise ValueError(
                    f"{flag}={value!r} is invalid: expected True, False or None (None: True "
                    "with settings='tuned', False with settings='paper')."
                )
        if planning not in PLANNING_MODES:
            raise ValueError(
                f"planning={planning!r} is invalid: expected one of {PLANNING_MODES} "
                "('columns' on occupied columns at one altitude, for UAVForest-v0; '3d' on "
                "the voxels, free to change altitude, for UAVForest3D-v0)."
            )
        self.planning = planning
        self.spec = spec
        self.settings = settings
        self.adapt_to_speed = settings == "tuned" if adapt_to_speed is None else adapt_to_speed
        self.estimate_disturbance = (
            settings == "tuned" if estimate_disturbance is None else estimate_disturbance
        )
        self.probabilistic_map = (
            settings == "tuned" if probabilistic_map is None else probabilistic_map
        )
        self.blind_sector_yaw = (
            settings == "tuned" if blind_sector_yaw is None else blind_sector_yaw
        )
        self.safe_speed = settings == "tuned" if safe_speed is None else safe_speed
        if self.safe_speed and not self.probabilistic_map:
            raise ValueError(
                "safe_speed=True needs probabilistic_map=True: the safe speed keeps every plan "
                "able to stop inside space the log-odds map has seen, and the paper's map "
                "(probabilistic_map=False) never tells seen space from unknown."
            )
        self.observer = DisturbanceObserver(spec)
        self.blind_sector = BlindSectorMonitor(spec.lidar.azimuth_bins)
        self._options = dict(options)
        self.parameters, self.planner = self._parameters_for(None)
        self.solver = MpcSolver(self.parameters)
        self._solvers: dict[MpcParameters, MpcSolver] = {self.parameters: self.solver}
        _load_kernels()
        self.controller = AttitudeThrustController(spec)
        self._stopping_models: dict[tuple[float, float], StoppingModel] = {}
        self.stopping = self._stopping_for(self.parameters)
        self._map: VoxelMap | None = None
        self._searched = False
        self._path: np.ndarray | None = None
        self._steps_since_plan = 0
        self._previous: MpcSolution | None = None
        self._planned_disturbance = np.zeros(3)
        self._projection: tuple[np.ndarray, bytes, np.ndarray, float] | None = None
        self._path_lengths: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._beam_returned: np.ndarray | None = None
        self._yaw = 0.0
        self._episode_started = False
        self.diagnostics: dict[str, Any] = {}

    def _parameters_for(
        self, target_speed: float | None
    ) -> tuple[MpcParameters, MpcPlannerParameters]:
        """The solver's and the planner's parameters for a commanded speed [m/s] (None: the
        observation has none), by precedence: explicit option > speed rule and settings >
        the paper's value (MpcParameters' default)."""
        options = self._options
        default_speed = MpcParameters.reference_speed
        speed = float(options.get("reference_speed", target_speed or default_speed))
        max_speed = float(options.get("max_speed", 2.0 * speed))
        if "reference_speed" not in options:
            speed = min(speed, max_speed)
        values: dict[str, Any] = {
            "speed_weight": MpcParameters.speed_weight,
            "obstacle_radius": MpcPlannerParameters.obstacle_radius,
        }
        if self.settings == "tuned":
            values.update(self._tuned_values())
            if self.planning == "3d":
                # A voxel blocks only itself: the collision cost measures 3D distances.
                values["obstacle_shape"] = "point"
        else:
            values.update(max_jerk=MpcParameters.max_jerk, jerk_weight=MpcParameters.jerk_weight)
        if self.adapt_to_speed:
            values.update(speed_rule(speed, values))
        values.update(options)
        values["reference_speed"] = speed
        values["max_speed"] = max_speed
        planner = MpcPlannerParameters(**{k: v for k, v in values.items() if k in _PLANNER_FIELDS})
        parameters = MpcParameters(
            period=self.spec.control_period,
            drag=tuple(self.spec.vehicle.drag),
            **{k: v for k, v in values.items() if k in _SOLVER_FIELDS},
        )
        return parameters, planner

    def _tuned_values(self) -> dict[str, Any]:
        values = dict(TUNED_DEPARTURES)
        # Inside the JPS inflation (radius + inflation_margin), so the reference path lies
        # outside the band where the collision cost acts: the cost is a safety net.
        values["safety_distance"] = self.spec.radius + 0.1
        return values

    def _start_episode(self, obs: Observation) -> None:
        """Parameters and solver for this episode's commanded speed (a solver per distinct
        parameter set is kept: building one costs a few ms)."""
        parameters, planner = self._parameters_for(target_speed_of(obs))
        if parameters != self.parameters:
            if parameters not in self._solvers:
                self._solvers[parameters] = MpcSolver(parameters)
            self.solver = self._solvers[parameters]
            self.parameters = parameters
        self.planner = planner
        self.stopping = self._stopping_for(parameters)
        self._episode_started = True

    def _stopping_for(self, parameters: MpcParameters) -> StoppingModel:
        """The stopping model at the plan's jerk bound, kept per (jerk, v_max): its tables
        are built once per policy, not once per episode."""
        key = (parameters.max_jerk, max(8.0, parameters.max_speed))
        if key not in self._stopping_models:
            self._stopping_models[key] = StoppingModel.for_vehicle(
                self.spec, jerk=key[0], max_speed=key[1]
            )
        return self._stopping_models[key]

    # ------------------------------------------------------------------ Policy
    def reset(self, seed: int | None = None) -> None:
        self._projection = None
        self._path_lengths = None
        self._episode_started = False
        self.observer.reset()
        self.blind_sector.reset()
        self._map = None
        self._searched = False
        self._path = None
        self._steps_since_plan = 0
        self._previous = None
        self._planned_disturbance = np.zeros(3)
        self._beam_returned = None
        self.diagnostics = {}

    def act(self, obs: Observation) -> np.ndarray:
        with one_blas_thread():
            return self._decide(obs)

    def _decide(self, obs: Observation) -> np.ndarray:
        started = time.perf_counter()
        position = np.asarray(obs["position"], dtype=np.float64)
        velocity = np.asarray(obs["velocity"], dtype=np.float64)
        goal = np.asarray(obs["goal"], dtype=np.float64)
        if not self._episode_started:
            self._start_episode(obs)
        disturbance = self.observer.update(obs) if self.estimate_disturbance else None
        blind = self.blind_sector.update(obs)
        self.update_map(obs)
        if self.blind_sector_yaw:
            heading = math.atan2(goal[1] - position[1], goal[0] - position[0])
            self._yaw = yaw_to_see_ahead(blind, self._yaw, heading)
        voxels = self._map
        assert voxels is not None
        map_time = time.perf_counter()
        replanned = self._update_path(position, goal)
        plan_time = time.perf_counter()
        obstacles = self._cost_points(position)
        free_distance, speed = self._safe_speed(position, velocity, disturbance, obstacles)
        reference = self._local_reference(position, goal, speed)
        x0 = np.zeros(9)
        x0[0:3] = position
        x0[3:6] = velocity
        if self._previous is not None:
            # The acceleration state is the one the previous plan commanded for now (p and
            # v are measured): a finite-difference estimate from velocities lags by half a
            # period, which made late dodges around newly seen trunks fall short.
            x0[ACCELERATION] = self._previous.states[0, ACCELERATION]
        if disturbance is not None:
            # The rotors answer a change of the estimate at once (the controller would
            # anyway): the plan's rotor acceleration moves by -(d - d_prev), so the net
            # acceleration a + d it planned is kept and the jerk bound does not delay the
            # compensation by |d| / u_max (0.6 s for a 20% thrust error).
            x0[ACCELERATION] -= disturbance - self._planned_disturbance
            self._planned_disturbance = disturbance
        solver = self._solver_for(disturbance)
        warm = solver.shifted(self._previous) if self._previous is not None else None
        solution = solver.solve(
            x0,
            reference,
            obstacles,
            warm,
            disturbance=disturbance,
            speed_target=speed if speed < self.parameters.reference_speed else None,
        )
        self._previous = solution
        action = self._track(obs, x0, solution, disturbance)
        self.observer.record(action)
        finished = time.perf_counter()
        self.diagnostics = {
            "position": position,
            "occupied": obstacles,
            "jps_path": self._path if self._path is not None else np.zeros((0, 3)),
            "reference": reference,
            "horizon": solution.states[:, 0:3],
            "solve_time_s": solution.solve_time_s,
            "status": solution.status,
            "fallback": solution.fallback or "",
            "replanned": replanned,
            "map_time_s": map_time - started,
            "jps_time_s": plan_time - map_time,
            "decision_time_s": finished - started,
            "disturbance": self.observer.estimate.copy(),
            "free_distance": free_distance,
            "safe_speed": speed,
        }
        return action

    # ------------------------------------------------------------------ pieces
    def _solver_for(self, disturbance: np.ndarray | None) -> MpcSolver:
        """The episode's solver, or under a disturbance of norm ``|d|`` one whose jerk
        bound is at least ``disturbance_jerk_gain * |d|`` (rounded up to a power of two
        times the episode's, at most 8x; the jerk weight divided by the square of that
        factor, so that the jerk term at the bound is unchanged). A gust that outruns the
        estimate leaves a velocity error, and at the nominal bound (3 m/s^3 at 1 m/s) the
        plan needs over a second to shed 2 m/s of it."""
        gain = self.planner.disturbance_jerk_gain
        if disturbance is None or gain <= 0:
            return self.solver
        base = self.parameters
        wanted = gain * norm(disturbance)
        if wanted <= base.max_jerk:
            return self.solver
        factor = min(8, 2 ** math.ceil(math.log2(wanted / base.max_jerk)))
        parameters = replace(
            base, max_jerk=base.max_jerk * factor, jerk_weight=base.jerk_weight / factor**2
        )
        if parameters not in self._solvers:
            self._solvers[parameters] = MpcSolver(parameters)
        return self._solvers[parameters]

    def update_map(self, obs: Observation) -> None:
        """Build the map from this step's observation: the one place the planner's belief
        is made (a privileged subclass may override it to fill the map from elsewhere).

        Creates the episode's grid at the first step (:meth:`_new_map`), takes the lidar
        beams to the world frame with the vehicle's own attitude and position and
        integrates the scan into the log-odds map, whose blocked (X, Y) columns JPS plans
        on. With ``probabilistic_map=False``, or in a subclass overriding
        :meth:`_map_points`, those points are inserted as certain occupancy instead.
        """
        position = np.asarray(obs["position"], dtype=np.float64)
        if self._map is None:
            self._map = self._new_map(position, np.asarray(obs["goal"], dtype=np.float64))
            self._yaw = yaw_from_quaternion(obs["attitude"])
        voxels = self._map
        if self.probabilistic_map and type(self)._map_points is MpcPolicy._map_points:
            rotation = rotation_from_quaternion(obs["attitude"])
            beams = np.asarray(obs["points"], dtype=np.float64) @ rotation.T + position
            hits = np.asarray(obs["hits"]) > 0.5
            if self._beam_returned is None or self._beam_returned.shape != hits.shape:
                self._beam_returned = np.zeros(hits.shape, dtype=np.bool_)
            # A beam without a return carves empty space unless it lies in the dead sector
            # the monitor has found (a dead sector never returns, and must not erase the
            # trunks it cannot see); a beam that has returned in this flight is alive.
            # Before a verdict every beam is trusted: in open space most beams never
            # return, and space they cannot carve would stay unknown.
            self._beam_returned |= hits
            blind = self.blind_sector.blind_beams
            trusted = self._beam_returned | ~blind if blind.shape == hits.shape else None
            voxels.integrate_scan(position, beams, hits, trusted)
        else:
            # Without the log-odds map (settings="paper"), every return is an obstacle for
            # good; a subclass that supplies its own map points (the privileged oracle's
            # true trunks) has them inserted the same way, as certain occupancy.
            voxels.insert_points(self._map_points(obs, position))

    def _map_points(self, obs: Observation, position: np.ndarray) -> np.ndarray:
        """(K, 3) world-frame points [m] mapped this step as occupied: the lidar returns.

        The one hook for a map from elsewhere (``evaluation.measurement.oracle`` fills the map with
        the true forest instead); called once per ``act``, after the map exists.
        """
        rotation = rotation_from_quaternion(obs["attitude"])
        hits = np.asarray(obs["hits"]) > 0.5
        return np.asarray(obs["points"], dtype=np.float64)[hits] @ rotation.T + position

    def _cost_points(self, position: np.ndarray) -> np.ndarray:
        """(M, 3) world-frame points [m]: the obstacles of this step's collision cost and
        safe speed. The centres of the occupied voxels within ``obstacle_radius`` of
        ``position``; with ``obstacle_shape="column"`` one point per column holding such a
        voxel, at the vehicle's altitude (an occupied voxel blocks its whole column, and
        the solver measures distances to it horizontally).

        The hook for a map filled from elsewhere (the privileged 3D oracle keeps the ones
        in sight of the vehicle, ``evaluation.measurement.oracle3d``)."""
        assert self._map is not None
        radius = self.planner.obstacle_radius
        if self.parameters.obstacle_shape == "column":
            return self._map.occupied_columns(position, radius, position[2])
        return self._map.occupied_points(position, radius)

    def _new_map(self, position: np.ndarray, goal: np.ndarray) -> VoxelMap:
        """The episode's grid: the flight volume horizontally, the altitudes from the start
        to the goal +- ``altitude_band`` vertically, at ``resolution`` or, for a flight
        volume too large for a dense grid, the finest resolution that fits."""
        low = np.array(self.spec.flight_volume_low, dtype=np.float64)
        high = np.array(self.spec.flight_volume_high, dtype=np.float64)
        band = self.planner.altitude_band
        # Down to just above the ground: the lidar is body-fixed, so at speed (pitched
        # forward by up to the tilt limit) its beams meet the trunks ahead below the
        # flight altitude; clipping the grid at altitude - band hid every trunk until
        # ~1 m away at 4 m/s. Ground returns (below ground_margin) are left out.
        low[2] = low[2] + self.planner.ground_margin
        if self.planning == "columns":
            high[2] = min(high[2], max(position[2], goal[2]) + band)
        resolution = self.planner.resolution
        cells = float(np.prod((high - low) / resolution))
        if cells > _MAX_MAP_CELLS:
            resolution *= (cells / _MAX_MAP_CELLS) ** (1 / 3)
            logger.warning(
                "flight volume %s .. %s m needs %.0f cells at %.2f m; mapping at %.3f m.",
                low.tolist(),
                high.tolist(),
                cells,
                self.planner.resolution,
                resolution,
            )
        return VoxelMap(
            low,
            high,
            resolution=resolution,
            inflation=self.spec.radius + self.planner.inflation_margin,
            occupancy=OccupancyParameters(
                free_range=min(OccupancyParameters.free_range, self.spec.lidar.max_range)
            ),
        )

    def _update_path(self, position: np.ndarray, goal: np.ndarray) -> bool:
        """Re-run JPS on the column map (a 2D search at flight altitude, see
        :func:`_planning_grid`) if the path is stale, missing or blocked; True if it was
        re-run."""
        assert self._map is not None
        self._steps_since_plan += 1
        due = self._steps_since_plan >= self.planner.replan_every
        # After a failed search, retry only when due: proving that no path exists can
        # cost a whole-region search (~1 s when the map is cut in two by a wall).
        broken = not self._searched if self._path is None else not self._path_is_free(position)
        stale = due or broken
        if not stale:
            return False
        self._searched = True
        self._steps_since_plan = 0
        if self.planning == "3d":
            grid = floor_and_ceiling_blocked(
                self._map,
                self.spec,
                self.spec.radius + self.planner.inflation_margin,
                self.planner.ground_margin,
            )
            start = nearest_free_cell(grid, self._map.world_to_index(position, clip=True))
            target = nearest_free_cell(grid, self._map.world_to_index(goal, clip=True))
        else:
            grid = _planning_grid(self._map.blocked_columns)
            start = _nearest_free_cell(grid, self._planning_cell(position, layer=1))
            target = _nearest_free_cell(grid, self._planning_cell(goal, layer=1))
        result = jps_search(grid, start, target) if start and target else None
        if result is None or not result.found:
            self._path = None
            return True
        cells = _shortcut(grid, result.path)
        waypoints = np.array([self._map.index_to_world(cell) for cell in cells])
        if self.planning == "columns":
            waypoints[:, 2] = goal[2]
        waypoints[0] = position
        waypoints[-1] = goal
        self._path = waypoints
        return True

    def _planning_cell(self, point: np.ndarray, layer: int) -> np.ndarray:
        """Cell of ``point`` in a planning grid whose layers are all alike."""
        assert self._map is not None
        cell = self._map.world_to_index(point, clip=True)
        cell[2] = layer
        return cell

    def _path_is_free(self, position: np.ndarray) -> bool:
        """Whether the path ahead of the vehicle still avoids every inflated column.

        Sampled every half cell from the vehicle's projection on the path to its end
        (:meth:`_path_ahead`), so the segment the vehicle is on is checked too. A blocked
        run at either end is not a blockage: the vehicle (or the goal) may lie within the
        inflation of a trunk it is passing, and JPS starts (ends) at the nearest free cell.
        """
        assert self._map is not None
        _, samples = self._path_ahead(position, math.inf)
        if len(samples) < 3:
            return True
        if self.planning == "3d":
            return not blocked_between_free(self._map.voxel_states(samples, seen=False)[0])
        return not blocked_between_free(self._map.columns_blocked(samples))

    def _path_ahead(self, position: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray]:
        """(K,) arc lengths [m] from the vehicle's projection on the path, every half cell
        up to ``length`` or the path's end, and the (K, 2) horizontal points there [m]
        ((K, 3) points and 3D arc lengths with ``planning="3d"``)."""
        assert self._path is not None and self._map is not None
        path = self._path
        here = position.tobytes()
        cached = self._projection
        if cached is None or cached[0] is not path or cached[1] != here:
            # Asked twice a step (the path check, the safe speed) for the same answer; the
            # cache holds the path itself, so a new path is never mistaken for it.
            cumulative = self._arc_lengths(horizontal=self.planning == "columns")
            start = arc_length_of_projection(path, cumulative, position)
            cached = self._projection = (path, here, cumulative, start)
        _, _, cumulative, start = cached
        end = min(start + length, cumulative[-1])
        step = 0.5 * self._map.resolution
        if self.planning == "3d":
            return sample_polyline3d(path, cumulative, start, end, step)
        return sample_polyline(path, cumulative, start, end, step)

    def _arc_lengths(self, horizontal: bool) -> np.ndarray:
        """(K,) arc length [m] of the path at each waypoint, horizontally or in 3D; kept
        while the path is (it is replaced, never changed in place)."""
        path = self._path
        assert path is not None
        cached = self._path_lengths
        if cached is None or cached[0] is not path:
            planar = np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1)
            spatial = np.linalg.norm(np.diff(path, axis=0), axis=1)
            cached = self._path_lengths = (
                path,
                np.concatenate([[0.0], np.cumsum(planar)]),
                np.concatenate([[0.0], np.cumsum(spatial)]),
            )
        return cached[1] if horizontal else cached[2]

    def _safe_speed(
        self,
        position: np.ndarray,
        velocity: np.ndarray,
        disturbance: np.ndarray | None,
        obstacles: np.ndarray,
    ) -> tuple[float, float]:
        """(free distance [m], speed [m/s]): how far along the path the vehicle has seen
        free space, and the speed it may plan at (``v_ref``, or less where it could not
        stop inside that space; :mod:`planners.stopping`).

        The path is sampled every half cell from the vehicle's projection on it; the free
        distance ends at the first sample whose column is blocked or has never been seen
        (:meth:`~planners.mpc.voxel_map.VoxelMap.columns_seen`), less the vehicle's radius
        (its front must stay in seen space too). A path that ends (at the goal) first is
        free to its end; only samples up to the stopping distance at ``v_ref`` matter.
        Without ``safe_speed``, with a map from elsewhere (the privileged oracle's, which
        has no unknown space) or without a path (the plan then holds position anyway):
        ``(inf, v_ref)``.
        """
        speed = self.parameters.reference_speed
        lidar_map = type(self)._map_points is MpcPolicy._map_points
        if not self.safe_speed or not lidar_map or self._path is None or self._map is None:
            return math.inf, speed
        push = 0.0 if disturbance is None else float(np.hypot(disturbance[0], disturbance[1]))
        fastest = max(speed, norm(velocity))
        reach = self.stopping.distance(fastest) + self._map.resolution + self.spec.radius
        along_path = self._free_along(*self._path_ahead(position, reach))
        along_ray = min(
            self._free_along(*self._ray_ahead(position, velocity, reach), blocking=False),
            self._clear_along_velocity(position, velocity, obstacles),
        )
        free = min(along_path, along_ray)
        # The steering reserve binds only above its cruise limit: below it (1 m/s, say)
        # whether an obstacle is ahead cannot change the speed, and is not asked.
        cruise = self.stopping.cruise_limit(self.planner.steering_reserve)
        if cruise < speed and self._obstacle_ahead(position, velocity, obstacles):
            speed = cruise
        if not math.isfinite(free):
            return math.inf, speed
        return free, min(speed, self.stopping.safe_speed(free, push))

    def _obstacle_ahead(
        self, position: np.ndarray, velocity: np.ndarray, obstacles: np.ndarray
    ) -> bool:
        """Whether an occupied column lies within lidar range ahead of the vehicle (in the
        half-plane its horizontal velocity points into): then there may be something to
        steer around, and the steering reserve applies."""
        if self.planning == "3d":
            return obstacle_ahead(position, velocity, obstacles, self.spec.lidar.max_range)
        if len(obstacles) == 0:
            return False
        offset = obstacles[:, :2] - position[:2]
        near = np.einsum("ij,ij->i", offset, offset) < self.spec.lidar.max_range**2
        return bool(np.any(near & (offset @ np.asarray(velocity[:2]) >= 0.0)))

    def _clear_along_velocity(
        self, position: np.ndarray, velocity: np.ndarray, obstacles: np.ndarray
    ) -> float:
        """Distance [m] the vehicle can move straight along its horizontal velocity before
        its disk (radius, plus half a cell diagonal for the cells' extent) touches one of
        the occupied columns ``obstacles`` (M, 3) [m]: the collision course a stop brakes
        along (inf if none, or all but still). Exact against the cells' centres, with no
        inflation margin: passing a trunk close by is the plan's business."""
        if self.planning == "3d" and self._map is not None:
            reach = self.spec.radius + self._map.resolution * math.sqrt(0.75)
            return clear_along_velocity(
                position, velocity, obstacles, reach + self.planner.stop_margin
            )
        planar = np.asarray(velocity[:2], dtype=np.float64)
        planar_speed = norm(planar)
        if planar_speed < 0.1 or len(obstacles) == 0 or self._map is None:
            return math.inf
        heading = planar / planar_speed
        offset = obstacles[:, :2] - position[:2]
        along = offset @ heading
        across = offset @ np.array([-heading[1], heading[0]])
        reach = self.spec.radius + self._map.resolution * math.sqrt(0.5) + self.planner.stop_margin
        hit = (along > 0.0) & (np.abs(across) < reach)
        if not hit.any():
            return math.inf
        return float(np.min(along[hit] - np.sqrt(reach**2 - across[hit] ** 2)))

    def _ray_ahead(
        self, position: np.ndarray, velocity: np.ndarray, length: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Like :meth:`_path_ahead` along the straight line of the horizontal velocity (the
        line a stop brakes along); empty when the vehicle is all but still."""
        assert self._map is not None
        if self.planning == "3d":
            speed = norm(velocity)
            if speed < 0.1:
                return np.zeros(0), np.zeros((0, 3))
            direction = np.asarray(velocity, dtype=np.float64) / speed
            return sample_ray3d(position, direction, length, 0.5 * self._map.resolution)
        planar = np.asarray(velocity[:2], dtype=np.float64)
        planar_speed = norm(planar)
        if planar_speed < 0.1:
            return np.zeros(0), np.zeros((0, 2))
        return sample_ray(position, planar / planar_speed, length, 0.5 * self._map.resolution)

    def _free_along(self, offsets: np.ndarray, samples: np.ndarray, blocking: bool = True) -> float:
        """Distance [m] along sampled points to the first one whose column is blocked or
        never seen, less the vehicle's radius (inf if none is). The vehicle's own column
        and a blocked run it starts in do not count: it is already there, and getting out
        is the collision cost's business."""
        assert self._map is not None
        if len(offsets) < 2:
            return math.inf
        if self.planning == "3d":
            blocked, seen = self._map.voxel_states(samples)
        else:
            blocked, seen = self._map.column_states(samples)
        # A blocked column's inflation already holds the vehicle's radius; space never
        # seen does not, so the vehicle's front must stop short of it.
        return first_unsafe(offsets, blocked, seen, blocking, self.spec.radius)

    def _local_reference(
        self, position: np.ndarray, goal: np.ndarray, speed: float | None = None
    ) -> np.ndarray:
        """(P, 3) points at spacing ``speed * tau`` along the path [m] (``speed``: v_ref
        unless given, e.g. the safe speed).

        They start from the vehicle's projection on the path, so a vehicle pushed off the
        path is pulled back to it, and they stop at the goal. Without a path they all sit
        at the vehicle's position, so the plan brakes and holds.
        """
        horizon = self.parameters.horizon
        if speed is None:
            speed = self.parameters.reference_speed
        spacing = speed * self.parameters.period
        if self._path is None:
            # No known way to the goal: hold position (brake) until the map opens one.
            return np.tile(position, (horizon, 1))
        path = self._path
        cumulative = self._arc_lengths(horizontal=False)
        start = arc_length_of_projection(path, cumulative, position)
        targets = np.minimum(start + spacing * np.arange(1, horizon + 1), cumulative[-1])
        return np.stack([np.interp(targets, cumulative, path[:, i]) for i in range(3)], axis=1)

    def _track(
        self,
        obs: Observation,
        x0: np.ndarray,
        solution: MpcSolution,
        disturbance: np.ndarray | None = None,
    ) -> np.ndarray:
        """Action whose held command produces the plan's mean acceleration over [t, t+tau]
        (the model's ``a - D v + d``, of which the rotors are asked for all but ``d``)."""
        drag = np.asarray(self.parameters.drag)
        first = solution.states[0]
        mean_rotor = 0.5 * (x0[ACCELERATION] + first[ACCELERATION])
        mean_velocity = 0.5 * (x0[3:6] + first[3:6])
        kinematic = mean_rotor - drag * mean_velocity
        if disturbance is not None:
            kinematic = kinematic + disturbance
        if not np.all(np.isfinite(kinematic)):
            kinematic = -x0[3:6]
        command = self.controller.command_for_acceleration(obs, kinematic, self._yaw, disturbance)
        return command_to_action(command, self.spec.vehicle)


def _planning_grid(columns: np.ndarray) -> np.ndarray:
    """(X, Y, 3) grid for JPS: three identical copies of the (X, Y) column projection of
    the inflated map.

    The lidar sees a band of +-15 degrees: what lies above or below the seen part of an
    obstacle is unknown, and the planner does not bet on flying over or under it, so a
    column is blocked if any of its cells is inflated. Every layer is then alike, so the
    search on this grid is a 2D search at flight altitude (the middle layer; a vertical
    move never helps); the waypoints' heights are then set to the goal's altitude.
    """
    return np.repeat(columns[:, :, None], 3, axis=2)


@functools.cache
def _load_kernels() -> None:
    """Compile (or load from numba's cache) the planner's grid kernels once per process,
    so the first ``act`` of an episode is timed like the others (the solver warms its
    own kernels)."""
    voxels = VoxelMap(np.zeros(3), np.ones(3), resolution=0.25, inflation=0.3)
    point = np.full((1, 3), 0.5)
    voxels.insert_points(point)
    voxels.occupied_points(point[0], 1.0)
    voxels.occupied_columns(point[0], 1.0, 0.5)
    voxels.integrate_scan(np.full(3, 0.1), np.full((2, 3), 0.9), np.array([True, False]))
    columns = voxels.blocked_columns
    grid = _planning_grid(columns)
    jps_search(grid, (0, 0, 1), (3, 3, 1))
    line_is_free(grid, (0, 0, 1), (3, 3, 1))
    line_is_free(columns[:, :, None], (0, 0, 0), (3, 3, 0))
    path = np.array([[0.0, 0.0, 0.5], [1.0, 1.0, 0.5]])
    cumulative = np.array([0.0, math.sqrt(2.0)])
    start = arc_length_of_projection(path, cumulative, path[0])
    offsets, samples = sample_polyline(path, cumulative, start, cumulative[-1], 0.1)
    blocked, seen = voxels.column_states(samples)
    first_unsafe(offsets, blocked, seen, True, 0.1)
    blocked_between_free(blocked)
    sample_ray(path[0], np.array([1.0, 0.0]), 1.0, 0.1)
    voxels.voxel_states(sample_polyline3d(path, cumulative, start, cumulative[-1], 0.1)[1])
    sample_ray3d(path[0], np.array([1.0, 0.0, 0.0]), 1.0, 0.1)


def _nearest_free_cell(blocked: np.ndarray, cell: np.ndarray) -> tuple[int, int, int] | None:
    """``cell`` if free, else the nearest free cell of the same layer (None if none)."""
    i, j, k = (int(v) for v in cell)
    if not blocked[i, j, k]:
        return i, j, k
    layer = np.asarray(blocked[:, :, k])
    if layer.all():
        return None
    _, (near_i, near_j) = distance_transform_edt(layer, return_indices=True)
    return int(near_i[i, j]), int(near_j[i, j]), k


def _shortcut(blocked: np.ndarray, path: np.ndarray) -> np.ndarray:
    """The JPS path with every waypoint dropped that a straight free line can skip.

    JPS paths turn in multiples of 45 degrees; the shortcut path is shorter and has fewer,
    gentler corners, which a jerk-limited vehicle follows more closely.
    """
    kept = [path[0]]
    i = 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not line_is_free(blocked, tuple(path[i]), tuple(path[j])):
            j -= 1
        kept.append(path[j])
        i = j
    return np.array(kept)
