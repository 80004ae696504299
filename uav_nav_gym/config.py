"""Frozen, validated configuration of the forest, the vehicle, the lidar, the reward and the env.

Every dataclass checks itself in ``__post_init__`` and raises ``ValueError`` naming the
field, the value it got and what would be valid. Presets are built by :func:`preset`.

Frames and units: the world frame is x forward along the course, y left, z up, metres.
The forest occupies ``0 <= x <= length``, ``-width/2 <= y <= width/2``; the start lies
``start_offset`` before it (x < 0) and the goal ``start_offset`` after it.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Literal

PresetName = Literal["default", "sparse", "dense", "paper", "forest3d"]
MAX_TARGET_SPEED = 5.0
"""Upper bound of a commanded cruise speed [m/s] (and of ``obs["target_speed"]``)."""
PRESET_NAMES: tuple[str, ...] = ("default", "sparse", "dense", "paper")
"""The presets of the 2D world (``UAVForest-v0``), flown by every suite but ``forest3d``."""
PRESET_NAMES_3D: tuple[str, ...] = ("forest3d",)
"""The presets of the 3D world (``UAVForest3D-v0``), flown by the ``forest3d`` suite."""
WorldName = Literal["forest", "forest3d"]
MAX_PHYSICS_RATE = 10_000.0
"""Upper bound of ``EnvConfig.physics_rate`` [Hz] (1,000 RK4 substeps per 0.1 s step)."""


def _require(condition: bool, field_name: str, got: object, expected: str) -> None:
    if not condition:
        raise ValueError(f"{field_name}={got!r} is invalid: expected {expected}.")


def _is_number(value: object) -> bool:
    """Whether ``value`` is a finite real number: an int, a float or a numpy scalar, but
    not a bool, a string, NaN or an infinity (checked first, so that the comparisons that
    follow it in a condition never raise ``TypeError``)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def _is_integer(value: object) -> bool:
    """Whether ``value`` is an integer (an int or a numpy integer, not a bool or a float)."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_triple_within(value: object, high: float) -> bool:
    """Whether ``value`` is a tuple of three finite numbers in [0, ``high``]."""
    return (
        isinstance(value, tuple)
        and len(value) == 3
        and all(_is_number(v) and 0 <= v <= high for v in value)
    )


def _require_range(pair: object, field_name: str, low: float = 0.0) -> None:
    _require(
        isinstance(pair, (tuple, list))
        and len(pair) == 2
        and all(_is_number(v) for v in pair)
        and low < pair[0] <= pair[1],
        field_name,
        pair,
        f"a (min, max) pair of finite numbers with {low} < min <= max",
    )


Severity = float | tuple[float, float]
"""A robustness option's severity: a fixed number, or a (low, high) range from which each
episode draws one value uniformly from ``env.np_random`` at reset (``low == high`` draws
nothing and flies ``low``, like a fixed number). See :mod:`uav_nav_gym.randomization`."""


def severity_range(value: Severity) -> tuple[float, float]:
    """(low, high) of a :data:`Severity`; ``low == high`` for a fixed number."""
    if isinstance(value, tuple):
        return (float(value[0]), float(value[1]))
    return (float(value), float(value))


def _validate_severity(
    value: object,
    field_name: str,
    inside: Callable[[float], bool],
    values: str,
    note: str = "0 is off",
) -> None:
    """Check a :data:`Severity`: a number for which ``inside`` holds (``values`` says which,
    in words), or a (low, high) tuple of two such numbers with low <= high."""

    def valid(v: object) -> bool:
        return _is_number(v) and inside(v)  # type: ignore[arg-type]

    if isinstance(value, tuple):
        ok = len(value) == 2 and all(valid(v) for v in value) and value[0] <= value[1]
    else:
        ok = valid(value)
    _require(
        ok,
        field_name,
        value,
        f"{values}, or a (low, high) tuple of two such values with low <= high, to draw "
        f"one uniformly per episode; {note}",
    )


def _validate_probability(value: object, field_name: str = "probability") -> None:
    _require(
        _is_number(value) and 0 <= value <= 1,
        field_name,
        value,
        "a chance in [0, 1] that an episode has this option (1: every episode, nothing "
        "drawn; below 1 one uniform is drawn at reset)",
    )


def _validate_target_speed(value: object) -> None:
    _validate_severity(
        value,
        "target_speed",
        lambda v: 0 < v <= MAX_TARGET_SPEED,
        f"a speed in (0, {MAX_TARGET_SPEED:g}] m/s",
        note="1.0 is the paper's v_ref",
    )


@dataclass(frozen=True)
class ForestConfig:
    """How a forest is generated from a seed.

    Attributes:
        length: x extent of the forest between start and goal [m].
        width: y extent of the forest [m]; the flight volume has the same width.
        density: trees per square metre of forest area [1/m^2]; 0 gives an empty forest.
        radius_range: (min, max) trunk radius [m], drawn uniformly.
        height_range: (min, max) trunk height [m], drawn uniformly; trees lower than the
            ceiling can be flown over.
        min_gap: minimum free distance between two trunk surfaces [m].
        clear_radius: no trunk surface comes closer than this to the start or goal [m].
        start_offset: distance of start and goal outside the forest along x [m].
        altitude: start and goal height above ground [m].
        lateral_spread: start and goal y are drawn uniformly in +-lateral_spread [m].
        fixed_seed: if set, the forest, start and goal come from this seed whatever the
            reset seed (the ``paper`` preset flies one fixed forest).
        max_attempts: regenerations allowed before giving up on a traversable forest.
    """

    length: float = 30.0
    width: float = 16.0
    density: float = 0.1
    radius_range: tuple[float, float] = (0.15, 0.4)
    height_range: tuple[float, float] = (2.0, 8.0)
    min_gap: float = 0.9
    clear_radius: float = 1.5
    start_offset: float = 1.0
    altitude: float = 1.5
    lateral_spread: float = 3.0
    fixed_seed: int | None = None
    max_attempts: int = 50

    def __post_init__(self) -> None:
        for name in ("length", "width"):
            value = getattr(self, name)
            _require(_is_number(value) and value > 0, name, value, "a finite number > 0 m")
        _require(
            _is_number(self.density) and 0 <= self.density <= 1.0,
            "density",
            self.density,
            "trees per m^2 in [0, 1] (the presets use 0.05 to 0.2)",
        )
        _require_range(self.radius_range, "radius_range")
        _require_range(self.height_range, "height_range")
        for name in ("min_gap", "clear_radius", "start_offset"):
            value = getattr(self, name)
            _require(_is_number(value) and value >= 0, name, value, "a finite number >= 0 m")
        _require(
            _is_number(self.altitude) and self.altitude > 0,
            "altitude",
            self.altitude,
            "a finite height > 0 m",
        )
        _require(
            _is_number(self.lateral_spread) and 0 <= self.lateral_spread < self.width / 2,
            "lateral_spread",
            self.lateral_spread,
            f"a finite value in [0, width/2 = {self.width / 2}) m",
        )
        _require(
            self.fixed_seed is None or (_is_integer(self.fixed_seed) and self.fixed_seed >= 0),
            "fixed_seed",
            self.fixed_seed,
            "None or an integer >= 0 (a numpy seed)",
        )
        _require(
            _is_integer(self.max_attempts) and self.max_attempts >= 1,
            "max_attempts",
            self.max_attempts,
            "an integer >= 1",
        )


def _require_within(pair: object, field_name: str, low: float, high: float, unit: str) -> None:
    """A (min, max) pair of finite numbers with ``low <= min <= max <= high``."""
    _require(
        isinstance(pair, (tuple, list))
        and len(pair) == 2
        and all(_is_number(v) for v in pair)
        and low <= pair[0] <= pair[1] <= high,
        field_name,
        pair,
        f"a (min, max) pair with {low:g} <= min <= max <= {high:g} {unit}",
    )


@dataclass(frozen=True)
class Forest3DConfig:
    """How a 3D forest (:func:`uav_nav_gym.world3d.generate_forest3d`) is drawn from a seed.

    World frame (x along the course, y left, z up), metres, radians. The forest covers
    ``0 <= x <= length``, ``|y| <= width / 2``; start and goal lie ``start_offset`` before
    and after it at ``altitude`` above the local terrain; the flight volume reaches
    ``end_margin`` beyond them along x, spans the forest's width and rises from ``z = 0``
    (the terrain's lowest point) to ``ceiling``. Ranges are (min, max) drawn uniformly.

    Attributes:
        length, width: the forest's x and y extent [m].
        ceiling: top of the flight volume, world z [m].
        start_offset: start and goal distance outside the forest along x [m].
        end_margin: the flight volume extends this far beyond start and goal along x [m].
        altitude: start and goal height above the terrain under them [m].
        lateral_spread: start and goal y drawn in +-lateral_spread [m].
        clear_radius: every shape keeps this far from start and goal [m] (shapes closer
            are dropped).
        density: trunks per square metre of forest [1/m^2]; the clutter scales with it.
        min_gap: least distance between two trunk surfaces at their bases [m].
        trunk_radius_range: trunk (capsule) radius [m].
        trunk_height_range: trunk axis length from its base on the terrain [m]; trunks
            shorter than the ceiling can be overflown.
        max_lean: the trunk axis leans U(0, max_lean) from vertical, towards a uniform
            azimuth [rad] (< pi/4).
        clutter: the share of 3D obstacles, in [0, 1]: every slot below (branches, limbs,
            canopy spheres per trunk; bushes, logs per trunk) is filled with this
            chance; 0 is a forest of leaning trunks on terrain only.
        branches_per_tree: branch slots per trunk.
        branch_radius_range, branch_length_range: branch capsule radius and length [m].
        branch_height_range: where a branch leaves the trunk axis, as the distance along
            the axis from the base [m] (clipped to the trunk's length).
        branch_pitch_range: branch elevation above the horizontal [rad].
        limbs_per_tree: hanging-limb slots per trunk: a capsule of branch radius from the
            trunk axis down and out to a tip in the flight band.
        limb_tip_range: a limb tip's height above its trunk's base [m].
        limb_drop_range: how far the limb falls from its attachment to its tip [m].
        limb_reach_range: the limb's horizontal reach from the trunk axis [m].
        canopy_per_tree: canopy-sphere slots per trunk (a sphere is kept only where its
            underside lies below the trunk's top, so short trunks carry none).
        canopy_radius_range: canopy sphere radius [m].
        canopy_underside_range: the sphere's lowest point above the trunk's base [m].
        canopy_spread: canopy centres lie within this horizontal distance of the trunk's
            top [m].
        bushes_per_tree: bush slots per trunk (their number is rounded).
        bush_radius_range: bush sphere radius [m]; a bush's centre lies U(0, radius)
            above the terrain under it.
        logs_per_tree: fallen-log slots per trunk (rounded).
        log_radius_range, log_length_range: log capsule radius and axis length [m].
        log_raise_range: one end's axis rests ``radius`` above the terrain, the other
            ``radius + raise`` [m].
        terrain_cell: heightfield cell size [m].
        terrain_amplitude_range: the terrain's peak-to-peak height, drawn per forest [m];
            its lowest vertex is at z = 0.
        terrain_roughness: fBm gain from one octave to the next, in [0.1, 0.9] (higher:
            rougher).
        terrain_wavelength: the coarsest octave's wavelength [m] (four octaves).
        vehicle_radius: the vehicle's bounding radius [m].
        route_margin: clearance beyond ``vehicle_radius`` the guaranteed route keeps [m].
        route_resolution: voxel size of the route check [m], in [0.05, 0.3].
        max_attempts: forests drawn before giving up on one with a route.
    """

    length: float = 30.0
    width: float = 12.0
    ceiling: float = 5.0
    start_offset: float = 1.0
    end_margin: float = 3.0
    altitude: float = 1.5
    lateral_spread: float = 3.0
    clear_radius: float = 1.5
    density: float = 0.11
    min_gap: float = 0.6
    trunk_radius_range: tuple[float, float] = (0.10, 0.40)
    trunk_height_range: tuple[float, float] = (2.0, 8.0)
    max_lean: float = math.radians(15.0)
    clutter: float = 0.9
    branches_per_tree: int = 6
    branch_radius_range: tuple[float, float] = (0.03, 0.08)
    branch_length_range: tuple[float, float] = (0.8, 2.5)
    branch_height_range: tuple[float, float] = (1.0, 4.5)
    branch_pitch_range: tuple[float, float] = (math.radians(-10.0), math.radians(40.0))
    limbs_per_tree: int = 6
    limb_tip_range: tuple[float, float] = (1.0, 2.2)
    limb_drop_range: tuple[float, float] = (0.5, 1.5)
    limb_reach_range: tuple[float, float] = (0.8, 2.0)
    canopy_per_tree: int = 3
    canopy_radius_range: tuple[float, float] = (0.8, 2.0)
    canopy_underside_range: tuple[float, float] = (3.0, 4.5)
    canopy_spread: float = 1.0
    bushes_per_tree: float = 3.0
    bush_radius_range: tuple[float, float] = (0.3, 0.8)
    logs_per_tree: float = 1.0
    log_radius_range: tuple[float, float] = (0.12, 0.35)
    log_length_range: tuple[float, float] = (2.0, 6.0)
    log_raise_range: tuple[float, float] = (0.0, 1.2)
    terrain_cell: float = 0.25
    terrain_amplitude_range: tuple[float, float] = (0.0, 1.0)
    terrain_roughness: float = 0.5
    terrain_wavelength: float = 8.0
    vehicle_radius: float = 0.25
    route_margin: float = 0.05
    route_resolution: float = 0.15
    max_attempts: int = 20

    def __post_init__(self) -> None:
        positive = ("length", "width", "ceiling", "altitude", "terrain_cell", "vehicle_radius")
        for name in (*positive, "terrain_wavelength"):
            value = getattr(self, name)
            _require(_is_number(value) and value > 0, name, value, "a finite number > 0 m")
        non_negative = ("start_offset", "end_margin", "clear_radius", "min_gap")
        for name in (*non_negative, "canopy_spread", "route_margin"):
            value = getattr(self, name)
            _require(_is_number(value) and value >= 0, name, value, "a finite number >= 0 m")
        _require_within(self.terrain_amplitude_range, "terrain_amplitude_range", 0.0, 2.0, "m")
        lowest = self.terrain_amplitude_range[1] + self.altitude + self.vehicle_radius
        _require(
            self.ceiling > lowest + self.route_margin,
            "ceiling",
            self.ceiling,
            f"a height above the highest start: terrain_amplitude_range max + altitude + "
            f"vehicle_radius + route_margin = {lowest + self.route_margin:g} m",
        )
        _require(
            _is_number(self.density) and 0 <= self.density <= 0.5,
            "density",
            self.density,
            "trunks per m^2 in [0, 0.5] (0.04 to 0.12 is a forest one can fly)",
        )
        _require(
            _is_number(self.clutter) and 0 <= self.clutter <= 1,
            "clutter",
            self.clutter,
            "a share in [0, 1] (0: trunks only; each 3D-obstacle slot is filled with it)",
        )
        _require(
            _is_number(self.max_lean) and 0 <= self.max_lean < math.pi / 4,
            "max_lean",
            self.max_lean,
            "an angle in [0, pi/4) rad (math.radians(15) leans trunks up to 15 degrees)",
        )
        _require(
            _is_number(self.lateral_spread) and 0 <= self.lateral_spread < self.width / 2,
            "lateral_spread",
            self.lateral_spread,
            f"a finite value in [0, width/2 = {self.width / 2:g}) m",
        )
        for name in ("branches_per_tree", "limbs_per_tree", "canopy_per_tree", "max_attempts"):
            value = getattr(self, name)
            low = 1 if name == "max_attempts" else 0
            _require(_is_integer(value) and value >= low, name, value, f"an integer >= {low}")
        for name in ("bushes_per_tree", "logs_per_tree"):
            value = getattr(self, name)
            _require(_is_number(value) and value >= 0, name, value, "a finite number >= 0")
        for name in (
            "trunk_radius_range",
            "trunk_height_range",
            "branch_radius_range",
            "branch_length_range",
            "limb_drop_range",
            "limb_reach_range",
            "canopy_radius_range",
            "bush_radius_range",
            "log_radius_range",
            "log_length_range",
        ):
            _require_range(getattr(self, name), name)
        for name in ("branch_height_range", "limb_tip_range", "canopy_underside_range"):
            _require_within(getattr(self, name), name, 0.0, self.ceiling, "m (up to the ceiling)")
        _require_within(self.log_raise_range, "log_raise_range", 0.0, self.ceiling, "m")
        half = math.pi / 2
        _require_within(self.branch_pitch_range, "branch_pitch_range", -half, half, "rad")
        longest = self.log_length_range[1]
        _require(
            longest <= min(self.length, self.width) / 2,
            "log_length_range",
            self.log_length_range,
            f"a longest log <= min(length, width) / 2 = {min(self.length, self.width) / 2:g} m "
            "(a log lies inside the forest)",
        )
        _require(
            _is_number(self.terrain_roughness) and 0.1 <= self.terrain_roughness <= 0.9,
            "terrain_roughness",
            self.terrain_roughness,
            "an fBm gain in [0.1, 0.9] (0.5 is classic fBm)",
        )
        _require(
            _is_number(self.route_resolution) and 0.05 <= self.route_resolution <= 0.3,
            "route_resolution",
            self.route_resolution,
            "a voxel size in [0.05, 0.3] m (finer is slower: 8x the voxels per halving)",
        )
        needed = self.vehicle_radius + self.route_margin + self.route_resolution * 1.5
        _require(
            self.clear_radius >= needed,
            "clear_radius",
            self.clear_radius,
            f">= vehicle_radius + route_margin + 1.5 route_resolution = {needed:g} m (start "
            "and goal must be free at the inflated radius on the voxel grid)",
        )
        _require(
            self.altitude >= needed,
            "altitude",
            self.altitude,
            f">= vehicle_radius + route_margin + 1.5 route_resolution = {needed:g} m above "
            "the terrain (start and goal must be free of it on the voxel grid)",
        )

    @property
    def flight_volume(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(lower, upper) corners of the flight volume, world frame [m]: ``end_margin``
        beyond start and goal along x, the forest's width, z from 0 (the terrain's lowest
        point) to ``ceiling``."""
        reach = self.start_offset + self.end_margin
        half = self.width / 2
        return (-reach, -half, 0.0), (self.length + reach, half, self.ceiling)


@dataclass(frozen=True)
class VehicleConfig:
    """The quadrotor, eq. (1) of Bui et al. 2024.

    Attributes:
        mass: [kg].
        gravity: [m/s^2].
        drag: diagonal of D, body-frame quadratic drag coefficients [1/m] so that the
            drag acceleration is ``-R D R^T v |v|``.
        radius: the vehicle's bounding radius for collisions [m] (size 0.5 m -> 0.25).
        max_thrust: collective thrust at action +1 [N]; action 0 is m*g, action -1 is
            ``2 m g - max_thrust`` (the map is linear and symmetric about hover).
        max_tilt: roll/pitch command at action +-1 [rad].
        max_yaw_rate: yaw-rate command at action +-1 [rad/s].
        attitude_time_constant: first-order lag of roll and pitch to their commands [s].
    """

    mass: float = 1.0
    gravity: float = 9.81
    drag: tuple[float, float, float] = (0.5, 0.5, 0.5)
    radius: float = 0.25
    max_thrust: float = 19.62
    max_tilt: float = math.radians(35.0)
    max_yaw_rate: float = 1.5
    attitude_time_constant: float = 0.05

    def __post_init__(self) -> None:
        _require(_is_number(self.mass) and self.mass > 0, "mass", self.mass, "a finite mass > 0 kg")
        _require(
            _is_number(self.gravity) and self.gravity > 0,
            "gravity",
            self.gravity,
            "a finite value > 0 m/s^2",
        )
        _require(
            isinstance(self.drag, (tuple, list))
            and len(self.drag) == 3
            and all(_is_number(d) and d >= 0 for d in self.drag),
            "drag",
            self.drag,
            "three finite coefficients >= 0 [1/m]",
        )
        _require(
            _is_number(self.radius) and self.radius > 0,
            "radius",
            self.radius,
            "a finite radius > 0 m",
        )
        hover = self.mass * self.gravity
        _require(
            _is_number(self.max_thrust) and hover < self.max_thrust <= 2 * hover,
            "max_thrust",
            self.max_thrust,
            f"a thrust in (m g, 2 m g] = ({hover:.3f}, {2 * hover:.3f}] N",
        )
        _require(
            _is_number(self.max_tilt) and 0 < self.max_tilt < math.pi / 2,
            "max_tilt",
            self.max_tilt,
            "an angle in (0, pi/2) rad",
        )
        _require(
            _is_number(self.max_yaw_rate) and self.max_yaw_rate > 0,
            "max_yaw_rate",
            self.max_yaw_rate,
            "a finite rate > 0 rad/s",
        )
        _require(
            _is_number(self.attitude_time_constant) and self.attitude_time_constant > 0,
            "attitude_time_constant",
            self.attitude_time_constant,
            "a finite time constant > 0 s",
        )

    @property
    def hover_thrust(self) -> float:
        """m * g [N]."""
        return self.mass * self.gravity

    @property
    def min_thrust(self) -> float:
        """Collective thrust at action -1 [N]."""
        return 2 * self.hover_thrust - self.max_thrust


@dataclass(frozen=True)
class LidarConfig:
    """A spinning 3D lidar mounted at the vehicle's centre, body frame.

    Beam ``i = channel * azimuth_bins + bin`` has elevation
    ``linspace(-fov, +fov, channels)[channel]`` and azimuth ``2 pi bin / azimuth_bins``
    (0 = body x, counter-clockwise about body z).

    Attributes:
        channels: number of elevation rings.
        elevation_fov: half vertical field of view [rad] (+-15 degrees by default).
        azimuth_bins: beams per ring.
        max_range: sensing range [m]; rays with no return report a point at this range.
        range_noise_std: standard deviation of Gaussian range noise [m] (0 = off).
        dropout: probability that a return is lost (0 = off).
    """

    channels: int = 16
    elevation_fov: float = math.radians(15.0)
    azimuth_bins: int = 90
    max_range: float = 3.0
    range_noise_std: float = 0.0
    dropout: float = 0.0

    def __post_init__(self) -> None:
        for name in ("channels", "azimuth_bins"):
            value = getattr(self, name)
            _require(_is_integer(value) and value >= 1, name, value, "an integer >= 1")
        _require(
            _is_number(self.elevation_fov) and 0 <= self.elevation_fov < math.pi / 2,
            "elevation_fov",
            self.elevation_fov,
            "an angle in [0, pi/2) rad",
        )
        _require(
            _is_number(self.max_range) and self.max_range > 0,
            "max_range",
            self.max_range,
            "a finite range > 0 m",
        )
        _require(
            _is_number(self.range_noise_std) and self.range_noise_std >= 0,
            "range_noise_std",
            self.range_noise_std,
            "a finite value >= 0 m",
        )
        _require(
            _is_number(self.dropout) and 0 <= self.dropout < 1,
            "dropout",
            self.dropout,
            "a probability in [0, 1)",
        )

    @property
    def num_rays(self) -> int:
        """channels * azimuth_bins."""
        return self.channels * self.azimuth_bins


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the named reward terms (see :mod:`uav_nav_gym.rewards`).

    Attributes:
        progress: per metre of distance to the goal gained in a step.
        success: bonus on reaching the goal.
        collision: penalty (a positive number, subtracted) on collision or leaving the volume.
        control_effort: penalty per unit of squared normalised action.
        proximity: penalty per step at zero clearance, falling linearly to 0 at
            ``proximity_distance``.
        proximity_distance: clearance below which the proximity penalty acts [m].
        time: penalty per step (encourages finishing).
        speed: penalty per metre of speed mismatch, ``| |v| - v_c | * control_period``
            (see :mod:`uav_nav_gym.rewards`). Above ``progress`` (1), flying faster than
            commanded loses more than the progress it gains; the default 2 keeps that true
            with the success bonus's discounting, and the PPO trained with it holds the
            commanded speed (its model card).
        energy: penalty per m/s^2 of the step's rotor acceleration beyond hovering, the
            step's share of the paper's energy metric (0: off, the default).
        action_rate: penalty per unit of squared change of the normalised action between
            two steps, ``|a_t - a_(t-1)|^2`` (the first step against action 0, hover),
            against jerky flight (0: off, the default; see :mod:`uav_nav_gym.rewards`).
    """

    progress: float = 1.0
    success: float = 10.0
    collision: float = 10.0
    control_effort: float = 0.01
    proximity: float = 0.1
    proximity_distance: float = 0.5
    time: float = 0.0
    speed: float = 2.0
    energy: float = 0.0
    action_rate: float = 0.0

    def __post_init__(self) -> None:
        for name in (
            "progress", "success", "collision", "control_effort", "proximity", "time", "speed",
            "energy", "action_rate",
        ):  # fmt: skip
            value = getattr(self, name)
            _require(_is_number(value) and value >= 0, name, value, "a finite weight >= 0")
        _require(
            _is_number(self.proximity_distance) and self.proximity_distance > 0,
            "proximity_distance",
            self.proximity_distance,
            "a finite distance > 0 m",
        )


MAX_WIND_SPEED = 15.0
"""Upper bound of a configured mean wind speed [m/s] (the vehicle's airspeed limit at full
tilt is about 3.7 m/s with the default drag, so stronger winds cannot be flown against)."""
MAX_GUST_STD = 5.0
"""Upper bound of a gust component's standard deviation [m/s]."""
MAX_GUST_FRACTION = 1.0
"""Upper bound of ``WindConfig.gust_fraction`` (a gust as strong as the mean wind)."""


@dataclass(frozen=True)
class WindConfig:
    """Wind at the vehicle, world frame [m/s]; not observed (off by default).

    The wind is ``w(t) = mean + gust(t)``. The episode's mean is ``mean``, or, when
    ``speed_range`` is set, a horizontal vector whose speed is drawn uniformly from
    ``speed_range`` and whose direction is drawn uniformly in [0, 2 pi) at reset. Each
    component of the gust is an independent Ornstein-Uhlenbeck process with stationary
    standard deviation ``gust_std[i]`` and correlation time ``gust_time_constant``, sampled
    exactly at the physics substep ``dt`` (``g <- a g + sigma sqrt(1 - a^2) n``,
    ``a = exp(-dt / gust_time_constant)``, ``n ~ N(0, 1)``) and held over each RK4
    substep; the first gust of an episode is drawn from the stationary distribution. The
    episode's ``sigma`` per world axis is ``gust_std + gust_fraction * |mean|``: gusts that
    scale with the episode's drawn mean speed (the ``robust`` suite's wind conditions use
    gusts of 25% / 25% / 12.5% of the mean). All draws come from ``env.np_random``;
    nothing is drawn when the wind is off. The drag acts on the air-relative velocity:
    ``-R D R^T (v - w) |v - w|``.

    With ``probability`` below 1, one uniform ``u`` is drawn at reset before the wind's
    own draws, and the episode has wind only if ``u < probability``; otherwise it is
    flown in still air and draws nothing else for the wind.

    Attributes:
        mean: fixed mean wind (3,) [m/s], world frame; used when ``speed_range`` is None.
        speed_range: (low, high) horizontal mean wind speed [m/s] with a random direction
            per episode, or None for the fixed ``mean`` (always drawn, even for low ==
            high, as since issue 14).
        gust_std: (3,) stationary standard deviation of the gust per world axis [m/s].
        gust_fraction: (3,) gust standard deviation per world axis added per m/s of the
            episode's mean wind speed, each in [0, 1] (0: off, the default).
        gust_time_constant: correlation time of the gusts [s].
        probability: chance in [0, 1] that an episode has this wind (1: every episode).
    """

    mean: tuple[float, float, float] = (0.0, 0.0, 0.0)
    speed_range: tuple[float, float] | None = None
    gust_std: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_time_constant: float = 1.0
    gust_fraction: tuple[float, float, float] = (0.0, 0.0, 0.0)
    probability: float = 1.0

    def __post_init__(self) -> None:
        _require(
            isinstance(self.mean, tuple)
            and len(self.mean) == 3
            and all(_is_number(v) for v in self.mean)
            and math.hypot(*self.mean) <= MAX_WIND_SPEED,
            "mean",
            self.mean,
            f"a tuple of three finite components [m/s] with norm <= {MAX_WIND_SPEED}",
        )
        if self.speed_range is not None:
            _require(
                isinstance(self.speed_range, tuple)
                and len(self.speed_range) == 2
                and all(_is_number(v) for v in self.speed_range)
                and 0 <= self.speed_range[0] <= self.speed_range[1] <= MAX_WIND_SPEED,
                "speed_range",
                self.speed_range,
                f"None or a (low, high) pair with 0 <= low <= high <= {MAX_WIND_SPEED} m/s",
            )
            _require(
                not any(self.mean),
                "mean",
                self.mean,
                "(0, 0, 0) when wind.speed_range is set (give one of the two)",
            )
        _require(
            _is_triple_within(self.gust_std, MAX_GUST_STD),
            "gust_std",
            self.gust_std,
            f"a tuple of three standard deviations in [0, {MAX_GUST_STD}] m/s",
        )
        _require(
            _is_number(self.gust_time_constant) and self.gust_time_constant > 0,
            "gust_time_constant",
            self.gust_time_constant,
            "a finite correlation time > 0 s",
        )
        _require(
            _is_triple_within(self.gust_fraction, MAX_GUST_FRACTION),
            "gust_fraction",
            self.gust_fraction,
            f"a tuple of three fractions of the mean wind speed in [0, {MAX_GUST_FRACTION:g}] "
            "(0.25 is a gust std of a quarter of the mean)",
        )
        strongest = self.max_speed
        _require(
            all(
                s + f * strongest <= MAX_GUST_STD
                for s, f in zip(self.gust_std, self.gust_fraction, strict=True)
            ),
            "gust_fraction",
            self.gust_fraction,
            f"fractions for which gust_std + gust_fraction * (the strongest mean wind, "
            f"{strongest:g} m/s) stays within {MAX_GUST_STD} m/s per axis; lower "
            "gust_fraction, gust_std or the wind speed",
        )
        _validate_probability(self.probability)

    @property
    def max_speed(self) -> float:
        """The strongest mean wind speed an episode can have [m/s]."""
        if self.speed_range is not None:
            return float(self.speed_range[1])
        return math.hypot(*self.mean)

    @property
    def gusty(self) -> bool:
        """True when any gust component is on (then every step draws from np_random)."""
        scaled = self.max_speed > 0 and any(v > 0 for v in self.gust_fraction)
        return scaled or any(v > 0 for v in self.gust_std)

    @property
    def enabled(self) -> bool:
        """True when there is any wind at all."""
        return self.speed_range is not None or any(self.mean) or self.gusty


@dataclass(frozen=True)
class SensorFaultConfig:
    """Lidar faults of an episode, on top of ``LidarConfig``'s range noise and dropout.

    Every fault is off by default; when all are off nothing is drawn from ``np_random``.
    The severities ``dead_sector``, ``clutter_probability``, ``range_noise_std`` and
    ``dropout`` are each a number or a (low, high) range drawn uniformly per episode
    (:data:`Severity`), like ``max_range_scale``. Applied to the noiseless scan in this
    order, then the range noise and dropout act on what is left:

    1. a lower maximum range: the episode's sensing range is ``max_range_scale`` (drawn
       uniformly from the pair at reset) times ``LidarConfig.max_range``; returns beyond
       it are lost;
    2. a dead sector: every beam (all channels) whose azimuth lies within
       ``dead_sector / 2`` of a centre drawn uniformly in [0, 2 pi) at reset never
       returns (a blocked window or a failed receiver);
    3. spurious short returns (rain, dust): in each scan ``k ~ Binomial(N, clutter_probability)``
       beams, chosen uniformly with replacement, see a return at a range drawn uniformly
       from ``clutter_range``, kept when it is nearer than the beam's reading (and the
       beam is alive and the range within the sensing range); the draws are made for
       blocks of scans at once (:class:`uav_nav_gym.sensors.LidarFaults`);
    4. extra range noise and dropout of the episode, on top of :class:`LidarConfig`'s (which
       a pilot knows from its spec; these it does not): the episode's noise standard
       deviation is ``hypot(LidarConfig.range_noise_std, range_noise_std)`` (independent
       Gaussians) and its dropout ``1 - (1 - LidarConfig.dropout) (1 - dropout)``
       (independent losses), applied as :class:`LidarConfig`'s are.

    At reset the episode's faults are drawn in this order: (with ``probability`` below 1)
    one uniform ``u``, and the episode has faults only if ``u < probability``, otherwise
    it draws nothing else for them and flies the nominal lidar; then the range scale (if
    its low < high), each severity given as a range with low < high (dead sector,
    clutter probability, range noise, dropout), and the dead sector's centre (if the
    dead sector can be wider than 0).

    A lost or dead beam reads as "no return" exactly like free space: hit 0, the point at
    the nominal ``LidarConfig.max_range`` along the beam, so a pilot cannot tell a fault
    from an empty view (the vehicle spec keeps the nominal lidar).

    Attributes:
        max_range_scale: (low, high) fraction of the nominal range, 0 < low <= high <= 1;
            (1.0, 1.0) is off.
        dead_sector: azimuth width of the dead sector [rad], in [0, 2 pi); 0 is off.
        clutter_probability: chance per beam per scan of a spurious return, in [0, 1).
        clutter_range: (low, high) range of a spurious return [m], 0 <= low <= high <=
            ``LidarConfig.max_range`` (checked by ``EnvConfig``).
        range_noise_std: the episode's extra Gaussian range noise [m], >= 0; 0 is off.
        dropout: the episode's extra chance that a return is lost, in [0, 1); 0 is off.
        probability: chance in [0, 1] that an episode has these faults (1: every episode).
    """

    max_range_scale: tuple[float, float] = (1.0, 1.0)
    dead_sector: float | tuple[float, float] = 0.0
    clutter_probability: float | tuple[float, float] = 0.0
    clutter_range: tuple[float, float] = (0.2, 1.0)
    range_noise_std: float | tuple[float, float] = 0.0
    dropout: float | tuple[float, float] = 0.0
    probability: float = 1.0

    def __post_init__(self) -> None:
        _require(
            isinstance(self.max_range_scale, tuple)
            and len(self.max_range_scale) == 2
            and all(_is_number(v) for v in self.max_range_scale)
            and 0 < self.max_range_scale[0] <= self.max_range_scale[1] <= 1,
            "max_range_scale",
            self.max_range_scale,
            "a (low, high) pair with 0 < low <= high <= 1; (1.0, 1.0) is off",
        )
        _validate_severity(
            self.dead_sector,
            "dead_sector",
            lambda v: 0 <= v < 2 * math.pi,
            "an azimuth width in [0, 2 pi) rad",
        )
        _validate_severity(
            self.clutter_probability,
            "clutter_probability",
            lambda v: 0 <= v < 1,
            "a probability in [0, 1)",
        )
        _require(
            isinstance(self.clutter_range, tuple)
            and len(self.clutter_range) == 2
            and all(_is_number(v) for v in self.clutter_range)
            and 0 <= self.clutter_range[0] <= self.clutter_range[1],
            "clutter_range",
            self.clutter_range,
            "a (low, high) pair of ranges with 0 <= low <= high [m]",
        )
        _validate_severity(
            self.range_noise_std,
            "range_noise_std",
            lambda v: v >= 0,
            "a finite standard deviation >= 0 m",
        )
        _validate_severity(self.dropout, "dropout", lambda v: 0 <= v < 1, "a probability in [0, 1)")
        _validate_probability(self.probability)

    @property
    def enabled(self) -> bool:
        """True when any fault can be on in an episode."""
        severities = (self.dead_sector, self.clutter_probability, self.range_noise_std,
                      self.dropout)  # fmt: skip
        return self.max_range_scale != (1.0, 1.0) or any(
            severity_range(v)[1] > 0 for v in severities
        )


MAX_MISMATCH = 0.5
"""Upper bound of a relative model-mismatch bound (+-50%)."""
MISMATCH_PARAMETERS: tuple[str, ...] = ("mass", "drag", "thrust", "attitude_time_constant")
"""The perturbed parameters of :class:`MismatchConfig`, in the order they are drawn."""


@dataclass(frozen=True)
class MismatchConfig:
    """Per-episode perturbation of the true vehicle against the nominal one (off by default).

    At reset, when any bound is non-zero, four numbers ``u ~ U(-1, 1)`` are drawn from
    ``env.np_random`` (mass, drag, thrust, attitude time constant, in that order) and the
    true vehicle flies with ``nominal * (1 + bound * u)``: the mass, every drag
    coefficient, the rotors' thrust for a given command (so the thrust limits scale with
    it) and the attitude time constant. The action map and ``env.vehicle_spec`` keep the
    nominal :class:`VehicleConfig`: that is what a pilot believes. The true values of an
    episode are ``env.unwrapped.true_vehicle`` (measurement side only).

    Each bound is a number or a (low, high) range (:data:`Severity`): a range draws the
    episode's bound uniformly from it first (in the same parameter order, each range with
    low < high), then the ``u`` as for fixed bounds. A fixed bound ``b`` already gives a
    relative error uniform in ``[-b, b]``; a bound drawn from ``(0, B)`` gives errors that
    cluster near 0 (``P(|error| > x) = 1 - x/B - (x/B) ln(B/x)``), for a curriculum that
    mostly flies near-nominal vehicles. With ``probability`` below 1, one uniform ``u0`` is
    drawn before all of these and the episode is perturbed only if ``u0 < probability``
    (otherwise it flies the nominal vehicle and draws nothing else for the mismatch).

    Attributes:
        mass, drag, thrust, attitude_time_constant: relative bounds in [0, 0.5]
            (0.2 is +-20%), or (low, high) ranges of bounds.
        probability: chance in [0, 1] that an episode is perturbed (1: every episode).
    """

    mass: float | tuple[float, float] = 0.0
    drag: float | tuple[float, float] = 0.0
    thrust: float | tuple[float, float] = 0.0
    attitude_time_constant: float | tuple[float, float] = 0.0
    probability: float = 1.0

    def __post_init__(self) -> None:
        for name in MISMATCH_PARAMETERS:
            _validate_severity(
                getattr(self, name),
                name,
                lambda v: 0 <= v <= MAX_MISMATCH,
                f"a relative bound in [0, {MAX_MISMATCH}] (0.2 is +-20%)",
            )
        _validate_probability(self.probability)

    def upper(self, name: str) -> float:
        """The largest bound parameter ``name`` can have in an episode."""
        return severity_range(getattr(self, name))[1]

    @property
    def enabled(self) -> bool:
        """True when any parameter can be perturbed."""
        return any(self.upper(name) > 0 for name in MISMATCH_PARAMETERS)


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines an episode of UAVForest-v0.

    Attributes:
        forest, vehicle, lidar, reward: sub-configurations.
        control_period: tau, time between actions [s] (0.1 s as in the paper).
        physics_rate: integration rate of the dynamics [Hz], at least 100.
        time_limit: episode length before truncation [s].
        goal_radius: the goal is reached within this distance of its centre [m].
        ceiling: top of the flight volume [m]; the floor is the ground, z = 0.
        lateral_margin: the flight volume extends this far beyond start/goal along x [m].
        target_speed: the commanded cruise speed of the task [m/s], observed as
            ``obs["target_speed"]``: a number, or a (low, high) range drawn uniformly per
            episode from ``env.np_random``; in (0, 5]. 1.0 is the paper's v_ref.
        wind: wind and gusts (:class:`WindConfig`), off by default; not observed.
        sensor_faults: lidar faults (:class:`SensorFaultConfig`), off by default.
        action_delay: actuation delay [s]: each action takes effect this long after it is
            given, rounded up to a whole physics substep (``control_period / substeps``);
            until then the previous command acts (hover, level, at the start). 0 is off.
            A (low, high) range draws the episode's delay uniformly in seconds at reset
            (after the faults), then rounds it up the same way (:data:`Severity`).
            The evaluation can override it for one action with
            ``env.unwrapped.delay_next_action(seconds)``.
        action_delay_probability: chance in [0, 1] that an episode has the delay (1:
            every episode, nothing drawn; below 1 one uniform is drawn at reset before the
            delay, and an episode without it flies every action at once).
        mismatch: per-episode model mismatch (:class:`MismatchConfig`), off by default;
            ``env.vehicle_spec`` keeps the nominal vehicle.
        forest3d: None (the default) flies the 2D world of ``UAVForest-v0`` (vertical
            trunks on flat ground, drawn by ``forest``); a :class:`Forest3DConfig` flies
            the 3D world of ``UAVForest3D-v0`` instead (:mod:`uav_nav_gym.world3d`), whose
            flight volume is the 3D forest's own (:attr:`Forest3DConfig.flight_volume`):
            then ``forest``, ``ceiling`` and ``lateral_margin`` belong to the 2D world and
            are not used. Its ``vehicle_radius`` (the route check's) must equal
            ``vehicle.radius``.
    """

    forest: ForestConfig = field(default_factory=ForestConfig)
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    control_period: float = 0.1
    physics_rate: float = 100.0
    time_limit: float = 120.0
    goal_radius: float = 0.5
    ceiling: float = 5.0
    lateral_margin: float = 3.0
    target_speed: float | tuple[float, float] = 1.0
    wind: WindConfig = field(default_factory=WindConfig)
    sensor_faults: SensorFaultConfig = field(default_factory=SensorFaultConfig)
    action_delay: float | tuple[float, float] = 0.0
    mismatch: MismatchConfig = field(default_factory=MismatchConfig)
    action_delay_probability: float = 1.0
    forest3d: Forest3DConfig | None = None

    def __post_init__(self) -> None:
        for name, kind in (
            ("forest", ForestConfig),
            ("vehicle", VehicleConfig),
            ("lidar", LidarConfig),
            ("reward", RewardConfig),
        ):
            value = getattr(self, name)
            _require(isinstance(value, kind), name, value, f"a {kind.__name__}")
        _validate_target_speed(self.target_speed)
        _require(
            _is_number(self.control_period) and 0 < self.control_period <= 1.0,
            "control_period",
            self.control_period,
            "a period in (0, 1] s",
        )
        _require(
            _is_number(self.physics_rate) and 100 <= self.physics_rate <= MAX_PHYSICS_RATE,
            "physics_rate",
            self.physics_rate,
            f"a rate in [100, {MAX_PHYSICS_RATE:g}] Hz",
        )
        # RK4 follows the attitude lag only while its step is shorter than the lag (at
        # 2.8 times it the attitude diverges): tau_att = 0.003 s blows up at 100 Hz.
        tau_att = self.vehicle.attitude_time_constant
        _require(
            self.physics_rate * tau_att >= 1,
            "physics_rate",
            self.physics_rate,
            f"a rate >= 1 / vehicle.attitude_time_constant = {1 / tau_att:g} Hz, so that "
            "each RK4 step is shorter than the attitude lag; raise physics_rate or "
            "attitude_time_constant",
        )
        _require(
            _is_number(self.time_limit) and self.time_limit >= self.control_period,
            "time_limit",
            self.time_limit,
            f"a finite duration >= control_period ({self.control_period} s)",
        )
        _require(
            _is_number(self.goal_radius) and self.goal_radius > 0,
            "goal_radius",
            self.goal_radius,
            "a finite radius > 0 m",
        )
        _require(
            _is_number(self.ceiling) and self.ceiling > self.forest.altitude + self.vehicle.radius,
            "ceiling",
            self.ceiling,
            f"a finite height above the flight altitude plus vehicle radius "
            f"({self.forest.altitude + self.vehicle.radius} m)",
        )
        _require(
            _is_number(self.lateral_margin) and self.lateral_margin >= 0,
            "lateral_margin",
            self.lateral_margin,
            "a finite margin >= 0 m",
        )
        self._validate_robustness()
        self._validate_world()

    def _validate_world(self) -> None:
        """The 3D world's checks (``forest3d``)."""
        world = self.forest3d
        _require(
            world is None or isinstance(world, Forest3DConfig),
            "forest3d",
            world,
            "None (the 2D world) or a Forest3DConfig (the 3D world)",
        )
        if world is not None:
            _require(
                world.vehicle_radius == self.vehicle.radius,
                "forest3d",
                world,
                f"a Forest3DConfig whose vehicle_radius ({world.vehicle_radius} m) equals "
                f"vehicle.radius ({self.vehicle.radius} m), so the guaranteed route is "
                "certified for the vehicle that flies it; set both to the same radius",
            )

    def _validate_robustness(self) -> None:
        """The robustness options' checks that need the rest of the config."""
        for name, kind in (
            ("wind", WindConfig),
            ("sensor_faults", SensorFaultConfig),
            ("mismatch", MismatchConfig),
        ):
            value = getattr(self, name)
            _require(isinstance(value, kind), name, value, f"a {kind.__name__}")
        _validate_severity(
            self.action_delay,
            "action_delay",
            lambda v: 0 <= v <= self.time_limit,
            f"a delay in [0, time_limit = {self.time_limit}] s",
        )
        _validate_probability(self.action_delay_probability, "action_delay_probability")
        reach = self.lidar.max_range
        _require(
            self.sensor_faults.clutter_range[1] <= reach,
            "sensor_faults.clutter_range",
            self.sensor_faults.clutter_range,
            f"ranges within the lidar's max_range ({reach} m)",
        )
        # The weakest, heaviest vehicle the bounds allow must still be able to hover.
        heaviest = (1 + self.mismatch.upper("mass")) * self.vehicle.hover_thrust
        weakest = (1 - self.mismatch.upper("thrust")) * self.vehicle.max_thrust
        _require(
            weakest > heaviest,
            "mismatch",
            self.mismatch,
            f"bounds under which the vehicle can still hover: (1 - thrust) * max_thrust = "
            f"{weakest:.3f} N must exceed (1 + mass) * m g = {heaviest:.3f} N; lower "
            "mismatch.thrust or mismatch.mass",
        )

    @property
    def substep_duration(self) -> float:
        """Physics substep dt = control_period / substeps [s] (the latency resolution)."""
        return self.control_period / self.substeps

    @property
    def action_delay_range(self) -> tuple[float, float]:
        """(low, high) actuation delay [s]; low == high for a fixed delay."""
        return severity_range(self.action_delay)

    @property
    def action_delay_substeps(self) -> int:
        """A fixed ``action_delay`` in whole physics substeps, rounded up.

        Raises:
            ValueError: ``action_delay`` is a range (each episode draws its own delay:
                read ``env.unwrapped.action_delay_substeps`` after reset).
        """
        low, high = self.action_delay_range
        if low != high:
            raise ValueError(
                f"action_delay={self.action_delay!r} is a range: each episode draws its own "
                "delay; read env.unwrapped.action_delay_substeps after reset."
            )
        return delay_substeps(low, self.substep_duration)

    @property
    def target_speed_range(self) -> tuple[float, float]:
        """(low, high) commanded cruise speed [m/s]; low == high for a fixed speed."""
        return severity_range(self.target_speed)

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return max(1, math.ceil(self.control_period * self.physics_rate - 1e-9))

    @property
    def max_steps(self) -> int:
        """Control steps before truncation."""
        return round(self.time_limit / self.control_period)

    @property
    def world(self) -> WorldName:
        """``"forest"`` (the 2D world, ``forest3d`` is None) or ``"forest3d"``."""
        return "forest" if self.forest3d is None else "forest3d"

    @property
    def flight_volume(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(lower, upper) corners of the allowed flight volume, world frame [m]: the 3D
        forest's (:attr:`Forest3DConfig.flight_volume`) in the 3D world, else from
        ``forest``, ``lateral_margin`` and ``ceiling``."""
        if self.forest3d is not None:
            return self.forest3d.flight_volume
        x_low = -self.forest.start_offset - self.lateral_margin
        x_high = self.forest.length + self.forest.start_offset + self.lateral_margin
        half = self.forest.width / 2
        return (x_low, -half, 0.0), (x_high, half, self.ceiling)


def delay_substeps(delay: float, substep_duration: float) -> int:
    """A delay [s] in whole physics substeps of ``substep_duration`` [s], rounded up (a
    rounding tolerance of 1e-9 substeps keeps 0.05 s at 5 substeps of 0.01 s)."""
    return max(0, math.ceil(delay / substep_duration - 1e-9))


LIDAR_3D = LidarConfig(channels=32, elevation_fov=math.radians(30.0), max_range=5.0)
"""The lidar of the ``forest3d`` preset: 32 channels over +-30 degrees, 90 azimuth bins
(4 degrees, as the 2D world's lidar), 5 m; 2,880 beams."""


def preset(name: str) -> EnvConfig:
    """The named preset: ``default`` (0.1 trees/m^2), ``sparse`` (0.05), ``dense`` (0.2),
    or ``paper`` (Bui et al. 2024: size 0.5 m, range 3 m, tau 0.1 s, drag 0.5, start and
    goal 30 m apart on a straight line, one fixed dense forest between them), all of the
    2D world; ``forest3d``: the 3D world (``Forest3DConfig()``, the default vehicle,
    :data:`LIDAR_3D`), the preset of ``UAVForest3D-v0``."""
    if name == "forest3d":
        return EnvConfig(lidar=LIDAR_3D, forest3d=Forest3DConfig())
    if name == "default":
        return EnvConfig()
    if name == "sparse":
        return EnvConfig(forest=ForestConfig(density=0.05))
    if name == "dense":
        return EnvConfig(forest=ForestConfig(density=0.2, min_gap=0.8))
    if name == "paper":
        # 30 m between start and goal: a 28 m forest plus 1 m clear at each end.
        forest = ForestConfig(
            length=28.0,
            width=14.0,
            density=0.2,
            min_gap=0.9,
            lateral_spread=0.0,
            fixed_seed=2024,
            clear_radius=1.0,
        )
        return EnvConfig(forest=forest)
    raise ValueError(
        f"preset={name!r} is unknown: expected one of {', '.join(PRESET_NAMES + PRESET_NAMES_3D)}."
    )


def with_forest(config: EnvConfig, **changes: object) -> EnvConfig:
    """A copy of ``config`` whose forest has ``changes`` applied (validated)."""
    return replace(config, forest=replace(config.forest, **changes))


ROBUST_TRAINING_PROBABILITY = 0.5
"""Chance that a robust-training episode has each option, independently of the others."""
ROBUST_WIND_SPEED = (0.0, 3.0)
"""Mean wind speed of robust training [m/s], uniform, random direction."""
ROBUST_GUST_FRACTION = (0.25, 0.25, 0.125)
"""Gust std per world axis per m/s of mean wind (the ``robust`` suite's wind gusts)."""
ROBUST_GUST_TIME_CONSTANT = 1.0
"""Gust correlation time of robust training [s] (the ``robust`` suite's)."""
ROBUST_RANGE_SCALE = (0.7, 1.0)
"""Lidar range cut of robust training: from none to the suite's moderate 70% [-]."""
ROBUST_DEAD_SECTOR = (0.0, math.radians(60.0))
"""Dead azimuth sector of robust training [rad]: up to the suite's moderate 60 degrees."""
ROBUST_CLUTTER = (0.0, 0.005)
"""Spurious returns per beam per scan: up to the suite's moderate 0.5%."""
ROBUST_CLUTTER_RANGE = (0.2, 1.5)
"""Range of a spurious return [m] (the suite's)."""
ROBUST_RANGE_NOISE = (0.0, 0.02)
"""Extra lidar range noise std [m]: up to the suite's moderate 2 cm."""
ROBUST_DROPOUT = (0.0, 0.05)
"""Extra lidar dropout: up to the suite's moderate 5%."""
ROBUST_DELAY = (0.0, 0.1)
"""Actuation delay of robust training [s]: up to the suite's 100 ms."""
ROBUST_MISMATCH = 0.3
"""Relative bound of every mismatched parameter: errors uniform in +-30%."""


def robust_training_config(base: EnvConfig | None = None) -> EnvConfig:
    """``base`` (the ``default`` preset if None) under the robust training distribution.

    Every robustness option is on in an episode with chance
    :data:`ROBUST_TRAINING_PROBABILITY` (0.5), independently, and then at a severity drawn
    per episode from ``env.np_random``, from none up to at least what the ``robust`` suite
    flies at the PPO's targets (wind 2 m/s, moderate faults, 50 ms latency, +-20%
    mismatch):

    - wind: mean speed ~ U(0, 3) m/s from a uniform direction, gusts of 25% / 25% / 12.5%
      of the mean speed (x, y, z std), 1 s correlation time;
    - lidar faults: range cut to U(0.7, 1) of nominal, dead sector U(0, 60) degrees,
      clutter U(0, 0.5%) of the beams per scan at 0.2-1.5 m, extra range noise U(0, 2)
      cm and dropout U(0, 5%);
    - actuation delay: U(0, 100) ms, rounded up to the 10 ms substep;
    - model mismatch: mass, drag, thrust and attitude time constant each within +-30%
      (uniform; the bound is fixed, so the error is uniform, not clustered near 0).

    Half the episodes have each option, so each is learnt against the nominal world
    beside it: 1 episode in 16 is fully nominal, 4 in 16 have one option alone (what the
    ``robust`` suite flies), and the rest combine them; with severities from 0 up, many
    are mild. The forest, vehicle, lidar, reward and target speed of ``base`` are kept;
    its robustness options are replaced. The constants ``ROBUST_*`` of this module name
    every number.
    """
    config = base if base is not None else EnvConfig()
    chance = ROBUST_TRAINING_PROBABILITY
    wind = WindConfig(
        speed_range=ROBUST_WIND_SPEED,
        gust_fraction=ROBUST_GUST_FRACTION,
        gust_time_constant=ROBUST_GUST_TIME_CONSTANT,
        probability=chance,
    )
    faults = SensorFaultConfig(
        max_range_scale=ROBUST_RANGE_SCALE,
        dead_sector=ROBUST_DEAD_SECTOR,
        clutter_probability=ROBUST_CLUTTER,
        clutter_range=ROBUST_CLUTTER_RANGE,
        range_noise_std=ROBUST_RANGE_NOISE,
        dropout=ROBUST_DROPOUT,
        probability=chance,
    )
    bound = ROBUST_MISMATCH
    mismatch = MismatchConfig(
        mass=bound, drag=bound, thrust=bound, attitude_time_constant=bound, probability=chance
    )
    return replace(
        config,
        wind=wind,
        sensor_faults=faults,
        action_delay=ROBUST_DELAY,
        action_delay_probability=chance,
        mismatch=mismatch,
    )
