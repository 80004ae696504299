"""UAVForest-v0: API conformance, determinism, bad input, termination, soak."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import uav_nav_gym  # noqa: F401  (registers the env)
from uav_nav_gym import dynamics
from uav_nav_gym.actions import action_to_command
from uav_nav_gym.config import EnvConfig, ForestConfig, LidarConfig, VehicleConfig, preset
from uav_nav_gym.env import UAVForestEnv

SB3_POINTS_NOTE = "observation points has an unconventional shape"


def test_gymnasium_env_checker_passes_without_warnings():
    env = gym.make("UAVForest-v0").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env, skip_render_check=True)


def test_stable_baselines3_env_checker_passes_but_for_the_points_note():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = UAVForestEnv()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env, warn=True)
    unexpected = [str(w.message) for w in caught if SB3_POINTS_NOTE not in str(w.message)]
    assert unexpected == []


def test_string_entry_point_and_presets():
    env = gym.make("uav_nav_gym:UAVForest-v0", preset="paper")
    assert env.unwrapped.config == preset("paper")
    env.close()
    with pytest.raises(ValueError, match="preset='jungle' is unknown"):
        gym.make("UAVForest-v0", preset="jungle")
    with pytest.raises(ValueError, match="not both"):
        UAVForestEnv(preset="sparse", config=EnvConfig())


def _rollout(env, seed, steps, action_seed=123):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    history = [(obs, 0.0, info)]
    for _ in range(steps):
        # Gentle random actions keep the vehicle flying long enough to compare.
        action = (rng.uniform(-1, 1, 4) * np.array([0.1, 0.05, 0.05, 0.3])).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        history.append((obs, reward, info))
        if terminated or truncated:
            obs, info = env.reset()
            history.append((obs, 0.0, info))
    return history


def _assert_same(a, b):
    for (obs_a, rew_a, info_a), (obs_b, rew_b, info_b) in zip(a, b, strict=True):
        for key in obs_a:
            np.testing.assert_array_equal(obs_a[key], obs_b[key])
        assert rew_a == rew_b
        assert info_a.keys() == info_b.keys()
        for key in info_a:
            np.testing.assert_array_equal(info_a[key], info_b[key])


@pytest.mark.parametrize("seed", range(10))
def test_same_seed_is_bit_identical_over_1000_steps(seed):
    _assert_same(_rollout(UAVForestEnv(), seed, 1000), _rollout(UAVForestEnv(), seed, 1000))


def test_seeded_reset_after_other_episodes_equals_a_fresh_env_and_seeds_differ():
    used = UAVForestEnv()
    _rollout(used, 5, 300)
    _assert_same(_rollout(used, 7, 50), _rollout(UAVForestEnv(), 7, 50))
    a, b = UAVForestEnv(), UAVForestEnv()
    a.reset(seed=0)
    b.reset(seed=1)
    assert not np.array_equal(a.forest.trees, b.forest.trees)


def test_noisy_lidar_is_deterministic_given_the_seed():
    config = EnvConfig(lidar=LidarConfig(range_noise_std=0.02, dropout=0.1))
    _assert_same(
        _rollout(UAVForestEnv(config=config), 3, 100), _rollout(UAVForestEnv(config=config), 3, 100)
    )


def test_async_vector_env_equals_sync():
    actions = np.random.default_rng(0).uniform(-0.1, 0.1, size=(30, 4, 4)).astype(np.float32)
    results = []
    for mode in ("sync", "async"):
        envs = gym.make_vec("UAVForest-v0", num_envs=4, vectorization_mode=mode)
        obs, _ = envs.reset(seed=11)
        trace = [obs["points"].copy()]
        for action in actions:
            obs, reward, *_ = envs.step(action)
            trace.append(obs["points"].copy())
            trace.append(reward.copy())
        envs.close()
        results.append(trace)
    for a, b in zip(*results, strict=True):
        np.testing.assert_array_equal(a, b)


def test_make_vec_with_eight_async_envs():
    envs = gym.make_vec("UAVForest-v0", num_envs=8, vectorization_mode="async")
    obs, _ = envs.reset(seed=0)
    assert obs["points"].shape == (8, 1440, 3)
    envs.step(envs.action_space.sample())
    envs.close()


def test_wrong_action_shape_and_non_finite_action_raise_and_keep_state():
    env = UAVForestEnv()
    env.reset(seed=0)
    before = env._state.copy()
    with pytest.raises(ValueError, match=r"shape \(2,\), expected \(4,\)"):
        env.step(np.zeros(2, dtype=np.float32))
    with pytest.raises(ValueError, match=r"indices 2 \(pitch\)"):
        env.step(np.array([0, 0, np.nan, 0], dtype=np.float32))
    np.testing.assert_array_equal(env._state, before)
    assert env._steps == 0


def test_out_of_range_action_is_clipped_exactly():
    a, b = UAVForestEnv(), UAVForestEnv()
    a.reset(seed=2)
    b.reset(seed=2)
    high = a.action_space.high
    out_a = a.step(high + 100)
    out_b = b.step(high)
    for key in out_a[0]:
        np.testing.assert_array_equal(out_a[0][key], out_b[0][key])
    assert out_a[1:4] == out_b[1:4]


def test_unknown_reset_option_is_rejected_by_name():
    with pytest.raises(ValueError, match="'wind'"):
        UAVForestEnv().reset(seed=0, options={"wind": 3.0})


def test_hand_built_scene_is_flown_exactly_and_checked():
    env = UAVForestEnv()
    trees = np.array([[3.0, 0.0, 0.3, 10.0]])
    obs, info = env.reset(
        seed=0, options={"trees": trees, "start": [0.0, 0.0, 1.5], "goal": [8.0, 0.0, 1.5]}
    )
    np.testing.assert_array_equal(env.forest.trees, trees)
    # Facing +x, the beam at azimuth 0 on the level ring sees the trunk at 3 - 0.3 m.
    level_ring = env.config.lidar.channels // 2
    n_az = env.config.lidar.azimuth_bins
    assert env.config.lidar.channels % 2 == 0  # no exactly level ring; use the two nearest
    ranges = np.linalg.norm(
        obs["points"].reshape(-1, n_az, 3)[level_ring - 1 : level_ring + 1, 0], axis=1
    )
    elevation = env.config.lidar.elevation_fov / (env.config.lidar.channels - 1)
    np.testing.assert_allclose(ranges, 2.7 / np.cos(elevation), rtol=1e-5)
    assert info["clearance"] == pytest.approx(2.7)
    with pytest.raises(ValueError, match="start"):
        env.reset(options={"trees": trees, "start": [3.1, 0.0, 1.5], "goal": [8.0, 0.0, 1.5]})


def test_reaching_the_goal_terminates_with_success():
    env = UAVForestEnv()
    env.reset(
        seed=0, options={"trees": np.zeros((0, 4)), "start": [0, 0, 1.5], "goal": [0.3, 0, 1.5]}
    )
    _, _reward, terminated, truncated, info = env.step(np.zeros(4, dtype=np.float32))
    assert terminated and not truncated and info["is_success"]
    assert info["reward_success"] == env.config.reward.success


def test_flying_into_a_tree_terminates_with_collision_penalty():
    env = UAVForestEnv()
    env.reset(
        seed=0,
        options={"trees": np.array([[2.0, 0, 0.4, 10]]), "start": [0, 0, 1.5], "goal": [8, 0, 1.5]},
    )
    forward = np.array([0.05, 0.0, 0.6, 0.0], dtype=np.float32)
    for _ in range(100):
        _, _, terminated, _truncated, info = env.step(forward)
        if terminated:
            break
    assert terminated and info["collision"] and not info["is_success"]
    assert info["reward_collision"] == -env.config.reward.collision
    assert info["position"][0] < 2.0 - 0.4 + 0.2  # stopped at the trunk, not through it


def test_falling_hits_the_ground_and_climbing_leaves_the_volume():
    env = UAVForestEnv()
    env.reset(seed=0)
    for _ in range(100):
        *_, terminated, _, info = env.step(np.array([-1, 0, 0, 0], dtype=np.float32))
        if terminated:
            break
    assert info["collision"] and info["position"][2] < env.config.vehicle.radius
    env.reset(seed=0)
    for _ in range(100):
        *_, terminated, _, info = env.step(np.array([1, 0, 0, 0], dtype=np.float32))
        if terminated:
            break
    assert info["out_of_bounds"] and not info["collision"]


def test_time_limit_truncates():
    config = EnvConfig(time_limit=1.0, forest=ForestConfig(density=0.0))
    env = UAVForestEnv(config=config)
    env.reset(seed=0)
    for step in range(1, 11):
        *_, terminated, truncated, _ = env.step(np.zeros(4, dtype=np.float32))
        assert terminated is False
        assert truncated is (step == 10)


def test_reward_is_the_sum_of_its_terms_and_info_keys_are_stable():
    env = UAVForestEnv()
    _, reset_info = env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(50):
        _, reward, terminated, truncated, info = env.step(
            rng.uniform(-0.2, 0.2, 4).astype(np.float32)
        )
        assert info.keys() == reset_info.keys()
        terms = [v for k, v in info.items() if k.startswith("reward_")]
        assert len(terms) == 9  # progress ... energy, action_rate
        assert reward == sum(terms)
        if terminated or truncated:
            break


@pytest.mark.parametrize("target_speed", [0.5, 1.0, 3.0])
def test_speed_term_is_the_relative_speed_error_of_the_flown_velocity(target_speed):
    """Closed form: in free fall after k steps |v| = g k tau (drag off), so the term is
    -w * |g k tau - v_c| * tau on every step."""
    from uav_nav_gym.config import RewardConfig, VehicleConfig

    vehicle = VehicleConfig(drag=(0.0, 0.0, 0.0))
    config = EnvConfig(vehicle=vehicle, reward=RewardConfig(speed=0.7), target_speed=target_speed)
    env = UAVForestEnv(config=config)
    _, reset_info = env.reset(
        seed=1, options={"trees": np.zeros((0, 4)), "start": [0, 0, 4.5], "goal": [30, 0, 4.5]}
    )
    assert reset_info["reward_speed"] == 0.0
    falling = np.array([-1.0, 0.0, 0.0, 0.0], dtype=np.float32)  # thrust at its floor
    for k in range(1, 6):
        *_, info = env.step(falling)
        speed = 9.81 * k * config.control_period
        assert float(np.linalg.norm(info["velocity"])) == pytest.approx(speed, rel=1e-6)
        expected = -0.7 * abs(speed - target_speed) * config.control_period
        assert info["reward_speed"] == pytest.approx(expected, rel=1e-5)


def test_speed_weight_zero_gives_back_the_reward_without_the_term():
    from uav_nav_gym.config import RewardConfig

    rewards = []
    for weight in (0.0, 2.0):
        env = UAVForestEnv(config=EnvConfig(reward=RewardConfig(speed=weight)))
        env.reset(seed=3)
        step_rewards = []
        for _ in range(20):
            _, reward, *_, info = env.step(np.array([0.2, 0, 0.05, 0], dtype=np.float32))
            step_rewards.append((reward, info["reward_speed"]))
        rewards.append(step_rewards)
    for (plain, zero_term), (weighted, term) in zip(*rewards, strict=True):
        assert zero_term == 0.0 and term < 0.0
        assert weighted == pytest.approx(plain + term, abs=1e-12)


def test_soak_random_steps_stay_finite_and_inside_the_space():
    env = UAVForestEnv(preset="dense")
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(10_000):
        obs, reward, terminated, truncated, _info = env.step(env.action_space.sample())
        assert np.isfinite(reward)
        assert env.observation_space.contains(obs), {
            k: v for k, v in obs.items() if not env.observation_space[k].contains(v)
        }
        if terminated or truncated:
            env.reset()


def test_rgb_array_render_is_a_frame():
    env = gym.make("UAVForest-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(4, dtype=np.float32))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 10  # not a blank image
    env.close()


@pytest.mark.parametrize(
    "bad",
    [
        0.0,
        -1.0,
        5.01,
        float("nan"),
        float("inf"),
        (2.0, 1.0),
        (0.0, 2.0),
        (1.0, 6.0),
        (1.0,),
        True,
        "1",
    ],
)
def test_target_speed_outside_its_range_is_a_value_error_naming_the_field(bad):
    with pytest.raises(ValueError, match="target_speed"):
        EnvConfig(target_speed=bad)


def test_target_speed_is_observed_and_a_range_is_drawn_without_changing_the_forest():
    fixed = UAVForestEnv(config=EnvConfig(target_speed=2.5))
    obs, _ = fixed.reset(seed=3)
    assert obs["target_speed"].shape == (1,) and obs["target_speed"].dtype == np.float32
    assert obs["target_speed"][0] == np.float32(2.5)
    assert fixed.observation_space.contains(obs)
    ranged = UAVForestEnv(config=EnvConfig(target_speed=(0.5, 4.0)))
    speeds = set()
    for seed in range(20):
        obs_r, _ = ranged.reset(seed=seed)
        fixed.reset(seed=seed)
        np.testing.assert_array_equal(ranged.forest.trees, fixed.forest.trees)
        assert 0.5 <= obs_r["target_speed"][0] <= 4.0
        speeds.add(float(obs_r["target_speed"][0]))
        again, _ = ranged.reset(seed=seed)
        assert again["target_speed"][0] == obs_r["target_speed"][0]
    assert len(speeds) == 20


def test_default_target_speed_is_the_papers_reference_in_every_preset():
    from uav_nav_gym.config import PRESET_NAMES, preset

    for name in PRESET_NAMES:
        assert preset(name).target_speed == 1.0


# --------------------------------------------------------------------------------------
# Nothing tunnels: trunks, the ground and the ceiling are checked along the physics
# substeps. Each case starts the vehicle in a state set by hand on a drag-free vehicle, so
# its path over the step is a closed-form polynomial that RK4 integrates exactly.
# --------------------------------------------------------------------------------------

NO_DRAG = VehicleConfig(drag=(0.0, 0.0, 0.0))
THIN = VehicleConfig(drag=(0.0, 0.0, 0.0), radius=0.02)
HOVER_LEVEL = np.zeros(4, dtype=np.float32)  # thrust m g, level: no acceleration at all
FULL_THRUST = np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32)  # T = 2 m g: +g net, up
NO_THRUST = np.array([-1.0, 0.0, 0.0, 0.0], dtype=np.float32)  # T = 0: -g net, down
# A trunk 1 cm thick, 0.825 m ahead of a 2 cm vehicle at 15 m/s: 1.5 m per control step,
# 0.15 m per 100 Hz substep.
THIN_TRUNK = np.array([[0.825, 0.0, 0.01, 10.0]])
THIN_SCENE = {"trees": THIN_TRUNK, "start": [0.0, 0.0, 1.5], "goal": [20.0, 0.0, 1.5]}


def _set_state(env, position, velocity, euler=(0.0, 0.0, 0.0)):
    env.unwrapped._state = dynamics.make_state(
        np.asarray(position, float), np.asarray(velocity, float), np.asarray(euler, float)
    )


def test_a_fast_vehicle_cannot_tunnel_through_a_thin_trunk():
    """At 15 m/s the step starts at x = 0 and ends at x = 1.5, the substeps at x = 0.15 k:
    the nearest of them is 0.075 m from the trunk's axis, more than the 0.03 m of trunk
    plus vehicle radius, and so is the end. The path itself runs through the trunk, so
    the step must end in a collision."""
    env = UAVForestEnv(config=EnvConfig(vehicle=THIN))
    env.reset(seed=0, options=THIN_SCENE)
    _set_state(env, [0.0, 0.0, 1.5], [15.0, 0.0, 0.0])
    contact = THIN_TRUNK[0, 2] + THIN.radius
    substep_x = 15.0 * 0.01 * np.arange(11)
    assert np.abs(substep_x - THIN_TRUNK[0, 0]).min() > contact  # the case is not trivial
    _, _, terminated, _, info = env.step(HOVER_LEVEL)
    assert info["position"][0] == pytest.approx(1.5)  # closed form: x = 15 t
    assert info["clearance"] > contact  # the end of the step is clear of the trunk
    assert terminated and info["collision"]
    assert info["min_clearance_step"] < THIN.radius


def test_a_dip_below_the_ground_within_a_step_is_a_collision():
    """z(t) = z0 + vz t + g t^2 / 2 under full thrust (T = 2 m g, net +g): from z0 = 0.255
    at vz = -g/20 the lowest point, z0 - vz^2 / (2 g) = 0.2427 m, comes at t = 0.05 s (the
    5th of 10 substeps) and the step ends at z0 again, above the 0.25 m radius."""
    env = UAVForestEnv(config=EnvConfig(vehicle=NO_DRAG))
    env.reset(seed=0)
    g, z0 = NO_DRAG.gravity, 0.255
    _set_state(env, [0.0, 0.0, z0], [0.0, 0.0, -g / 20])
    lowest = z0 - (g / 20) ** 2 / (2 * g)
    assert lowest < NO_DRAG.radius < z0
    _, _, terminated, _, info = env.step(FULL_THRUST)
    assert info["position"][2] == pytest.approx(z0, abs=1e-6)  # back up at the end
    assert terminated and info["collision"] and not info["is_success"]


def test_a_hop_over_the_ceiling_within_a_step_leaves_the_volume():
    """The mirror case with no thrust (net -g): from 1 cm under the ceiling at +g/20 the
    vehicle peaks 1.23 cm higher, above the ceiling, at t = 0.05 s and is back at the end."""
    config = EnvConfig(vehicle=NO_DRAG)
    env = UAVForestEnv(config=config)
    env.reset(seed=0)
    g, z0 = NO_DRAG.gravity, config.ceiling - 0.01
    _set_state(env, [0.0, 0.0, z0], [0.0, 0.0, g / 20])
    assert z0 + (g / 20) ** 2 / (2 * g) > config.ceiling
    _, _, terminated, _, info = env.step(NO_THRUST)
    assert info["position"][2] == pytest.approx(z0, abs=1e-6) and info["position"][2] < 5.0
    assert terminated and info["out_of_bounds"] and not info["collision"]


def test_min_clearance_step_is_the_minimum_along_a_closed_form_path_past_a_trunk():
    """Rolled by phi at thrust m g / cos(phi) without drag, the vehicle flies the parabola
    p(t) = p0 + v0 t + a t^2 / 2 with a = (0, -g tan(phi), 0). At 5 m/s the trunk's closest
    approach falls in the middle of a step, so the end-of-step clearance overstates it;
    brute-force sampling of the parabola (2,001 points per step) gives the truth."""
    config = EnvConfig(vehicle=NO_DRAG)
    trunk = np.array([1.25, 0.6, 0.2, 10.0])
    env = UAVForestEnv(config=config)
    env.reset(seed=0, options={"trees": trunk[None], "start": [0, 0, 1.5], "goal": [20, 0, 1.5]})
    phi = 0.1 * NO_DRAG.max_tilt
    thrust = NO_DRAG.hover_thrust / math.cos(phi)
    action = np.array(
        [(thrust - NO_DRAG.hover_thrust) / (NO_DRAG.max_thrust - NO_DRAG.hover_thrust), 0.1, 0, 0],
        dtype=np.float32,
    )
    command = action_to_command(action, NO_DRAG)  # float32 action: use its exact command
    p0, v0 = np.array([0.0, 0.0, 1.5]), np.array([5.0, 0.0, 0.0])
    _set_state(env, p0, v0, euler=(command.roll, 0.0, 0.0))
    # z_B = Rx(roll) e_z = (0, -sin, cos): the rotor acceleration minus gravity.
    a = np.array(
        [
            0.0,
            -command.thrust / NO_DRAG.mass * math.sin(command.roll),
            command.thrust / NO_DRAG.mass * math.cos(command.roll) - NO_DRAG.gravity,
        ]
    )
    tau = config.control_period
    swept, ends, truth = [], [], []
    for k in range(6):
        _, _, terminated, _, info = env.step(action)
        assert not terminated
        t = np.linspace(k * tau, (k + 1) * tau, 2001)[:, None]
        path = p0 + v0 * t + 0.5 * a * t**2
        assert info["position"] == pytest.approx(path[-1], abs=1e-9)
        truth.append(np.min(np.hypot(path[:, 0] - trunk[0], path[:, 1] - trunk[1]) - trunk[2]))
        swept.append(info["min_clearance_step"])
        ends.append(info["clearance"])
    # The samples are at most 5 cm apart on a path 0.4 m from the trunk: within 1 mm.
    np.testing.assert_allclose(swept, truth, atol=1e-3)
    assert all(s >= t - 1e-6 for s, t in zip(swept, truth, strict=True))  # never below
    assert min(ends) - min(truth) > 0.03  # what the end-of-step minimum would have said
