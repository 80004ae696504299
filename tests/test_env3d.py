"""UAVForest3D-v0: the env class in the 3D world, against independent answers.

The checkers; determinism; the lidar's ranges against ``geometry3d.cast`` bit for bit and
against the marched and bisected reference of ``tests/test_geometry3d.py`` (which shares
no code with the module); hand-built scenes flown in closed form (no drag: a straight
line at constant velocity, or a free fall) into a leaning trunk, a branch and sloped
terrain, crashing at the substep the closed form gives, and over a short trunk without
crashing; what the 3D world does not have yet failing with a clear error; and
``UAVForest-v0`` bit-identical to the release before the 3D world (digests recorded
before the change).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from test_geometry3d import _all_triangles, reference_range

import uav_nav_gym  # noqa: F401  (registers the envs)
from uav_nav_gym import dynamics, lidar3d
from uav_nav_gym.config import (
    LIDAR_3D,
    EnvConfig,
    Forest3DConfig,
    MismatchConfig,
    SensorFaultConfig,
    VehicleConfig,
    WindConfig,
    preset,
)
from uav_nav_gym.env import UAVForestEnv, make_forest3d
from uav_nav_gym.geometry3d import cast, make_scene, terrain_height
from uav_nav_gym.world3d import NotAvailableIn3DError

SB3_POINTS_NOTE = "observation points has an unconventional shape"
NO_DRAG = VehicleConfig(drag=(0.0, 0.0, 0.0))
NO_DRAG_3D = EnvConfig(vehicle=NO_DRAG, lidar=LIDAR_3D, forest3d=Forest3DConfig())
HOVER_LEVEL = np.zeros(4, dtype=np.float32)  # thrust m g, level: no acceleration at all
NO_THRUST = np.array([-1.0, 0.0, 0.0, 0.0], dtype=np.float32)  # T = 0: free fall
RADIUS = NO_DRAG.radius
SUBSTEP = 0.01  # s: 100 Hz physics, 10 substeps per 0.1 s step
GOAL = np.array([31.0, 0.0, 4.5])


def _set_state(env, position, velocity):
    env.unwrapped._state = dynamics.make_state(
        np.asarray(position, float), np.asarray(velocity, float), np.zeros(3)
    )


def _fly(env, action, steps):
    """The infos of up to ``steps`` steps, stopping at the first termination."""
    infos = []
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(action)
        infos.append(info)
        if terminated or truncated:
            break
    return infos


# ------------------------------------------------------------------ API


def test_both_env_checkers_pass_without_warnings():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("UAVForest3D-v0").unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env)  # the render check included: render() draws the 3D world
    assert [str(w.message) for w in caught] == []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env, warn=True)
    # The one note UAVForest-v0 has too (tests/test_env.py): points is (N, 3).
    assert [str(w.message) for w in caught if SB3_POINTS_NOTE not in str(w.message)] == []


def test_registered_beside_the_2d_env_with_the_same_class_and_keys():
    env3d = gym.make("UAVForest3D-v0").unwrapped
    env2d = gym.make("UAVForest-v0").unwrapped
    assert type(env3d) is type(env2d) is UAVForestEnv
    assert env3d.config == preset("forest3d") and env3d.config.world == "forest3d"
    assert env2d.config.world == "forest"
    assert set(env3d.observation_space.spaces) == set(env2d.observation_space.spaces)
    assert env3d.observation_space["points"].shape == (32 * 90, 3)
    assert env3d.observation_space["hits"].shape == (2880,)
    assert env3d.action_space == env2d.action_space
    # The flight volume and the spec are the 3D forest's.
    low, high = Forest3DConfig().flight_volume
    assert env3d.vehicle_spec.flight_volume_low == low == (-4.0, -6.0, 0.0)
    assert env3d.vehicle_spec.flight_volume_high == high == (34.0, 6.0, 5.0)
    assert env3d.vehicle_spec.lidar == LIDAR_3D


def test_3d_entry_point_and_config_refuse_the_2d_world_and_mismatched_radii():
    with pytest.raises(ValueError, match="not a preset of the 3D world"):
        make_forest3d(preset="default")
    with pytest.raises(ValueError, match="forest3d is None"):
        make_forest3d(config=EnvConfig())
    with pytest.raises(ValueError, match="vehicle_radius"):
        EnvConfig(forest3d=Forest3DConfig(vehicle_radius=0.3))
    with pytest.raises(ValueError, match="forest3d"):
        EnvConfig(forest3d="dense")
    env = make_forest3d(config=NO_DRAG_3D)
    assert env.config is NO_DRAG_3D


def test_same_seed_same_forest_and_observations_bit_for_bit_and_seeds_differ():
    def episode(seed):
        env = UAVForestEnv(preset="forest3d")
        rng = np.random.default_rng(5)
        obs, _ = env.reset(seed=seed)
        records = [obs]
        for action in (rng.uniform(-1, 1, (60, 4)) * [0.3, 0.3, 0.3, 1.0]).astype(np.float32):
            obs, reward, terminated, truncated, info = env.step(action)
            records.append({**obs, "reward": np.float64(reward), "clear": info["clearance"]})
            if terminated or truncated:
                obs, _ = env.reset()
                records.append(obs)
        return env.forest3d, records

    forest_a, a = episode(3)
    forest_b, b = episode(3)
    assert np.array_equal(forest_a.scene.capsules, forest_b.scene.capsules)
    assert np.array_equal(forest_a.scene.heights, forest_b.scene.heights)
    assert len(a) == len(b)
    for ra, rb in zip(a, b, strict=True):
        assert ra.keys() == rb.keys()
        for key in ra:
            assert np.array_equal(ra[key], rb[key]), key
    forest_c, _ = episode(4)
    assert not np.array_equal(forest_c.start, forest_a.start)


def test_start_and_goal_lie_at_the_altitude_above_the_terrain_and_the_route_is_certified():
    env = UAVForestEnv(preset="forest3d")
    config = env.config.forest3d
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        forest = env.forest3d
        for point in (forest.start, forest.goal):
            ground = terrain_height(point[0], point[1], forest.scene)
            assert point[2] - ground == pytest.approx(config.altitude, abs=1e-12)
        assert forest.routes is not None and forest.routes.route
        assert np.array_equal(obs["position"], forest.start.astype(np.float32))
        assert np.array_equal(obs["goal"], forest.goal.astype(np.float32))
        assert info["clearance"] > RADIUS


# ------------------------------------------------------------------ lidar


def _poses(forest, rng, count):
    """(origin, euler) lidar poses over the forest, 0.6-3 m above the terrain, rolled and
    pitched up to 0.4 rad."""
    poses = []
    for _ in range(count):
        x, y = rng.uniform(2, 28), rng.uniform(-4, 4)
        z = terrain_height(x, y, forest.scene) + rng.uniform(0.6, 3.0)
        poses.append((np.array([x, y, z]), np.r_[rng.uniform(-0.4, 0.4, 2), rng.uniform(-3, 3)]))
    return poses


@pytest.mark.parametrize("seed", range(3))
def test_scan_ranges_equal_geometry3d_cast_bit_for_bit(seed):
    env = UAVForestEnv(preset="forest3d")
    env.reset(seed=seed)
    forest = env.forest3d
    beams = lidar3d.beams(env.config.lidar)
    for origin, euler in _poses(forest, np.random.default_rng(seed), 8):
        rotation = dynamics.rotation_matrix(*euler)
        best = lidar3d.scan_ranges(
            origin, rotation, beams.body_directions, beams.elevations, beams.bins, 5.0,
            forest.scene,
        )  # fmt: skip
        directions = lidar3d.world_directions(rotation, beams.body_directions)
        assert np.array_equal(np.minimum(best, 5.0), cast(origin, directions, 5.0, forest.scene))
        assert (best < 5.0).sum() > 100  # the scan meets the forest


@pytest.mark.parametrize("seed", range(3))
def test_observed_points_match_a_marched_reference_on_seeded_forests(seed):
    """The env's own observation (points, hits) against the reference of
    tests/test_geometry3d.py on a sample of beams; the shapes handed to the reference are
    those whose bounding sphere reaches within the range (no farther one can be hit)."""
    env = UAVForestEnv(preset="forest3d")
    env.reset(seed=seed)
    forest = env.forest3d
    rng = np.random.default_rng(100 + seed)
    triangles = np.array(list(_all_triangles(forest.scene)))
    beams = lidar3d.beams(env.config.lidar)
    checked_hits = 0
    for origin, euler in _poses(forest, rng, 2):
        env.unwrapped._state = dynamics.make_state(origin, np.zeros(3), euler)
        obs = env._observe()
        world = lidar3d.world_directions(dynamics.rotation_matrix(*euler), beams.body_directions)
        scene = forest.scene
        reach = np.linalg.norm(scene.bounds[:, :3] - origin, axis=1) - scene.bounds[:, 3] <= 5.0
        n_caps = scene.capsules.shape[0]
        near = make_scene(
            scene.capsules[reach[:n_caps]], scene.spheres[reach[n_caps:]], scene.heights,
            tuple(scene.origin), scene.cell,
        )  # fmt: skip
        hits = np.flatnonzero(obs["hits"] > 0.5)
        sample = np.r_[rng.choice(hits, 25, replace=False), rng.choice(len(world), 15)]
        for ray in sample:
            expected = reference_range(near, origin, world[ray], triangles)
            got = float(np.linalg.norm(obs["points"][ray].astype(np.float64)))
            assert got == pytest.approx(expected, abs=1e-5)  # float32 points: ~5e-7 m
            assert (obs["hits"][ray] > 0.5) == (expected < 5.0)
            checked_hits += expected < 5.0
    assert checked_hits >= 40


def test_a_beam_inside_no_shape_sees_a_sphere_at_its_closed_form_range():
    """A lone sphere of radius 0.5 m 3 m ahead of a level lidar: the beam straight ahead
    (ring 15 or 16 is nearest the horizon; bin 0) returns where the line meets it."""
    config = preset("forest3d")
    scene = make_scene(spheres=np.array([[3.0, 0.0, 2.0, 0.5]]))
    env = UAVForestEnv(config=config)
    obs, _ = env.reset(seed=0, options={"scene": scene, "start": [0.0, 0.0, 2.0], "goal": GOAL})
    beams = lidar3d.beams(config.lidar)
    for ring in range(32):
        ray = ring * 90
        elevation = beams.elevations[ring]
        # |t d - c|^2 = r^2 with d = (cos e, 0, sin e), c = (3, 0, 0) relative.
        b = 3.0 * math.cos(elevation)
        disc = b * b - (9.0 - 0.25)
        expected = b - math.sqrt(disc) if disc >= 0 else None
        if expected is None:
            assert obs["hits"][ray] == 0.0
        else:
            assert obs["hits"][ray] == 1.0
            assert np.linalg.norm(obs["points"][ray]) == pytest.approx(expected, abs=1e-6)


# ------------------------------------------------------------------ collision


LEAN = math.radians(15.0)
# A trunk leaning 15 degrees back towards the vehicle, its base 3 m ahead on the ground.
LEANING = np.array([[3.0, 0.0, 0.0, 3.0 - 6.0 * math.sin(LEAN), 0.0, 6.0 * math.cos(LEAN), 0.2]])


def test_flying_into_a_leaning_trunk_crashes_at_the_closed_form_substep():
    """At z = 2 the trunk's axis is (3 - x) cos(15 deg) - 2 sin(15 deg) from the point (x,
    0, 2) (its foot on the axis lies inside the segment), so the surface is 0.25 m away at
    x* = 3 - (0.45 + 2 sin 15 deg) / cos 15 deg = 1.998 m; at 1.3 m/s from x = 0 that is
    substep ceil(x* / 0.013) = 154, in step 16, and the collision must come then."""
    env = UAVForestEnv(config=NO_DRAG_3D)
    env.reset(seed=0, options={"scene": make_scene(LEANING), "start": [0, 0, 2.0], "goal": GOAL})
    speed = 1.3
    _set_state(env, [0.0, 0.0, 2.0], [speed, 0.0, 0.0])
    contact = 3.0 - (RADIUS + 0.2 + 2.0 * math.sin(LEAN)) / math.cos(LEAN)
    substep = math.ceil(contact / (speed * SUBSTEP))
    step = math.ceil(substep / 10)
    assert (step, substep) == (16, 154)
    infos = _fly(env, HOVER_LEVEL, 40)
    assert len(infos) == step and infos[-1]["collision"]
    assert not any(info["collision"] for info in infos[:-1])
    end = speed * SUBSTEP * 10 * step
    assert infos[-1]["position"][0] == pytest.approx(end, abs=1e-9)
    # The least clearance of the step is at its end (the distance falls all the way).
    surface = (3.0 - end) * math.cos(LEAN) - 2.0 * math.sin(LEAN) - 0.2
    assert infos[-1]["min_clearance_step"] == pytest.approx(surface, abs=1e-9)
    assert infos[-2]["min_clearance_step"] > RADIUS


def test_flying_into_a_branch_crashes_at_the_closed_form_substep():
    """A thin branch (radius 4 cm) slants across the flight line, its axis crossing
    y = 0 at (2, 0, 2.1): the vehicle flying along x at that height is |x - 2| - 0.04 from
    its surface, 0.25 m at x* = 1.71; at 2 m/s from 0 that is substep 86, in step 9."""
    branch = np.array([[2.0, -2.0, 2.3, 2.0, 2.0, 1.9, 0.04]])
    env = UAVForestEnv(config=NO_DRAG_3D)
    env.reset(seed=0, options={"scene": make_scene(branch), "start": [0, 0, 2.1], "goal": GOAL})
    _set_state(env, [0.0, 0.0, 2.1], [2.0, 0.0, 0.0])
    substep = math.ceil((2.0 - 0.04 - RADIUS) / (2.0 * SUBSTEP))
    assert substep == 86
    infos = _fly(env, HOVER_LEVEL, 40)
    assert len(infos) == 9 and infos[-1]["collision"] and not infos[-1]["is_success"]
    assert infos[-1]["reward_collision"] == -env.config.reward.collision
    assert infos[-1]["min_clearance_step"] == pytest.approx(2.0 - 1.8 - 0.04, abs=1e-9)


def _sloped_terrain(slope=0.1, base=0.5, cell=0.5):
    """A heightfield over the default 3D volume: the plane z = base + slope x."""
    (x0, y0, _), (x1, y1, _) = Forest3DConfig().flight_volume
    nx, ny = round((x1 - x0) / cell), round((y1 - y0) / cell)
    x = x0 + cell * np.arange(nx + 1)
    heights = np.repeat((base + slope * x)[:, None], ny + 1, axis=1)
    return make_scene(heights=heights, origin=(x0, y0), cell=cell)


def test_falling_onto_sloped_terrain_crashes_at_the_closed_form_substep():
    """No thrust, no drag: z(t) = 1.3 - g t^2 / 2, exact under RK4. The plane z = 0.5 +
    0.1 x is (z - 0.5) / sqrt(1.01) from (0, 0, z), 0.25 m at z* = 0.5 + 0.25 sqrt(1.01):
    t* = sqrt(2 (1.3 - z*) / g) = 0.334 s, substep 34, step 4."""
    env = UAVForestEnv(config=NO_DRAG_3D)
    env.reset(seed=0, options={"scene": _sloped_terrain(), "start": [0, 0, 1.3], "goal": GOAL})
    g = NO_DRAG.gravity
    contact = 0.5 + RADIUS * math.sqrt(1.01)
    substep = math.ceil(math.sqrt(2 * (1.3 - contact) / g) / SUBSTEP)
    assert substep == 34
    infos = _fly(env, NO_THRUST, 20)
    assert len(infos) == 4 and infos[-1]["collision"] and not infos[-1]["out_of_bounds"]
    for info, t in zip(infos[-2:], (0.3, 0.4), strict=True):
        z = 1.3 - g * t**2 / 2
        assert info["position"][2] == pytest.approx(z, abs=1e-9)
        # The fall is straight down: the least clearance of a step is at its end.
        assert info["min_clearance_step"] == pytest.approx((z - 0.5) / math.sqrt(1.01), 1e-9)
    assert infos[-2]["min_clearance_step"] > RADIUS


def test_flying_over_a_short_trunk_does_not_crash_and_a_tall_one_does():
    """At 1.8 m over a trunk 1 m tall (radius 0.3) the vehicle passes 0.5 m above its top:
    no collision, and the least clearance is 0.5 m, right over it (x = 5). A trunk 3 m tall
    on the same line stops it where its side is 0.25 m away, x* = 4.45: substep 73."""
    short = np.array([[5.0, 0.0, 0.0, 5.0, 0.0, 1.0, 0.3]])
    env = UAVForestEnv(config=NO_DRAG_3D)
    env.reset(seed=0, options={"scene": make_scene(short), "start": [3, 0, 1.8], "goal": GOAL})
    _set_state(env, [3.0, 0.0, 1.8], [2.0, 0.0, 0.0])
    infos = _fly(env, HOVER_LEVEL, 20)
    assert len(infos) == 20 and not any(info["collision"] for info in infos)
    assert infos[-1]["position"][0] == pytest.approx(7.0, abs=1e-9)
    assert min(info["min_clearance_step"] for info in infos) == pytest.approx(0.5, abs=1e-9)
    tall = short.copy()
    tall[0, 5] = 3.0
    env.reset(seed=0, options={"scene": make_scene(tall), "start": [3, 0, 1.8], "goal": GOAL})
    _set_state(env, [3.0, 0.0, 1.8], [2.0, 0.0, 0.0])
    assert math.ceil((5.0 - 0.3 - RADIUS - 3.0) / (2.0 * SUBSTEP)) == 73
    infos = _fly(env, HOVER_LEVEL, 20)
    assert len(infos) == 8 and infos[-1]["collision"]


def test_hand_built_scene_is_checked():
    env = UAVForestEnv(preset="forest3d")
    scene = make_scene(LEANING)
    with pytest.raises(ValueError, match="valid keys are \\['scene', 'start', 'goal'\\]"):
        env.reset(seed=0, options={"trees": np.zeros((0, 4))})
    with pytest.raises(ValueError, match="from the nearest surface"):
        env.reset(seed=0, options={"scene": scene, "start": [3.0, 0.0, 0.5], "goal": GOAL})
    with pytest.raises(ValueError, match="outside the flight volume"):
        env.reset(seed=0, options={"scene": scene, "start": [0, 0, 2.0], "goal": [50, 0, 2]})
    with pytest.raises(ValueError, match=r"geometry3d\.Scene"):
        env.reset(seed=0, options={"scene": LEANING, "start": [0, 0, 2.0], "goal": GOAL})


# ------------------------------------------------------------------ robustness, 2D-only parts


def test_robustness_options_fly_in_3d_deterministically_and_dead_beams_never_return():
    config = dataclasses.replace(
        preset("forest3d"),
        wind=WindConfig(speed_range=(0.5, 1.5), gust_std=(0.3, 0.3, 0.1)),
        sensor_faults=SensorFaultConfig(
            max_range_scale=(0.8, 1.0), dead_sector=0.8, clutter_probability=0.01,
            range_noise_std=0.01, dropout=0.02,
        ),
        action_delay=(0.0, 0.05),
        mismatch=MismatchConfig(mass=0.1, drag=0.1, thrust=0.1, attitude_time_constant=0.1),
    )  # fmt: skip

    def run():
        env = UAVForestEnv(config=config)
        obs, _ = env.reset(seed=2)
        dead = env.episode_faults.dead
        out = [obs["points"]]
        for _ in range(30):
            obs, _, terminated, _, info = env.step(HOVER_LEVEL)
            assert not obs["hits"][dead].any()
            assert np.abs(obs["points"]).max() <= 5.0
            out.append(obs["points"])
            if terminated:
                break
        return env, out, info

    env, a, info = run()
    _, b, _ = run()
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert env.episode_faults.dead.any() and np.linalg.norm(info["wind"]) > 0
    assert env.true_vehicle.mass != config.vehicle.mass


def test_what_reads_a_2d_forest_fails_with_a_clear_error_in_3d():
    env = UAVForestEnv(preset="forest3d")
    env.reset(seed=0)
    with pytest.raises(NotAvailableIn3DError, match="d\\*") as raised:
        _ = env.forest
    assert isinstance(raised.value, NotImplementedError) and isinstance(raised.value, ValueError)
    with pytest.raises(ValueError, match="2D world"):
        _ = UAVForestEnv(preset="default").forest3d


def test_render_draws_the_3d_world():
    env = UAVForestEnv(preset="forest3d", render_mode="rgb_array")
    env.reset(seed=1)
    env.step(HOVER_LEVEL)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 20  # terrain, shapes, returns


# ------------------------------------------------------------------ UAVForest-v0 unchanged

# blake2b-128 of every observation array, reward and info value of three seeded episodes
# (150 fixed random actions, resets included) per config, recorded on the tree before the
# 3D world was wired in (commit 09a2ce9) with tests/test_env3d.py's _digest.
DIGESTS_BEFORE_3D = {
    "default": "2f1894c86017f8d31a7801d010794f68",
    "dense": "15b331885f7516d31a9442cf0cfac411",
    "robust": "3460c3c92a884e746a339a110447e499",
}


def _configs_2d():
    base = preset("default")
    robust = dataclasses.replace(
        base,
        wind=WindConfig(speed_range=(0.5, 1.5), gust_std=(0.3, 0.3, 0.1)),
        sensor_faults=SensorFaultConfig(
            max_range_scale=(0.8, 1.0), dead_sector=0.5, clutter_probability=0.01,
            range_noise_std=0.01, dropout=0.02,
        ),
        action_delay=(0.0, 0.05),
        mismatch=MismatchConfig(mass=0.1, drag=0.1, thrust=0.1, attitude_time_constant=0.1),
    )  # fmt: skip
    return {"default": base, "dense": preset("dense"), "robust": robust}


def _digest(config, seeds=(0, 1, 7), steps=150):
    digest = hashlib.blake2b(digest_size=16)
    env = UAVForestEnv(config=config)
    for seed in seeds:
        rng = np.random.default_rng(100 + seed)
        actions = (rng.uniform(-1, 1, (steps, 4)) * [0.3, 0.3, 0.3, 1.0]).astype(np.float32)
        obs, info = env.reset(seed=seed)
        records = [(obs, 0.0, info)]
        for action in actions:
            obs, reward, terminated, truncated, info = env.step(action)
            records.append((obs, reward, info))
            if terminated or truncated:
                obs, info = env.reset()
                records.append((obs, 0.0, info))
        for obs, reward, info in records:
            for key in sorted(obs):
                digest.update(key.encode())
                digest.update(np.ascontiguousarray(obs[key]).tobytes())
            digest.update(np.float64(reward).tobytes())
            for key in sorted(info):
                digest.update(key.encode())
                digest.update(np.asarray(info[key], dtype=np.float64).tobytes())
    return digest.hexdigest()


@pytest.mark.parametrize("name", sorted(DIGESTS_BEFORE_3D))
def test_uavforest_v0_is_bit_identical_to_before_the_3d_world(name):
    assert _digest(_configs_2d()[name]) == DIGESTS_BEFORE_3D[name]
