"""Per-episode robustness draws: ranges, the chance an episode has each option, and the
robust training distribution, against independent laws and against configs built the
old way (a fixed severity)."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from scipy import stats

from evaluation.conditions import get_condition
from uav_nav_gym import config as config_module
from uav_nav_gym.config import (
    EnvConfig,
    LidarConfig,
    MismatchConfig,
    SensorFaultConfig,
    WindConfig,
    robust_training_config,
)
from uav_nav_gym.env import UAVForestEnv
from uav_nav_gym.vec_env import BatchedVecEnv
from uav_nav_gym.wind import WindField

EMPTY = {"trees": np.zeros((0, 4)), "start": [0.0, 0.0, 2.0], "goal": [25.0, 0.0, 2.0]}
# A ring of trunks around the start: every level-ish beam returns within 1.2-2.4 m.
RING = np.array(
    [
        [1.8 * math.cos(a), 1.8 * math.sin(a), 0.55, 10.0]
        for a in np.linspace(0, 2 * math.pi, 12, endpoint=False)
    ]
)
# A KS or chi-square p-value below this fails (about 1 in 10,000 for a correct draw).
P_FLOOR = 1e-4
SB3_POINTS_NOTE = "observation points has an unconventional shape"


def _draws(config: EnvConfig, read, episodes: int = 400) -> np.ndarray:
    """``read(env)`` after each of ``episodes`` seeded resets."""
    env = UAVForestEnv(config=config)
    values = []
    for seed in range(episodes):
        env.reset(seed=seed)
        values.append(read(env))
    return np.array(values)


def _uniform_p(values: np.ndarray, low: float, high: float) -> float:
    return stats.kstest(values, stats.uniform(loc=low, scale=high - low).cdf).pvalue


def _trace(config: EnvConfig, seed: int = 3, steps: int = 300, options=None) -> list:
    """Observations and rewards of ``steps`` seeded random steps, across resets."""
    env = UAVForestEnv(config=config)
    obs, _ = env.reset(seed=seed, options=options)
    rng = np.random.default_rng(7)
    trace = [obs]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(
            rng.uniform(-0.4, 0.4, 4).astype(np.float32)
        )
        trace.append((obs, reward, info["wind"], info["velocity"]))
        if terminated or truncated:
            obs, _ = env.reset(options=options)
            trace.append(obs)
    return trace


def _assert_same_trace(a: list, b: list) -> None:
    assert len(a) == len(b)
    for index, (x, y) in enumerate(zip(a, b, strict=True)):
        for left, right in zip(
            x.values() if isinstance(x, dict) else x,
            y.values() if isinstance(y, dict) else y,
            strict=True,
        ):
            if isinstance(left, dict):
                for key in left:
                    assert np.array_equal(left[key], right[key]), f"entry {index}: {key}"
            else:
                assert np.array_equal(left, right), f"entry {index}"


# ------------------------------------------------------------------ ranges: their laws
@pytest.mark.parametrize(
    ("field", "low", "high"),
    [
        ("dead_sector", 0.2, 1.1),
        ("clutter_probability", 0.0, 0.02),
        ("range_noise_std", 0.005, 0.05),
        ("dropout", 0.0, 0.2),
    ],
)
def test_a_fault_severity_range_is_drawn_uniformly_per_episode(field, low, high):
    config = EnvConfig(sensor_faults=SensorFaultConfig(**{field: (low, high)}))
    values = _draws(config, lambda env: getattr(env.episode_faults, field))
    assert low <= values.min() and values.max() <= high
    assert values.min() < low + 0.03 * (high - low) and values.max() > high - 0.03 * (high - low)
    assert _uniform_p(values, low, high) > P_FLOOR


def test_a_drawn_dead_sector_silences_the_beams_of_its_width():
    # Brute force over the beams: per ring, the dead bins span the drawn width (4 deg bins).
    config = EnvConfig(sensor_faults=SensorFaultConfig(dead_sector=(0.3, 1.5)))
    env = UAVForestEnv(config=config)
    lidar = env.config.lidar
    bin_width = 2 * math.pi / lidar.azimuth_bins
    for seed in range(20):
        obs, _ = env.reset(seed=seed, options={**EMPTY, "trees": RING})
        width = env.episode_faults.dead_sector
        dead_per_ring = (obs["hits"] == 0.0).reshape(lidar.channels, -1).sum(axis=1)
        assert abs(dead_per_ring.max() - width / bin_width) <= 1.0


def test_episode_noise_and_dropout_combine_with_the_lidars_as_independent_sources():
    # Lidar std 3 cm and dropout 10%, faults 4 cm and 20%: the scan's error std is
    # hypot(3, 4) = 5 cm and its loss rate 1 - 0.9 * 0.8 = 28% (closed forms).
    lidar = LidarConfig(range_noise_std=0.03, dropout=0.1)
    faults = SensorFaultConfig(range_noise_std=0.04, dropout=0.2)
    clean_env = UAVForestEnv(config=EnvConfig())
    clean, _ = clean_env.reset(seed=0, options={**EMPTY, "trees": RING})
    returned = clean["hits"] == 1.0
    clean_ranges = np.linalg.norm(clean["points"].astype(np.float64), axis=1)
    env = UAVForestEnv(config=EnvConfig(lidar=lidar, sensor_faults=faults))
    env.reset(seed=0, options={**EMPTY, "trees": RING})
    errors, lost = [], []
    for _ in range(30):  # hovering still: the clean scan stays the same
        obs = env.step(np.zeros(4, np.float32))[0]
        kept = returned & (obs["hits"] == 1.0)
        ranges = np.linalg.norm(obs["points"].astype(np.float64), axis=1)
        errors.append(ranges[kept] - clean_ranges[kept])
        lost.append(1.0 - kept[returned].mean())
    errors = np.concatenate(errors)
    # Clipping at 0 and 3 m never acts on returns at 1.2-2.4 m with 5 cm noise.
    assert np.std(errors) == pytest.approx(0.05, rel=0.03)
    assert np.mean(lost) == pytest.approx(0.28, rel=0.03)


def test_a_drawn_wind_gust_scales_with_the_drawn_mean_speed():
    # Stationary std of each gust component over a long episode, against fraction * speed
    # (the speed being the drawn mean's norm), as tests/test_wind.py measures gust_std.
    fraction = np.array([0.3, 0.2, 0.1])
    wind = WindConfig(
        speed_range=(1.0, 3.0), gust_fraction=tuple(fraction), gust_time_constant=0.25
    )
    for seed in (0, 1):
        rng = np.random.default_rng(seed)
        field = WindField(wind, 0.01, 10, rng)
        gusts = np.concatenate([field.advance(rng).copy() for _ in range(20_000)]) - field.mean
        # Effective sample size ~ 4,900 (AR(1), a = exp(-0.04)): the std is known to ~1%.
        expected = fraction * float(np.linalg.norm(field.mean))
        np.testing.assert_allclose(gusts.std(axis=0), expected, rtol=0.05)


def test_mismatch_bounds_drawn_per_episode_give_the_product_law():
    # Bound b ~ U(0, B), error e = b u with u ~ U(-1, 1): P(|e| <= x) = x/B (1 + ln(B/x)).
    bound = 0.3
    config = EnvConfig(mismatch=MismatchConfig(mass=(0.0, bound), thrust=0.1))
    errors = np.abs(_draws(config, lambda env: env.true_vehicle.mass / 1.0 - 1.0, 600))
    thrusts = _draws(config, lambda env: env.true_vehicle.thrust_scale, 600)

    def cdf(x: np.ndarray) -> np.ndarray:
        x = np.clip(x, 1e-300, bound)
        return x / bound * (1.0 + np.log(bound / x))

    assert errors.max() <= bound
    assert stats.kstest(errors, cdf).pvalue > P_FLOOR
    # A fixed bound beside it keeps the uniform law of the error.
    assert _uniform_p(thrusts, 0.9, 1.1) > P_FLOOR


def test_a_delay_range_is_drawn_per_episode_and_rounded_up_to_substeps():
    # Delay ~ U(0, 0.1) s rounded up to 10 ms substeps: 1 .. 10 substeps, each with chance
    # 1/10 (0 has probability zero).
    config = EnvConfig(action_delay=(0.0, 0.1))
    substeps = _draws(config, lambda env: env.action_delay_substeps, 500)
    counts = np.bincount(substeps, minlength=11)
    assert counts[0] == 0 and counts.sum() == 500
    assert stats.chisquare(counts[1:]).pvalue > P_FLOOR


def test_the_drawn_delay_is_the_delay_flown():
    fine = EnvConfig(control_period=0.01, physics_rate=100.0, time_limit=60.0)
    ranged = dataclasses.replace(fine, action_delay=(0.0, 0.08))
    actions = np.random.default_rng(0).uniform(-0.3, 0.3, (40, 4)).astype(np.float32)
    env = UAVForestEnv(config=ranged)
    for seed in range(4):
        env.reset(seed=seed, options=EMPTY)
        k = env.action_delay_substeps
        fixed = UAVForestEnv(config=dataclasses.replace(fine, action_delay=0.01 * k))
        fixed.reset(seed=seed, options=EMPTY)
        for action in actions:
            assert np.array_equal(
                env.step(action)[4]["position"], fixed.step(action)[4]["position"]
            )


# ------------------------------------------------------------------ the chance per episode
def _has_wind(env: UAVForestEnv) -> bool:
    return bool(np.any(env.mean_wind))


def _has_mismatch(env: UAVForestEnv) -> bool:
    return env.true_vehicle.mass != env.config.vehicle.mass


def _has_faults(env: UAVForestEnv) -> bool:
    return env.episode_faults is not None


def _has_delay(env: UAVForestEnv) -> bool:
    return env.action_delay_substeps > 0


ONE_OF_EACH = {
    "wind": (
        lambda p: EnvConfig(wind=WindConfig(speed_range=(1.0, 2.0), probability=p)),
        _has_wind,
    ),
    "mismatch": (
        lambda p: EnvConfig(mismatch=MismatchConfig(mass=0.2, probability=p)),
        _has_mismatch,
    ),
    "faults": (
        lambda p: EnvConfig(sensor_faults=SensorFaultConfig(dead_sector=1.0, probability=p)),
        _has_faults,
    ),
    "delay": (lambda p: EnvConfig(action_delay=0.05, action_delay_probability=p), _has_delay),
}


@pytest.mark.parametrize("option", list(ONE_OF_EACH))
@pytest.mark.parametrize("probability", [0.0, 0.3, 1.0])
def test_each_option_is_on_in_the_configured_share_of_episodes(option, probability):
    build, has = ONE_OF_EACH[option]
    on = _draws(build(probability), has, 500)
    assert stats.binomtest(int(on.sum()), on.size, probability).pvalue > P_FLOOR
    if probability in (0.0, 1.0):
        assert on.all() == (probability == 1.0) and on.any() == (probability == 1.0)


@pytest.mark.parametrize("option", list(ONE_OF_EACH))
def test_an_episode_without_its_option_is_that_seeds_nominal_episode_bit_for_bit(option):
    build, has = ONE_OF_EACH[option]
    config = build(0.5)
    env = UAVForestEnv(config=config)
    off = [seed for seed in range(40) if (env.reset(seed=seed), not has(env))[1]][:3]
    assert off, "some seeds must draw the option off"
    for seed in off:
        # The nominal env is the reference: same forest, same flight; only the chance
        # was drawn (the trace's obs, rewards, wind and velocity are all compared).
        a = _trace(config, seed=seed, steps=120, options={**EMPTY, "trees": RING})
        b = _trace(EnvConfig(), seed=seed, steps=120, options={**EMPTY, "trees": RING})
        _assert_same_trace(a[:20], b[:20])


# ------------------------------------------------------------------ old configs unchanged
FIXED_AND_DEGENERATE = [
    (
        EnvConfig(sensor_faults=SensorFaultConfig(dead_sector=0.8, clutter_probability=0.02)),
        EnvConfig(
            sensor_faults=SensorFaultConfig(
                dead_sector=(0.8, 0.8), clutter_probability=(0.02, 0.02), probability=1.0
            )
        ),
    ),
    (
        EnvConfig(mismatch=MismatchConfig(mass=0.2, drag=0.1, thrust=0.2)),
        EnvConfig(mismatch=MismatchConfig(mass=(0.2, 0.2), drag=0.1, thrust=(0.2, 0.2))),
    ),
    (EnvConfig(action_delay=0.05), EnvConfig(action_delay=(0.05, 0.05))),
    # The robust suite's wind2 built the old way (gust_std = 25% / 25% / 12.5% of 2 m/s)
    # against the same gusts as a fraction of the drawn mean speed.
    (
        EnvConfig(
            wind=WindConfig(
                speed_range=(2.0, 2.0), gust_std=(0.5, 0.5, 0.25), gust_time_constant=1.0
            )
        ),
        EnvConfig(
            wind=WindConfig(
                speed_range=(2.0, 2.0), gust_fraction=(0.25, 0.25, 0.125), gust_time_constant=1.0
            )
        ),
    ),
    (
        EnvConfig(lidar=LidarConfig(range_noise_std=0.02, dropout=0.05)),
        EnvConfig(
            lidar=LidarConfig(range_noise_std=0.02, dropout=0.05),
            sensor_faults=SensorFaultConfig(range_noise_std=(0.0, 0.0), dropout=0.0),
        ),
    ),
]


@pytest.mark.parametrize(
    ("old", "new"), FIXED_AND_DEGENERATE, ids=["faults", "mismatch", "delay", "wind", "noise"]
)
def test_a_fixed_or_degenerate_range_flies_the_episodes_of_the_old_config_bit_for_bit(old, new):
    _assert_same_trace(_trace(old), _trace(new))
    a, b = UAVForestEnv(config=old), UAVForestEnv(config=new)
    a.reset(seed=11)
    b.reset(seed=11)
    assert a.np_random.bit_generator.state == b.np_random.bit_generator.state  # no extra draw


# ------------------------------------------------------------- the robust training distribution
ROBUST = robust_training_config()


def test_the_robust_training_distribution_covers_the_suites_target_conditions():
    # The evaluation's own conditions (evaluation/conditions.py), applied to the nominal
    # config: each severity must lie inside what robust training draws.
    nominal = EnvConfig()
    wind2 = get_condition("wind2").apply(nominal).wind
    speed = wind2.speed_range[1]
    low, high = ROBUST.wind.speed_range
    assert low <= wind2.speed_range[0] and speed <= high
    gusts = np.array(ROBUST.wind.gust_std) + np.array(ROBUST.wind.gust_fraction) * speed
    np.testing.assert_allclose(gusts, wind2.gust_std)
    assert ROBUST.wind.gust_time_constant == wind2.gust_time_constant
    moderate = get_condition("faults_moderate").apply(nominal)
    faults, trained = moderate.sensor_faults, ROBUST.sensor_faults
    assert trained.max_range_scale[0] <= faults.max_range_scale[0]
    assert faults.max_range_scale[1] <= trained.max_range_scale[1] == 1.0
    for name in ("dead_sector", "clutter_probability"):
        assert config_module.severity_range(getattr(trained, name)) == pytest.approx(
            (0.0, getattr(faults, name))
        ), name
    assert trained.clutter_range == faults.clutter_range
    # The suite's noise and dropout sit on the lidar; training draws them as faults.
    assert config_module.severity_range(trained.range_noise_std) == pytest.approx(
        (0.0, moderate.lidar.range_noise_std)
    )
    assert config_module.severity_range(trained.dropout) == pytest.approx(
        (0.0, moderate.lidar.dropout)
    )
    assert ROBUST.lidar == nominal.lidar
    latency = get_condition("latency50").apply(nominal).action_delay
    assert ROBUST.action_delay_range[0] <= latency <= ROBUST.action_delay_range[1]
    assert ROBUST.action_delay_range[1] >= get_condition("latency100").apply(nominal).action_delay
    mismatch = get_condition("mismatch20").apply(nominal).mismatch
    for name in config_module.MISMATCH_PARAMETERS:
        assert getattr(mismatch, name) <= ROBUST.mismatch.upper(name) <= 0.3 + 1e-12


def test_robust_training_keeps_the_base_configs_forest_reward_and_task():
    base = dataclasses.replace(
        config_module.preset("dense"), target_speed=(0.5, 4.0), time_limit=60.0
    )
    robust = robust_training_config(base)
    for name in ("forest", "vehicle", "lidar", "reward", "target_speed", "time_limit"):
        assert getattr(robust, name) == getattr(base, name), name
    assert robust_training_config() == robust_training_config(EnvConfig())


def test_robust_training_has_each_option_in_half_the_episodes_independently():
    flags = _draws(
        ROBUST, lambda env: [_has_wind(env), _has_mismatch(env), _has_faults(env), _has_delay(env)],
        800,
    )  # fmt: skip
    for column, name in enumerate(("wind", "mismatch", "faults", "delay")):
        assert stats.binomtest(int(flags[:, column].sum()), 800, 0.5).pvalue > P_FLOOR, name
    # All 16 combinations equally likely (independence): 1 in 16 episodes is nominal.
    combination = flags @ (1 << np.arange(4))
    counts = np.bincount(combination, minlength=16)
    assert stats.chisquare(counts).pvalue > P_FLOOR
    assert counts[0] > 0


def test_robust_training_severities_cover_their_ranges():
    env = UAVForestEnv(config=ROBUST)
    speeds, sectors, delays = [], [], []
    for seed in range(600):
        env.reset(seed=seed)
        if _has_wind(env):
            speeds.append(float(np.linalg.norm(env.mean_wind)))
        if _has_faults(env):
            sectors.append(env.episode_faults.dead_sector)
        if _has_delay(env):
            delays.append(env.action_delay_substeps)
    assert _uniform_p(np.array(speeds), 0.0, 3.0) > P_FLOOR
    assert _uniform_p(np.array(sectors), 0.0, math.radians(60.0)) > P_FLOOR
    assert set(delays) == set(range(1, 11))


def test_both_env_checkers_pass_on_the_robust_training_config_as_on_the_nominal():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    from uav_nav_gym.wrappers import CompactObservation

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(UAVForestEnv(config=ROBUST), skip_render_check=True)
        sb3_check_env(CompactObservation(UAVForestEnv(config=ROBUST)), warn=True)
        # The raw Dict's (N, 3) points draw SB3's shape note, robust or not.
        sb3_check_env(UAVForestEnv(config=ROBUST), warn=True)
    messages = [str(w.message) for w in caught]
    assert sum(SB3_POINTS_NOTE in m for m in messages) == 1
    assert [m for m in messages if SB3_POINTS_NOTE not in m] == []


def test_the_batched_env_draws_what_the_single_env_draws_for_the_same_seeds():
    count, seed = 4, 21
    batched = BatchedVecEnv([lambda: UAVForestEnv(config=ROBUST)] * count)
    batched.seed(seed)
    batched.reset()
    singles = [UAVForestEnv(config=ROBUST) for _ in range(count)]
    for index, env in enumerate(singles):
        env.reset(seed=seed + index)

    def draws(env: UAVForestEnv) -> tuple:
        faults = env.episode_faults
        return (
            tuple(env.mean_wind),
            env.true_vehicle.mass,
            env.true_vehicle.thrust_scale,
            None if faults is None else (faults.dead_sector, faults.sensed_range),
            env.action_delay_substeps,
            env.target_speed,
        )

    rng = np.random.default_rng(1)
    episodes = 0
    for _ in range(300):
        for index in range(count):
            assert draws(batched.envs[index].unwrapped) == draws(singles[index])
        actions = rng.uniform(-0.8, 0.8, (count, 4)).astype(np.float32)
        dones = batched.step(actions)[2]
        for index, env in enumerate(singles):
            # The single env flies the same actions (its gusts, clutter and noise draw
            # from its stream as the batch's rows do), then starts its next episode.
            _, _, terminated, truncated, _ = env.step(actions[index])
            assert bool(dones[index]) == (terminated or truncated)
            if terminated or truncated:
                env.reset()
                episodes += 1
    assert episodes >= 8, "the comparison must cover several episodes per env"


# ------------------------------------------------------------------ teaching errors
@pytest.mark.parametrize(
    ("build", "message"),
    [
        (
            lambda: SensorFaultConfig(dead_sector=(1.0, 0.5)),
            r"^dead_sector=\(1.0, 0.5\) is invalid: expected an azimuth width in \[0, 2 pi\) "
            r"rad, or a \(low, high\) tuple",
        ),
        (
            lambda: MismatchConfig(mass=(0.1, 0.7)),
            r"^mass=\(0.1, 0.7\) is invalid: expected a relative bound in \[0, 0.5\]",
        ),
        (
            lambda: EnvConfig(action_delay=(0.0, 500.0)),
            r"^action_delay=\(0.0, 500.0\) is invalid: expected a delay in \[0, time_limit",
        ),
        (
            lambda: WindConfig(speed_range=(0.0, 3.0), probability=1.5),
            r"^probability=1.5 is invalid: expected a chance in \[0, 1\]",
        ),
        (
            lambda: WindConfig(speed_range=(0.0, 12.0), gust_fraction=(0.5, 0.5, 0.5)),
            r"^gust_fraction=.* stays within 5.0 m/s per axis; lower gust_fraction",
        ),
        (
            lambda: EnvConfig(mismatch=MismatchConfig(mass=(0.0, 0.5), thrust=(0.0, 0.5))),
            r"^mismatch=.*can still hover",
        ),
        (
            lambda: EnvConfig(action_delay_probability=-0.1),
            r"^action_delay_probability=-0.1 is invalid",
        ),
    ],
)
def test_bad_ranges_and_chances_raise_saying_what_is_valid(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_a_delay_range_has_no_config_wide_substep_count_and_says_where_to_look():
    assert EnvConfig(action_delay=0.05).action_delay_substeps == 5
    with pytest.raises(ValueError, match=r"env.unwrapped.action_delay_substeps after reset"):
        _ = EnvConfig(action_delay=(0.0, 0.05)).action_delay_substeps
