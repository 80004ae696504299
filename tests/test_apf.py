"""The APF baseline: reaches goals, stays finite, never raises, takes options by name."""

from dataclasses import replace

import numpy as np
import pytest
from cruise import CRUISE_COURSE, cruise_speed

from planners import make_policy
from planners.apf import ApfPolicy
from uav_nav_gym.config import EnvConfig, preset
from uav_nav_gym.env import UAVForestEnv
from uav_nav_gym.rollout import run_episode

EMPTY = {"trees": np.zeros((0, 4)), "start": [0.0, 0.0, 1.5], "goal": [12.0, 3.0, 2.0]}


def test_reaches_the_goal_in_an_empty_scene():
    env = UAVForestEnv()
    record = run_episode(env, make_policy("apf", env.vehicle_spec), seed=0, options=EMPTY)
    assert record.metrics.success
    straight = np.linalg.norm(np.subtract(EMPTY["goal"], EMPTY["start"]))
    assert record.metrics.path_length < straight + 0.5


def test_goes_around_a_single_trunk_on_the_line():
    env = UAVForestEnv()
    scene = {"trees": np.array([[6.0, 0.0, 0.3, 10.0]]), "start": [0, 0, 1.5], "goal": [12, 0, 1.5]}
    record = run_episode(env, make_policy("apf", env.vehicle_spec), seed=0, options=scene)
    assert record.metrics.success and not record.metrics.collision
    assert record.metrics.min_clearance > env.config.vehicle.radius


def test_outputs_are_finite_at_the_goal_and_on_top_of_a_point():
    env = UAVForestEnv()
    policy = make_policy("apf", env.vehicle_spec)
    obs, _ = env.reset(seed=0)
    at_goal = dict(obs, position=obs["goal"].copy())
    assert np.all(np.isfinite(policy.act(at_goal)))
    on_point = dict(obs)
    on_point["hits"] = np.ones_like(obs["hits"])
    on_point["points"] = np.zeros_like(obs["points"])  # every return at the vehicle centre
    action = policy.act(on_point)
    assert np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1)


def test_a_trap_ends_as_a_timeout_not_an_exception():
    # A cup of trunks open away from the goal: a potential field's classic local minimum.
    angles = np.linspace(-1.2, 1.2, 9)
    cup = np.stack(
        [4 + 1.6 * np.cos(angles), 1.6 * np.sin(angles), np.full(9, 0.35), np.full(9, 10.0)], axis=1
    )
    short = UAVForestEnv(config=replace(preset("default"), time_limit=20.0))
    scene = {"trees": cup, "start": [3.0, 0.0, 1.5], "goal": [12.0, 0.0, 1.5]}
    record = run_episode(short, make_policy("apf", short.vehicle_spec), seed=0, options=scene)
    assert record.metrics.timeout or record.metrics.success
    assert not record.metrics.collision


def test_options_are_validated_by_name():
    env = UAVForestEnv()
    policy = make_policy("apf", env.vehicle_spec, cruise_speed=1.2)
    assert isinstance(policy, ApfPolicy) and policy.parameters.cruise_speed == 1.2
    with pytest.raises(ValueError, match="cruise_sped"):
        make_policy("apf", env.vehicle_spec, cruise_sped=1.2)
    with pytest.raises(ValueError, match="apf, mpc, ppo"):
        make_policy("rrt", env.vehicle_spec)
    with pytest.raises(ValueError, match="cruise_speed"):
        make_policy("apf", env.vehicle_spec, cruise_speed=-1.0)


def test_policy_receives_only_the_observation():
    env = UAVForestEnv()
    seen = []

    class Spy(ApfPolicy):
        def act(self, obs):
            seen.append(set(obs))
            return super().act(obs)

    run_episode(env, Spy(env.vehicle_spec), seed=0, options=EMPTY)
    assert seen and all(keys == set(env.observation_space.spaces) for keys in seen)


@pytest.mark.parametrize("preset", ["sparse"])
def test_success_rate_on_seeded_forests(preset):
    env = UAVForestEnv(preset=preset)
    policy = make_policy("apf", env.vehicle_spec)
    outcomes = [run_episode(env, policy, seed=seed).metrics for seed in range(500, 520)]
    assert sum(m.collision for m in outcomes) == 0
    assert sum(m.success for m in outcomes) >= 17


@pytest.mark.parametrize("speed", [1.0, 2.0, 3.0])
def test_holds_the_commanded_speed_in_an_empty_forest(speed):
    env = UAVForestEnv(config=replace(EnvConfig(), target_speed=speed))
    policy = make_policy("apf", env.vehicle_spec)
    record = run_episode(env, policy, seed=0, options=CRUISE_COURSE)
    assert record.metrics.success
    assert policy.episode_parameters.cruise_speed == pytest.approx(speed)
    assert cruise_speed(record) == pytest.approx(speed, rel=0.05)


def test_explicit_cruise_speed_overrides_the_observation_and_a_missing_key_falls_back():
    config = replace(EnvConfig(), target_speed=3.0)
    env = UAVForestEnv(config=config)
    obs, _ = env.reset(seed=0)
    explicit = make_policy("apf", env.vehicle_spec, cruise_speed=1.5)
    explicit.act(obs)
    assert explicit.episode_parameters.cruise_speed == 1.5
    observed = make_policy("apf", env.vehicle_spec)
    observed.act(obs)
    assert observed.episode_parameters.cruise_speed == pytest.approx(3.0)
    assert observed.episode_parameters.max_speed == pytest.approx(6.0)
    fallback = make_policy("apf", env.vehicle_spec)
    fallback.act({k: v for k, v in obs.items() if k != "target_speed"})
    assert fallback.episode_parameters.cruise_speed == 1.0


def test_speed_rule_scales_the_field_above_1_m_per_s():
    # docs/pilots.md, "APF": with s = v_ref / 1 m/s >= 1, distances x s, repulsion gain x s^4,
    # acceleration limit x s; at 2 m/s: 1.0 m influence, 1.0 m slowdown, 3.0 m arrival,
    # gain 0.12 * 16 = 1.92, 6 m/s^2.
    env = UAVForestEnv(config=replace(EnvConfig(), target_speed=2.0))
    obs, _ = env.reset(seed=0)
    policy = make_policy("apf", env.vehicle_spec)
    policy.act(obs)
    p = policy.episode_parameters
    assert (p.influence_distance, p.slowdown_distance) == pytest.approx((1.0, 1.0))
    assert p.arrival_distance == pytest.approx(3.0) and p.repulsion_gain == pytest.approx(1.92)
    assert p.max_acceleration == pytest.approx(6.0) and p.vortex_gain == 3.0
    fixed = make_policy("apf", env.vehicle_spec, adapt_to_speed=False)
    fixed.act(obs)
    assert fixed.episode_parameters.influence_distance == 0.5
    assert fixed.episode_parameters.cruise_speed == pytest.approx(2.0)
    explicit = make_policy("apf", env.vehicle_spec, influence_distance=0.7)
    explicit.act(obs)
    assert explicit.episode_parameters.influence_distance == 0.7
    with pytest.raises(ValueError, match="adapt_to_speed"):
        make_policy("apf", env.vehicle_spec, adapt_to_speed="yes")


def _one_scan(env, world_points) -> dict:
    """An observation at hover with the given world-frame returns (identity attitude)."""
    obs, _ = env.reset(seed=0)
    obs = dict(obs)
    n = len(world_points)
    points = np.zeros_like(obs["points"])
    hits = np.zeros_like(obs["hits"])
    points[:n] = np.asarray(world_points) - obs["position"]
    hits[:n] = 1.0
    obs["points"], obs["hits"] = points, hits
    obs["attitude"] = np.array([1.0, 0.0, 0.0, 0.0], dtype=obs["attitude"].dtype)
    return obs


def test_sector_repulsion_pushes_once_per_sector_by_its_nearest_return():
    env = UAVForestEnv()
    spec = env.vehicle_spec
    field = {"persistence_distance": 0.0, "vortex_gain": 0.0}
    position = env.reset(seed=0)[0]["position"].astype(float)
    # Three returns in one azimuth sector ahead (x), 0.5, 0.55 and 0.6 m from the centre.
    ahead = [position + np.array([d, 0.0, 0.0]) for d in (0.5, 0.55, 0.6)]
    sectors = make_policy("apf", spec, repulsion="sectors", **field)
    sectors.reset(0)
    push, closest = sectors._repulsion(_one_scan(env, ahead), position, np.array([1.0, 0, 0]))
    p = sectors.episode_parameters
    rho = 0.5 - spec.radius
    khatib = p.repulsion_gain * (1.0 / rho - 1.0 / p.influence_distance) / rho**2
    # The observation holds float32 points: agreement to float32 rounding.
    assert closest == pytest.approx(rho, rel=1e-5)
    assert push == pytest.approx([-khatib, 0.0, 0.0], rel=1e-5, abs=1e-6)
    # The ring sum averages all three over the lidar's channels instead.
    rings = make_policy("apf", spec, **field)
    rings.reset(0)
    summed, _ = rings._repulsion(_one_scan(env, ahead), position, np.array([1.0, 0, 0]))
    expected = 0.0
    for d in (0.5, 0.55, 0.6):
        r = d - spec.radius
        if r < p.influence_distance:
            expected += p.repulsion_gain * (1.0 / r - 1.0 / p.influence_distance) / r**2
    assert summed == pytest.approx([-expected / spec.lidar.channels, 0.0, 0.0], rel=1e-5, abs=1e-6)
    # A return above pushes down (the field is 3D), in its own sector's share.
    above = [position + np.array([0.05, 0.0, 0.5])]
    down, _ = sectors._repulsion(_one_scan(env, above), position, np.array([1.0, 0, 0]))
    assert down[2] < 0 and abs(down[2]) > abs(down[0])


def test_an_unknown_repulsion_mode_is_refused():
    with pytest.raises(ValueError, match="repulsion='ring' is invalid"):
        make_policy("apf", UAVForestEnv().vehicle_spec, repulsion="ring")
