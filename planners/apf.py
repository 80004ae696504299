"""Artificial potential field planner, the paper's baseline (after Garibeh et al. 2022).

Each step, from the observation only:

1. the lidar returns are taken to the world frame with the vehicle's own attitude and
   position (``p_w = R p_b + p``);
2. attraction: a velocity of ``cruise_speed`` toward the goal, slowed linearly inside
   ``arrival_distance`` so the vehicle settles on the goal instead of overshooting;
3. repulsion: every return within ``influence_distance`` of the vehicle *surface* pushes
   with the classic Khatib gradient ``eta (1/rho - 1/rho0) / rho^2`` along the away
   direction; the sum is divided by the number of lidar channels, because a trunk is hit
   by every ring of the scan and its push should not grow with the sensor's resolution;
4. a tangential ("vortex") part of the repulsion, turned toward the side the goal lies
   on, lets the vehicle slide around a trunk instead of stalling in front of it, the
   usual remedy for APF's local minima in forests;
5. the desired velocity (attraction + repulsion) is capped at the cruise speed (the same
   v_ref as the MPC, so the comparison is fair, and never above ``max_speed``), scaled
   down to no less than half of it while a return is within ``slowdown_distance`` of the
   vehicle surface (the time the field needs to turn the vehicle), and tracked with a
   proportional acceleration command through the shared controller;
6. the controller compensates the external acceleration estimated by
   :class:`~planners.disturbance.DisturbanceObserver` (wind drag, a wrong mass or thrust
   map), so a constant disturbance leaves no steady velocity error
   (``estimate_disturbance=False`` turns it off: the pure field of the paper's baseline);
   under a disturbance of 1 m/s^2 or more the velocity loop is twice as stiff
   (``disturbed_gain_scale``): on tuning seeds 1000-1009 in the 2 m/s wind a gain of 4 /s
   instead of 2 /s lost 1 flight of 10 instead of 4, but in calm air cost 16% more energy,
   hence the schedule on the estimate.

Returns within the field's reach act only if they persist: one with no return of the
previous scan within ``persistence_distance`` (0.2 m, world frame: a trunk's surface stays
put while the beams sweep it by a few cm per step at 1 m/s) is ignored for this step, so
a spurious return seen in a single scan (rain, dust) neither pushes nor slows the vehicle.
A real trunk acts from its second scan. The held yaw turns a dead lidar sector (found by
:class:`~planners.blind_sector.BlindSectorMonitor`: azimuths that never return) away from
the goal's direction when it faces forward (``blind_sector_yaw=False`` holds the first yaw,
as before).

The parameters were tuned for the planner's own best result: a grid over influence
distance {0.5, 0.7, 0.9} m x repulsion gain {0.05, 0.12, 0.25} x vortex gain {0.5, 1, 2, 3}
on tuning seeds 1000-1015 of the ``default`` and ``dense`` presets (seeds the evaluation
never uses), keeping the fastest setting with 100% success and no collision; then the
slowdown over {0, 0.3, 0.5, 0.8} m on seeds 1000-1019: without it the fastest field hit a
trunk in 1 of 20 dense forests, with 0.5 m it hit none, 3 s slower and 7-13% more
energy-efficient. A strong vortex matters most: it turns a narrow gap between two trunks
from a stall into a slide.
A local minimum that survives the vortex simply times out.

The cruise speed is the task's: each episode it is ``obs["target_speed"]`` (read at the
episode's first ``act``), and ``max_speed`` follows it as ``max(2 m/s, 2 v_ref)``. An
explicit ``cruise_speed`` (or ``max_speed``) option overrides the observation; without the
key in the observation (an older env, a wrapper that drops it) the cruise speed is the
``cruise_speed`` default, 1 m/s.

With ``repulsion="sectors"`` (for ``UAVForest3D-v0``; the default ``"rings"`` is the sum
above) each azimuth sector around the vehicle (as many as the lidar has bins) pushes once,
by its nearest return, with no division by the channels: in a 3D forest a thin branch or
limb is hit by one or two of the 32 rings, and in the ring sum it pushed as 1/32 of a
trunk. ``evaluation.flights3d`` flies it with ``influence_distance=0.8``: on tuning seeds
1000-1007 of ``UAVForest3D-v0`` the ring sum reached 0 of 8 (twice or four times its gain,
or 0.8 m: 0, 1, 1), sectors 1, sectors from 0.8 m 3, from 1.0 m 2 (the rest mostly
local minima: timeouts).

Faster than 1 m/s the field adapts (:func:`speed_rule`, ``adapt_to_speed=False`` turns it
off): with ``s = v_ref / 1 m/s``, the distances (influence, slowdown, arrival) grow by
``s``, the repulsion gain by ``s^4`` and the acceleration limit by ``s``, so that the
vehicle meets each trunk as a vehicle s times slower meets a trunk s times smaller: the
same reaction time, the push growing with the speed it has to turn. Chosen on tuning
seeds 1000-1004 of ``default`` and ``dense`` at 2, 3 and 4 m/s (docs/pilots.md, "APF").
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from planners.base import Observation, dataclass_field_names, split_options, target_speed_of
from planners.blind_sector import BlindSectorMonitor, yaw_to_see_ahead
from planners.control import AttitudeThrustController
from planners.disturbance import DisturbanceObserver
from planners.stopping import TRUSTED_RANGE, StoppingModel
from uav_nav_gym.actions import command_to_action
from uav_nav_gym.dynamics import rotation_from_quaternion, yaw_from_quaternion
from uav_nav_gym.spec import VehicleSpec


@dataclass(frozen=True)
class ApfParameters:
    """Tuning of the potential field.

    Attributes:
        cruise_speed: v_ref, the desired speed [m/s] (the MPC's v_ref); used when the
            observation has no ``target_speed`` or when given explicitly.
        max_speed: v_max [m/s]; the desired velocity never exceeds min(cruise, max); unless
            given explicitly, the policy raises it to 2 v_ref for a faster commanded speed.
        arrival_distance: inside this distance to the goal the attraction slows [m].
        influence_distance: rho0, returns farther than this from the vehicle surface do
            not repel [m].
        repulsion_gain: eta [m^2/s] (velocity units after the channel normalisation).
        vortex_gain: tangential part as a fraction of the radial repulsion.
        velocity_gain: acceleration per unit velocity error [1/s].
        max_acceleration: clamp on the commanded horizontal+vertical acceleration [m/s^2].
        disturbed_gain_scale: under an estimated external acceleration of
            ``disturbance_reference`` or more, the velocity gain and the acceleration clamp
            are this many times larger (linearly in between; 1 turns it off): a stiffer
            loop holds the field's velocity in gusts, which the estimate follows with a lag.
        disturbance_reference: the estimate's norm at which the full scale applies [m/s^2].
        min_distance: floor on rho to keep the field finite on top of a return [m].
        slowdown_distance: the cruise speed scales with the clearance to the nearest
            return inside this distance of the vehicle surface [m] (0 turns it off).
        slowdown_floor: the smallest fraction of the cruise speed the slowdown allows.
        persistence_distance: a return near the vehicle repels (and slows it) only if the
            previous scan had a return within this distance of it, world frame [m]; one
            seen in a single scan (rain, dust) is ignored (0 turns the filter off).
        ground_margin: returns less than this above the flight volume's floor are the
            ground [m], left out (0, the default, keeps them: at speed the body-fixed
            lidar, pitched forward, sees the ground ahead, and its push slows the field;
            on tuning seeds 1000-1009 at 4 m/s and 0.2 trees/m^2 leaving it out (0.2 m)
            took the APF from 6 to 2 of 10 flights).
        corridor_margin: the safe speed's corridor is the vehicle radius plus this wide on
            each side of the line of travel [m].
    """

    cruise_speed: float = 1.0
    max_speed: float = 2.0
    arrival_distance: float = 1.5
    influence_distance: float = 0.5
    repulsion_gain: float = 0.12
    vortex_gain: float = 3.0
    velocity_gain: float = 2.0
    max_acceleration: float = 3.0
    disturbed_gain_scale: float = 2.0
    disturbance_reference: float = 1.0
    min_distance: float = 0.05
    slowdown_distance: float = 0.5
    slowdown_floor: float = 0.5
    persistence_distance: float = 0.2
    ground_margin: float = 0.0
    corridor_margin: float = 0.1

    def __post_init__(self) -> None:
        for name in dataclass_field_names(type(self)):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name}={value!r} is invalid: expected a finite value >= 0.")
        for name in ("cruise_speed", "max_speed", "influence_distance", "min_distance"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name}={getattr(self, name)!r} is invalid: expected > 0.")


_SCALED_DISTANCES = ("influence_distance", "slowdown_distance", "arrival_distance")


def speed_rule(parameters: ApfParameters, cruise_speed: float) -> dict[str, float]:
    """The field's values adapted to a cruise speed [m/s] (see the module docstring):
    unchanged up to 1 m/s, the speed the parameters were tuned at."""
    scale = max(1.0, cruise_speed / ApfParameters.cruise_speed)
    changes = {name: getattr(parameters, name) * scale for name in _SCALED_DISTANCES}
    changes["repulsion_gain"] = parameters.repulsion_gain * scale**4
    changes["max_acceleration"] = parameters.max_acceleration * scale
    return changes


REPULSION_MODES: tuple[str, ...] = ("rings", "sectors")
"""How the returns' pushes add up (:class:`ApfPolicy` option ``repulsion``)."""


class ApfPolicy:
    """The APF pilot; see the module docstring. ``diagnostics`` holds its last field."""

    name = "apf"
    OPTIONS = (
        *dataclass_field_names(ApfParameters),
        "adapt_to_speed",
        "estimate_disturbance",
        "blind_sector_yaw",
        "safe_speed",
        "repulsion",
    )

    def __init__(self, spec: VehicleSpec, **options: Any) -> None:
        repulsion = options.pop("repulsion", "rings")
        if repulsion not in REPULSION_MODES:
            raise ValueError(
                f"repulsion={repulsion!r} is invalid: expected one of {REPULSION_MODES} "
                "('rings': every return pushes, the sum over the lidar's rings averaged, as "
                "tuned for UAVForest-v0; 'sectors': each azimuth sector's nearest return "
                "pushes once, for UAVForest3D-v0's thin branches)."
            )
        self.repulsion = repulsion
        self.parameters: ApfParameters
        flags = ("adapt_to_speed", "estimate_disturbance", "blind_sector_yaw", "safe_speed")
        self.parameters, extra = split_options(ApfParameters, options, flags)
        for flag in flags:
            if not isinstance(extra.get(flag, True), bool):
                raise ValueError(f"{flag}={extra[flag]!r} is invalid: expected True or False.")
        self.adapt_to_speed = extra.get("adapt_to_speed", True)
        self.estimate_disturbance = extra.get("estimate_disturbance", True)
        self.blind_sector_yaw = extra.get("blind_sector_yaw", True)
        self.safe_speed = extra.get("safe_speed", True)
        self.stopping = StoppingModel.for_vehicle(spec)
        self.observer = DisturbanceObserver(spec)
        self.blind_sector = BlindSectorMonitor(spec.lidar.azimuth_bins)
        self._options = {k: v for k, v in options.items() if k not in extra}
        # What this episode flies: the parameters with the commanded speed applied.
        self.episode_parameters = self.parameters
        self._episode_started = False
        self.spec = spec
        self.controller = AttitudeThrustController(spec)
        self._channels = spec.lidar.channels
        self._sectors = spec.lidar.azimuth_bins
        self._yaw: float | None = None
        # World-frame returns near the vehicle in the previous scan (the persistence filter).
        self._previous_returns: np.ndarray | None = None
        self._ignored = 0
        # This scan's world-frame returns that may act (ground and passing ones left out).
        self._returns = np.zeros((0, 3))
        self.diagnostics: dict[str, Any] = {}

    def reset(self, seed: int | None = None) -> None:
        self._yaw = None
        self._previous_returns = None
        self.observer.reset()
        self.blind_sector.reset()
        self._episode_started = False
        self.diagnostics = {}

    def parameters_for(self, target_speed: float | None) -> ApfParameters:
        """The parameters flown at a commanded speed [m/s] (None: the observation has none):
        ``cruise_speed = target_speed``, ``max_speed = max(default, 2 cruise_speed)`` and
        :func:`speed_rule` (if ``adapt_to_speed``), every explicit option overriding."""
        changes: dict[str, float] = {}
        if target_speed is not None:
            changes["cruise_speed"] = target_speed
        cruise = float(
            self._options.get(
                "cruise_speed", changes.get("cruise_speed", self.parameters.cruise_speed)
            )
        )
        changes["cruise_speed"] = cruise
        changes["max_speed"] = max(ApfParameters.max_speed, 2.0 * cruise)
        if self.adapt_to_speed:
            changes.update(speed_rule(self.parameters, cruise))
        explicit = {k: v for k, v in self._options.items() if k in changes}
        return dataclasses.replace(self.parameters, **{**changes, **explicit})

    def _start_episode(self, obs: Observation) -> None:
        self.episode_parameters = self.parameters_for(target_speed_of(obs))
        self._episode_started = True

    def desired_velocity(self, obs: Observation) -> np.ndarray:
        """(3,) world velocity [m/s] the field asks for."""
        if not self._episode_started:
            self._start_episode(obs)
        p = self.episode_parameters
        position = np.asarray(obs["position"], dtype=np.float64)
        to_goal = np.asarray(obs["goal"], dtype=np.float64) - position
        distance = float(np.linalg.norm(to_goal))
        speed = min(p.cruise_speed, p.max_speed)
        if distance > 1e-9:
            attraction = to_goal / distance * speed * min(1.0, distance / p.arrival_distance)
        else:
            attraction = np.zeros(3)
        self._ignored = 0
        repulsion, closest = self._repulsion(obs, position, to_goal)
        desired = attraction + repulsion
        if p.slowdown_distance > 0:
            speed *= min(1.0, max(p.slowdown_floor, closest / p.slowdown_distance))
        free = self._free_ahead(obs, position) if self.safe_speed else math.inf
        if math.isfinite(free):
            # The pull toward the goal slows to the safe speed; the push away from the
            # trunks does not (capping it too would steer the vehicle less, not slower).
            estimate = self.observer.estimate if self.estimate_disturbance else np.zeros(3)
            safe = self.stopping.safe_speed(free, float(np.hypot(*estimate[:2])))
            pull = float(np.linalg.norm(attraction))
            if pull > safe:
                desired = desired - attraction * (1.0 - safe / pull)
        norm = float(np.linalg.norm(desired))
        if norm > speed:
            desired *= speed / norm
        self.diagnostics = {
            "attraction": attraction,
            "repulsion": repulsion,
            "desired_velocity": desired,
            "ignored_returns": self._ignored,
            "free_distance": free,
        }
        return desired

    def _free_ahead(self, obs: Observation, position: np.ndarray) -> float:
        """How far ahead [m], along the horizontal velocity, the vehicle has seen free
        space in this scan (inf when all but still): to the nearest (persistent, not
        ground) return in the corridor of half-width radius + ``corridor_margin`` around
        the line of travel, and at most :data:`~planners.stopping.TRUSTED_RANGE`, the
        range an empty beam is trusted to; less the vehicle radius."""
        velocity = np.asarray(obs["velocity"], dtype=np.float64)[:2]
        speed = float(np.linalg.norm(velocity))
        if speed < 0.1:
            return math.inf
        heading = velocity / speed
        seen = min(TRUSTED_RANGE, self.spec.lidar.max_range)
        points = self._returns
        if len(points):
            offset = points[:, :2] - position[:2]
            along = offset @ heading
            across = np.abs(offset @ np.array([-heading[1], heading[0]]))
            width = self.spec.radius + self.episode_parameters.corridor_margin
            ahead = (along > 0.0) & (across < width)
            if ahead.any():
                seen = min(seen, float(along[ahead].min()))
        return seen - self.spec.radius

    def _repulsion(
        self, obs: Observation, position: np.ndarray, to_goal: np.ndarray
    ) -> tuple[np.ndarray, float]:
        """(3,) repulsive velocity [m/s] and the nearest return's distance from the vehicle
        surface [m] (inf without returns)."""
        p = self.episode_parameters
        hits = np.asarray(obs["hits"]) > 0.5
        self._returns = np.zeros((0, 3))
        if not np.any(hits):
            self._previous_returns = np.zeros((0, 3))
            return np.zeros(3), math.inf
        rotation = rotation_from_quaternion(obs["attitude"])
        points = np.asarray(obs["points"], dtype=np.float64)[hits] @ rotation.T + position
        points = points[points[:, 2] >= self.spec.flight_volume_low[2] + p.ground_margin]
        if len(points) == 0:
            self._previous_returns = np.zeros((0, 3))
            return np.zeros(3), math.inf
        away = position - points
        centre_distance = np.linalg.norm(away, axis=1)
        rho = np.maximum(centre_distance - self.spec.radius, p.min_distance)
        if p.persistence_distance > 0:
            points, away, centre_distance, rho = self._persistent(
                points, away, centre_distance, rho
            )
            if len(rho) == 0:
                return np.zeros(3), math.inf
        self._returns = points
        closest = float(rho.min())
        near = rho < p.influence_distance
        if not np.any(near):
            return np.zeros(3), closest
        rho = rho[near]
        unit = away[near] / np.maximum(centre_distance[near], 1e-9)[:, None]
        magnitude = p.repulsion_gain * (1.0 / rho - 1.0 / p.influence_distance) / rho**2
        if self.repulsion == "sectors":
            # Each azimuth sector around the vehicle pushes once, by its nearest return:
            # a thin branch hit by one ring then pushes as hard as a trunk hit by all.
            bearing = np.arctan2(-unit[:, 1], -unit[:, 0]) % (2.0 * math.pi)
            sector = np.floor(bearing / (2.0 * math.pi) * self._sectors).astype(np.int64)
            order = np.lexsort((-magnitude, sector))
            _, first = np.unique(sector[order], return_index=True)
            keep = order[first]
            radial = (magnitude[keep, None] * unit[keep]).sum(axis=0)
        else:
            radial = (magnitude[:, None] * unit).sum(axis=0) / self._channels
        # Vortex: the radial push turned by 90 degrees about z, toward the goal's side.
        tangent = np.array([-radial[1], radial[0], 0.0])
        if float(np.dot(tangent, to_goal)) < 0:
            tangent = -tangent
        return radial + p.vortex_gain * tangent, closest

    def _persistent(
        self, points: np.ndarray, away: np.ndarray, centre: np.ndarray, rho: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The returns (and their away vectors, centre and surface distances) that may act:
        those beyond the field's reach, and those within it that the previous scan had a
        return near (``persistence_distance``). Keeps this scan's near returns for the
        next. Only returns within reach are compared, so it costs a few hundred distances.
        """
        p = self.episode_parameters
        reach = max(p.influence_distance, p.slowdown_distance)
        near = rho < reach
        # Kept for the next scan: a margin for the vehicle's motion over one period.
        keep = rho < reach + p.max_speed * self.spec.control_period + p.persistence_distance
        previous, self._previous_returns = self._previous_returns, points[keep]
        self._ignored = 0
        if previous is None or not np.any(near):
            return points, away, centre, rho
        candidates = np.flatnonzero(near)
        if len(previous):
            gaps = np.linalg.norm(points[candidates, None, :] - previous[None, :, :], axis=2)
            persistent = gaps.min(axis=1) <= p.persistence_distance
        else:
            persistent = np.zeros(len(candidates), dtype=bool)
        mask = ~near
        mask[candidates[persistent]] = True
        self._ignored = int((~persistent).sum())
        return points[mask], away[mask], centre[mask], rho[mask]

    def act(self, obs: Observation) -> np.ndarray:
        if self._yaw is None:
            self._yaw = yaw_from_quaternion(obs["attitude"])
        disturbance = self.observer.update(obs) if self.estimate_disturbance else None
        if self.blind_sector_yaw:
            blind = self.blind_sector.update(obs)
            to_goal = np.asarray(obs["goal"], dtype=np.float64) - obs["position"]
            heading = math.atan2(to_goal[1], to_goal[0])
            self._yaw = yaw_to_see_ahead(blind, self._yaw, heading)
        desired = self.desired_velocity(obs)
        p = self.episode_parameters
        velocity = np.asarray(obs["velocity"], dtype=np.float64)
        stiffen = 1.0
        if disturbance is not None and p.disturbance_reference > 0:
            share = min(1.0, float(np.linalg.norm(disturbance)) / p.disturbance_reference)
            stiffen += (p.disturbed_gain_scale - 1.0) * share
        acceleration = stiffen * p.velocity_gain * (desired - velocity)
        norm = float(np.linalg.norm(acceleration))
        limit = stiffen * p.max_acceleration
        if norm > limit:
            acceleration *= limit / norm
        command = self.controller.command_for_acceleration(
            obs, acceleration, self._yaw, disturbance
        )
        action = command_to_action(command, self.spec.vehicle)
        self.observer.record(action)
        self.diagnostics["disturbance"] = self.observer.estimate.copy()
        return action
