"""Configuration: bad values raise ValueError naming the field; presets are what they say."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_nav_gym import config as config_module
from uav_nav_gym.config import (
    EnvConfig,
    Forest3DConfig,
    ForestConfig,
    LidarConfig,
    RewardConfig,
    VehicleConfig,
    preset,
)
from uav_nav_gym.env import UAVForestEnv


@pytest.mark.parametrize(
    ("factory", "field", "value"),
    [
        (ForestConfig, "density", -0.1),
        (ForestConfig, "radius_range", (0.4, 0.2)),
        (ForestConfig, "length", 0.0),
        (LidarConfig, "max_range", 0.0),
        (LidarConfig, "max_range", -3.0),
        (LidarConfig, "dropout", 1.0),
        (LidarConfig, "channels", 0),
        (VehicleConfig, "mass", 0.0),
        (VehicleConfig, "max_thrust", 5.0),
        (VehicleConfig, "drag", (0.5, -0.1, 0.5)),
        (RewardConfig, "collision", -1.0),
        (EnvConfig, "physics_rate", 50.0),
        (EnvConfig, "control_period", 0.0),
        (EnvConfig, "goal_radius", -0.5),
        # The cases of issue 12: each was accepted or raised something else than ValueError.
        (VehicleConfig, "radius", math.inf),
        (VehicleConfig, "attitude_time_constant", math.inf),
        (VehicleConfig, "max_yaw_rate", math.inf),
        (EnvConfig, "goal_radius", math.inf),
        (EnvConfig, "ceiling", math.inf),
        (ForestConfig, "start_offset", math.inf),
        (LidarConfig, "range_noise_std", math.inf),
        (EnvConfig, "time_limit", math.inf),  # was OverflowError
        (EnvConfig, "physics_rate", math.inf),  # was OverflowError
        (LidarConfig, "channels", 2.5),  # was TypeError
        (ForestConfig, "max_attempts", 1.5),  # was accepted
    ],
)
def test_invalid_values_name_the_field(factory, field, value):
    with pytest.raises(ValueError, match=rf"^{field}="):
        factory(**{field: value})


def test_start_inside_a_tree_names_the_start():
    env = UAVForestEnv()
    trees = [[0.1, 0.0, 0.5, 10.0]]
    with pytest.raises(ValueError, match="start"):
        env.reset(options={"trees": trees, "start": [0.0, 0.0, 1.5], "goal": [9, 0, 1.5]})


def test_presets():
    assert preset("default").forest.density == 0.1
    assert preset("sparse").forest.density == 0.05
    assert preset("dense").forest.density == 0.2
    paper = preset("paper")
    assert paper.vehicle.radius * 2 == 0.5
    assert paper.lidar.max_range == 3.0
    assert paper.control_period == 0.1
    assert paper.vehicle.drag == (0.5, 0.5, 0.5)
    assert paper.forest.fixed_seed is not None
    assert paper.forest.length + 2 * paper.forest.start_offset == 30.0
    with pytest.raises(ValueError, match="default, sparse, dense, paper"):
        preset("jungle")


def test_derived_quantities():
    config = EnvConfig()
    assert config.substeps == 10  # 100 Hz inside 0.1 s
    assert config.substeps / config.control_period >= 100
    assert config.max_steps == 1200
    low, high = config.flight_volume
    assert low[2] == 0.0 and high[2] == config.ceiling
    assert math.isclose(VehicleConfig().min_thrust, 0.0, abs_tol=1e-12)


def test_paper_preset_flies_start_and_goal_30_m_apart_on_one_forest():
    a, b = UAVForestEnv(preset="paper"), UAVForestEnv(preset="paper")
    a.reset(seed=1)
    b.reset(seed=99)
    assert (a.forest.trees == b.forest.trees).all()
    assert math.dist(a.forest.start, a.forest.goal) == pytest.approx(30.0)
    assert a.forest.start[1] == a.forest.goal[1] == 0.0


# --------------------------------------------------------------------------------------
# Every numeric field of every config dataclass, property-based
# --------------------------------------------------------------------------------------

CONFIG_CLASSES = tuple(
    obj
    for obj in vars(config_module).values()
    if isinstance(obj, type)
    and dataclasses.is_dataclass(obj)
    and obj.__module__ == config_module.__name__
)
# Field annotations (strings: the module uses ``from __future__ import annotations``)
# that hold numbers; a field of any other type (a sub-config, a Literal) is not numeric.
SCALAR_TYPES = {"float", "int", "float | None", "int | None"}
TUPLE_TYPES = {"tuple[float, float]": 2, "tuple[float, float, float]": 3}
NUMERIC_TYPES = SCALAR_TYPES | set(TUPLE_TYPES) | {"float | tuple[float, float]"}
NUMERIC_FIELDS = tuple(
    (cls, f.name, f.type)
    for cls in CONFIG_CLASSES
    for f in dataclasses.fields(cls)
    if f.type in NUMERIC_TYPES
)


def _at_most(bound: float, exclude: bool = False) -> st.SearchStrategy:
    return st.floats(max_value=bound, exclude_max=exclude, allow_nan=False, allow_infinity=False)


def _at_least(bound: float, exclude: bool = False) -> st.SearchStrategy:
    return st.floats(min_value=bound, exclude_min=exclude, allow_nan=False, allow_infinity=False)


def _bad_pairs(low: float = 0.0) -> st.SearchStrategy:
    """(min, max) pairs violating low < min <= max."""
    finite = st.floats(-1e6, 1e6)
    return st.one_of(
        st.tuples(_at_most(low), finite),
        st.tuples(finite, finite).filter(lambda p: p[0] > p[1]),
        st.tuples(finite),
        st.tuples(finite, finite, finite),
    )


def _bad_severity(bad: st.SearchStrategy, low: float, high: float) -> st.SearchStrategy:
    """Invalid severities (a number or a (low, high) range): an out-of-range number
    ``bad``, a pair with one, or a pair of valid ``low < high`` the wrong way round."""
    return (
        bad
        | st.tuples(st.just(low), bad)
        | st.tuples(bad, st.just(high))
        | st.just((high, low))
        | st.tuples(st.just(low))
    )


BAD_PROBABILITY = _at_most(0.0, exclude=True) | _at_least(1.0, exclude=True)


def _bad_within(low: float, high: float) -> st.SearchStrategy:
    """(min, max) pairs violating low <= min <= max <= high."""
    finite = st.floats(-1e6, 1e6)
    return st.one_of(
        st.tuples(_at_most(low, exclude=True), st.just(high)),
        st.tuples(st.just(low), _at_least(high, exclude=True)),
        st.tuples(finite, finite).filter(lambda p: p[0] > p[1]),
        st.tuples(finite),
        st.tuples(finite, finite, finite),
    )


F3D = Forest3DConfig()
# The least start-and-goal clearance the 3D route check needs (clear_radius, altitude).
F3D_NEEDED = F3D.vehicle_radius + F3D.route_margin + 1.5 * F3D.route_resolution
HOVER = VehicleConfig().hover_thrust
# The out-of-range values of each field, from the valid ranges its docstring states.
OUT_OF_RANGE: dict[str, st.SearchStrategy] = {
    "ForestConfig.length": _at_most(0.0),
    "ForestConfig.width": _at_most(0.0),
    "ForestConfig.density": _at_most(0.0, exclude=True) | _at_least(1.0, exclude=True),
    "ForestConfig.radius_range": _bad_pairs(),
    "ForestConfig.height_range": _bad_pairs(),
    "ForestConfig.min_gap": _at_most(0.0, exclude=True),
    "ForestConfig.clear_radius": _at_most(0.0, exclude=True),
    "ForestConfig.start_offset": _at_most(0.0, exclude=True),
    "ForestConfig.altitude": _at_most(0.0),
    "ForestConfig.lateral_spread": _at_most(0.0, exclude=True)
    | _at_least(ForestConfig().width / 2),
    "ForestConfig.fixed_seed": st.integers(max_value=-1),
    "ForestConfig.max_attempts": st.integers(max_value=0),
    "VehicleConfig.mass": _at_most(0.0),
    "VehicleConfig.gravity": _at_most(0.0),
    "VehicleConfig.drag": st.tuples(_at_most(0.0, exclude=True), st.just(0.5), st.just(0.5))
    | st.tuples(st.just(0.5), st.just(0.5)),
    "VehicleConfig.radius": _at_most(0.0),
    "VehicleConfig.max_thrust": _at_most(HOVER) | _at_least(2 * HOVER, exclude=True),
    "VehicleConfig.max_tilt": _at_most(0.0) | _at_least(math.pi / 2),
    "VehicleConfig.max_yaw_rate": _at_most(0.0),
    "VehicleConfig.attitude_time_constant": _at_most(0.0),
    "LidarConfig.channels": st.integers(max_value=0),
    "LidarConfig.azimuth_bins": st.integers(max_value=0),
    "LidarConfig.elevation_fov": _at_most(0.0, exclude=True) | _at_least(math.pi / 2),
    "LidarConfig.max_range": _at_most(0.0),
    "LidarConfig.range_noise_std": _at_most(0.0, exclude=True),
    "LidarConfig.dropout": _at_most(0.0, exclude=True) | _at_least(1.0),
    **{
        f"RewardConfig.{name}": _at_most(0.0, exclude=True)
        for name in (
            "progress",
            "success",
            "collision",
            "control_effort",
            "proximity",
            "time",
            "speed",
            "energy",
            "action_rate",
        )
    },
    "RewardConfig.proximity_distance": _at_most(0.0),
    "EnvConfig.control_period": _at_most(0.0) | _at_least(1.0, exclude=True),
    "EnvConfig.physics_rate": _at_most(100.0, exclude=True)
    | _at_least(config_module.MAX_PHYSICS_RATE, exclude=True),
    "EnvConfig.time_limit": _at_most(EnvConfig().control_period, exclude=True),
    "EnvConfig.goal_radius": _at_most(0.0),
    "EnvConfig.ceiling": _at_most(ForestConfig().altitude + VehicleConfig().radius),
    "EnvConfig.lateral_margin": _at_most(0.0, exclude=True),
    "EnvConfig.target_speed": _at_most(0.0)
    | _at_least(config_module.MAX_TARGET_SPEED, exclude=True)
    | _bad_pairs().filter(lambda p: len(p) != 2 or p[0] <= 0 or p[0] > p[1])
    | st.tuples(st.just(1.0), _at_least(config_module.MAX_TARGET_SPEED, exclude=True)),
    # The robustness options (tests/test_wind.py, test_faults.py, test_mismatch.py and
    # test_latency.py check their behaviour).
    "WindConfig.mean": st.tuples(
        _at_least(config_module.MAX_WIND_SPEED, exclude=True), st.just(0.0), st.just(0.0)
    )
    | st.tuples(st.just(1.0), st.just(0.0)),
    "WindConfig.gust_std": st.tuples(st.just(0.1), st.just(0.1), _at_most(0.0, exclude=True))
    | st.tuples(_at_least(config_module.MAX_GUST_STD, exclude=True), st.just(0.1), st.just(0.1))
    | st.tuples(st.just(0.1), st.just(0.1)),
    "WindConfig.gust_time_constant": _at_most(0.0),
    "WindConfig.gust_fraction": st.tuples(st.just(0.1), st.just(0.1), _at_most(0.0, exclude=True))
    | st.tuples(
        _at_least(config_module.MAX_GUST_FRACTION, exclude=True), st.just(0.1), st.just(0.1)
    )
    | st.tuples(st.just(0.1), st.just(0.1)),
    "WindConfig.probability": BAD_PROBABILITY,
    "SensorFaultConfig.max_range_scale": _bad_pairs()
    | st.tuples(st.just(0.5), _at_least(1.0, exclude=True)),
    "SensorFaultConfig.dead_sector": _bad_severity(
        _at_most(0.0, exclude=True) | _at_least(2 * math.pi), 0.1, 1.0
    ),
    "SensorFaultConfig.clutter_probability": _bad_severity(
        _at_most(0.0, exclude=True) | _at_least(1.0), 0.01, 0.1
    ),
    "SensorFaultConfig.range_noise_std": _bad_severity(_at_most(0.0, exclude=True), 0.01, 0.05),
    "SensorFaultConfig.dropout": _bad_severity(
        _at_most(0.0, exclude=True) | _at_least(1.0), 0.01, 0.1
    ),
    "SensorFaultConfig.probability": BAD_PROBABILITY,
    "SensorFaultConfig.clutter_range": _bad_pairs().filter(
        lambda p: len(p) != 2 or p[0] < 0 or p[0] > p[1]
    ),
    **{
        f"MismatchConfig.{name}": _bad_severity(
            _at_most(0.0, exclude=True) | _at_least(config_module.MAX_MISMATCH, exclude=True),
            0.1,
            0.2,
        )
        for name in config_module.MISMATCH_PARAMETERS
    },
    "MismatchConfig.probability": BAD_PROBABILITY,
    "EnvConfig.action_delay": _bad_severity(
        _at_most(0.0, exclude=True) | _at_least(EnvConfig().time_limit, exclude=True), 0.0, 0.1
    ),
    "EnvConfig.action_delay_probability": BAD_PROBABILITY,
    # The 3D forest (tests/test_world3d.py checks what it generates).
    **{
        f"Forest3DConfig.{name}": _at_most(0.0)
        for name in ("length", "width", "terrain_cell", "terrain_wavelength", "vehicle_radius")
    },
    **{
        f"Forest3DConfig.{name}": _at_most(0.0, exclude=True)
        for name in (
            "start_offset",
            "end_margin",
            "min_gap",
            "canopy_spread",
            "route_margin",
            "bushes_per_tree",
            "logs_per_tree",
        )
    },
    **{
        f"Forest3DConfig.{name}": _bad_pairs()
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
        )
    },
    **{
        f"Forest3DConfig.{name}": _bad_within(0.0, F3D.ceiling)
        for name in ("branch_height_range", "limb_tip_range", "canopy_underside_range")
    },
    **{
        f"Forest3DConfig.{name}": st.integers(max_value=-1)
        for name in ("branches_per_tree", "limbs_per_tree", "canopy_per_tree")
    },
    "Forest3DConfig.ceiling": _at_most(
        F3D.terrain_amplitude_range[1] + F3D.altitude + F3D.vehicle_radius + F3D.route_margin
    ),
    "Forest3DConfig.altitude": _at_most(F3D_NEEDED, exclude=True),
    "Forest3DConfig.clear_radius": _at_most(F3D_NEEDED, exclude=True),
    "Forest3DConfig.lateral_spread": _at_most(0.0, exclude=True) | _at_least(F3D.width / 2),
    "Forest3DConfig.density": _at_most(0.0, exclude=True) | _at_least(0.5, exclude=True),
    "Forest3DConfig.clutter": BAD_PROBABILITY,
    "Forest3DConfig.max_lean": _at_most(0.0, exclude=True) | _at_least(math.pi / 4),
    "Forest3DConfig.branch_pitch_range": _bad_within(-math.pi / 2, math.pi / 2),
    "Forest3DConfig.log_raise_range": _bad_within(0.0, F3D.ceiling),
    "Forest3DConfig.log_length_range": _bad_pairs()
    | st.tuples(st.just(1.0), _at_least(min(F3D.length, F3D.width) / 2, exclude=True)),
    "Forest3DConfig.terrain_amplitude_range": _bad_within(0.0, 2.0),
    "Forest3DConfig.terrain_roughness": _at_most(0.1, exclude=True) | _at_least(0.9, exclude=True),
    "Forest3DConfig.route_resolution": _at_most(0.05, exclude=True) | _at_least(0.3, exclude=True),
    "Forest3DConfig.max_attempts": st.integers(max_value=0),
}
# Values that are no number at all, whatever the field: non-finite floats, bools (a bool is
# an int to Python, never a valid count or length here) and strings.
NOT_A_NUMBER = st.sampled_from([math.nan, math.inf, -math.inf, True, False, "1.0", "nan", [1.0]])


def _bad_values(cls: type, name: str, kind: str) -> st.SearchStrategy:
    options = [NOT_A_NUMBER.filter(lambda v: not (kind in TUPLE_TYPES and isinstance(v, list)))]
    if kind in ("int", "int | None"):
        # A float is not an integer, even an integral one.
        options.append(st.floats(allow_nan=False, allow_infinity=False))
    size = TUPLE_TYPES.get(kind, 2 if "tuple" in kind else 0)
    if size:
        valid = (0.2, 0.3, 0.4)[:size]
        # One non-number inside an otherwise valid tuple.
        options.append(
            st.tuples(st.integers(0, size - 1), NOT_A_NUMBER).map(
                lambda ip: tuple(ip[1] if i == ip[0] else v for i, v in enumerate(valid))
            )
        )
    key = f"{cls.__name__}.{name}"
    if key in OUT_OF_RANGE:
        options.append(OUT_OF_RANGE[key])
    return st.one_of(options)


def test_the_property_test_covers_every_numeric_field():
    """A numeric field added without its out-of-range values fails here, not silently."""
    assert {c.__name__ for c in CONFIG_CLASSES} >= {
        "ForestConfig", "VehicleConfig", "LidarConfig", "RewardConfig", "EnvConfig",
    }  # fmt: skip
    keys = {f"{cls.__name__}.{name}" for cls, name, _ in NUMERIC_FIELDS}
    assert "EnvConfig.target_speed" in keys and "ForestConfig.max_attempts" in keys
    assert sorted(keys - set(OUT_OF_RANGE)) == [], "add their out-of-range values above"
    assert sorted(set(OUT_OF_RANGE) - keys) == []


@pytest.mark.parametrize(
    ("cls", "name", "kind"), NUMERIC_FIELDS, ids=[f"{c.__name__}.{n}" for c, n, _ in NUMERIC_FIELDS]
)
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_every_bad_number_is_a_value_error_naming_the_field(cls, name, kind, data):
    value = data.draw(_bad_values(cls, name, kind), label=name)
    with pytest.raises(ValueError, match=rf"^{name}=.* is invalid: expected \S"):
        cls(**{name: value})


@pytest.mark.parametrize(
    ("factory", "field", "value"),
    [
        (ForestConfig, "length", np.float32(20.0)),
        (ForestConfig, "fixed_seed", np.int64(7)),
        (ForestConfig, "max_attempts", np.int32(3)),
        (LidarConfig, "channels", np.int64(8)),
        (VehicleConfig, "drag", [0.1, 0.2, 0.3]),
        (EnvConfig, "target_speed", (np.float64(0.5), 2)),
        (EnvConfig, "physics_rate", 1000),
    ],
)
def test_numpy_scalars_and_ints_are_numbers(factory, field, value):
    assert getattr(factory(**{field: value}), field) is value


def test_physics_rate_must_resolve_the_attitude_lag():
    """RK4 at step h on roll' = (cmd - roll) / tau diverges for h / tau beyond about 2.8;
    a config whose physics step exceeds tau_att is refused, and at a rate that resolves it
    the roll follows the closed-form lag cmd (1 - exp(-t / tau))."""
    fast = VehicleConfig(attitude_time_constant=0.003)
    with pytest.raises(ValueError, match=r"^physics_rate=100.0 .* attitude_time_constant"):
        EnvConfig(vehicle=fast)
    env = UAVForestEnv(config=EnvConfig(vehicle=fast, physics_rate=1000.0))
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.0, 0.5, 0.0, 0.0], dtype=np.float32))
    command = 0.5 * fast.max_tilt
    expected = command * (1 - math.exp(-0.1 / 0.003))
    assert info["euler"][0] == pytest.approx(expected, rel=1e-6)
