"""A stable-baselines3 ``VecEnv`` that steps many ``UAVForest-v0`` (or ``UAVForest3D-v0``)
envs in one compiled call.

:class:`BatchedVecEnv` behaves like SB3's ``DummyVecEnv`` over the same envs (same seeds
give the same observations, rewards, dones and infos, bit for bit; see
``tests/test_vec_env.py``), but one step of all ``B`` envs is a single numba call
(:func:`uav_nav_gym.simulation.advance_batch`, on ``threads`` cores), instead of
``B`` Python ``env.step`` calls on one core. That is what PPO training needs on a 2-core
machine: see ``benchmarks/bench_training.py``.

**Both worlds.** A batch flies one world: all its envs 2D or all 3D (a mixed batch is
refused). In the 3D world the call is :func:`uav_nav_gym.simulation3d.step3d_batch`
(the single env's compiled :func:`~uav_nav_gym.simulation3d.step3d` per row, its lidar
faults inside the scan as there, each env's scene read from a ``numba.typed.List``); the
rest of the step (rewards, terminations, infos, resets) is this class's one code path.

What stays per env: ``reset`` (forest generation is Python and runs once per episode,
and so do the draws of the robustness options: whether the episode has each, its
severities, wind, model mismatch, sensor faults, delay; :mod:`uav_nav_gym.randomization`),
and the per-step draws (gusts, clutter, lidar noise) from each env's own ``np_random`` in
the same order as :class:`~uav_nav_gym.env.UAVForestEnv`; an actuation delay runs through
each env's own command queue. So the same seeds give the same episodes' draws here and in
the single env, and an episode that drew an option off flies nominal for it here too.
``delay_next_action`` is not supported here (the batch flies each episode's
``config.action_delay``). The sub-envs' own ``step`` is never called: their vehicle
state lives in this class between resets, so read per-env state from the infos, not
from the sub-envs. Their forest, spaces and wrapper methods (for example a
curriculum's ``set_density`` through ``env_method``) work as usual.

Episode statistics (``info["episode"]``) come from SB3's ``VecMonitor`` on top, not from
a ``Monitor`` around each env (whose ``step`` would never run).

For a rollout collector that reads the arrays at once (``train.rollout.EncodedPPO``),
:meth:`BatchedVecEnv.lean_steps` skips the two per-step costs such a reader does not
need: the copy of the observation batch and the info dicts of envs whose episode goes on
(about a quarter of a step's time). The transitions are the same.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence
from typing import Any, NamedTuple

import gymnasium as gym
import numba
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from uav_nav_gym import dynamics, rewards, sensors, simulation, simulation3d
from uav_nav_gym.actions import actions_to_commands
from uav_nav_gym.config import EnvConfig
from uav_nav_gym.env import COLLISION_SAMPLE_SPACING, VELOCITY_BOUND, UAVForestEnv

# Config fields that must agree across the batch (one compiled call shares them); the
# forest may differ, e.g. a density curriculum per env.
_SHARED_FIELDS: tuple[str, ...] = (
    "vehicle", "lidar", "reward", "control_period", "physics_rate", "time_limit",
    "goal_radius", "flight_volume",
    "wind", "sensor_faults", "action_delay", "mismatch", "action_delay_probability",
)  # fmt: skip


def _shared_settings(config: EnvConfig) -> tuple[Any, ...]:
    return tuple(getattr(config, name) for name in _SHARED_FIELDS)


class _Physics(NamedTuple):
    """One batched step's simulation outputs, row b for env b (SI units, world frame)."""

    states: np.ndarray  # (B, 9) after the step
    acceleration: np.ndarray  # (B, 3) [m/s^2]
    rotor_acceleration: np.ndarray  # (B, 3) [m/s^2]
    end_clearance: np.ndarray  # (B,) trunk clearance at the end of the step [m]
    swept: np.ndarray  # (B,) least trunk clearance along the step [m]
    path_low: np.ndarray  # (B, 3) lowest coordinates along the step [m]
    path_high: np.ndarray  # (B, 3) highest coordinates along the step [m]
    ranges: np.ndarray  # (B, N) noiseless lidar ranges [m]
    quaternion: np.ndarray  # (B, 4) (w, x, y, z) world from body
    wind: np.ndarray  # (B, S, 3) wind over each substep [m/s]


class BatchedVecEnv(DummyVecEnv):
    """``DummyVecEnv`` whose ``step`` advances every env in one parallel compiled call.

    Args:
        env_fns: callables returning the envs; each must be a ``UAVForestEnv`` or a
            wrapper of one (``env.unwrapped``), all in the same world (2D or 3D), and all
            must share the vehicle, lidar, reward, timing, goal radius and flight volume
            (the forest may differ).
        threads: numba threads that step the rows (1 to ``numba.config.NUMBA_NUM_THREADS``,
            the machine's cores by default). 1 by default: numba's OpenMP workers spin
            between calls, so with 2 on a 2-core machine training runs about a tenth faster
            when nothing else runs, but about ten times slower beside another CPU-bound
            process (``benchmarks/bench_training.py --contention``). The transitions do
            not depend on it.

    Raises:
        ValueError: if an env is not a UAVForestEnv, the envs fly different worlds (2D and
            3D), the shared settings differ, or ``threads`` is out of range.
    """

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], threads: int = 1) -> None:
        available = numba.config.NUMBA_NUM_THREADS
        if not (isinstance(threads, int) and 1 <= threads <= available):
            raise ValueError(
                f"threads={threads!r} is invalid: expected an integer from 1 to {available} "
                "(numba's thread pool on this machine)."
            )
        self.threads = threads
        super().__init__(list(env_fns))
        self._bases: list[UAVForestEnv] = []
        for index, env in enumerate(self.envs):
            base = env.unwrapped
            if not isinstance(base, UAVForestEnv):
                raise ValueError(
                    f"env {index} is a {type(base).__name__}: BatchedVecEnv steps only "
                    "UAVForest-v0 envs; use DummyVecEnv for other envs."
                )
            self._bases.append(base)
        config = self._bases[0].config
        self._world3d = config.forest3d is not None
        for index, base in enumerate(self._bases[1:], start=1):
            if (base.config.forest3d is not None) != self._world3d:
                worlds = ("the 2D world (UAVForest-v0)", "the 3D world (UAVForest3D-v0)")
                raise ValueError(
                    f"env 0 flies {worlds[self._world3d]} but env {index} flies "
                    f"{worlds[not self._world3d]}: a batch steps one world; build every "
                    "env of a BatchedVecEnv in the same world (two batches for two worlds)."
                )
            if _shared_settings(base.config) != _shared_settings(config):
                raise ValueError(
                    f"env {index} has different {', '.join(_SHARED_FIELDS)} from env 0: a "
                    "batch shares them; only the forest may differ between envs."
                )
        self._config = config
        lead = self._bases[0]
        self._directions = lead._body_directions
        self._lidar = sensors.LidarGeometry(lead._body_directions, config.lidar.max_range)
        self._bounds = simulation.ObservationBounds(lead._obs_low, lead._obs_high, VELOCITY_BOUND)
        self._volume_low, self._volume_high = lead._volume_low, lead._volume_high
        n = self.num_envs
        self._states = np.zeros((n, dynamics.STATE_DIM))
        self._steps = np.zeros(n, dtype=np.int64)
        self._goal_distance = np.zeros(n)
        self._goals = np.zeros((n, 3))
        self._tree_counts = np.zeros(n, dtype=np.int64)
        self._trees = np.zeros((n, 1, 4))
        # The 3D world: each env's scene (filled at reset) and the rows of its lidar
        # faults (nominal until an episode draws faults; clutter grows as drawn).
        self._beams3d = lead._beams3d
        self._scenes: Any = None
        rays = self._directions.shape[0]
        self._faults3d = simulation3d.BatchFaults3D(
            np.full(n, float(config.lidar.max_range)),
            np.zeros((n, rays), dtype=np.bool_),
            np.zeros((n, 0)),
            np.zeros(n, dtype=np.int64),
            np.zeros(n),
            np.zeros(n),
        )
        # The actions given at the previous step (the action-rate term), zeros at reset.
        self._previous_actions = np.zeros((n, 4))
        # Each env's true vehicle (model mismatch) and command rows per substep.
        substeps = config.substeps
        self._mass = np.full(n, config.vehicle.mass)
        self._thrust_scale = np.ones(n)
        self._drag = np.tile(np.asarray(config.vehicle.drag, dtype=np.float64), (n, 1))
        self._tau = np.full(n, config.vehicle.attitude_time_constant)
        # Rows of _drag and _tau are overwritten in place at each env's reset.
        self._vehicles = simulation.BatchVehicles(
            float(config.vehicle.gravity), self._drag, self._tau
        )
        self._commands = np.zeros((n, substeps, 4))
        self._wind = np.zeros((n, substeps, 3))
        self._lean = False

    @contextlib.contextmanager
    def lean_steps(self) -> Iterator[None]:
        """Within the block, ``step`` skips what only a reader of every info needs.

        Two differences from a normal step, nothing else (same observations, rewards,
        dones; a finished env's info has every key, ``terminal_observation`` included):

        - the observation returned is this env's own buffer (``buf_obs``), not a copy:
          the next step overwrites it, so read (or copy) it before stepping again;
        - an env whose episode goes on gets an empty info dict.

        Meant for a collector that encodes the batch right away and reads infos only at
        episode ends (as SB3's PPO and ``VecMonitor`` do); nests, and restores on exit.
        """
        previous, self._lean = self._lean, True
        try:
            yield
        finally:
            self._lean = previous

    def get_images(self) -> list[np.ndarray | None]:
        """Not supported: the sub-envs never step, so their renderers would show stale
        trajectories. Render a separate ``UAVForestEnv(render_mode="rgb_array")``."""
        raise NotImplementedError(
            "BatchedVecEnv does not render: its sub-envs hold no trajectory. Record frames "
            "from a separate UAVForestEnv(render_mode='rgb_array') on the same seed."
        )

    # ------------------------------------------------------------------ resets
    def reset(self) -> VecEnvObs:
        obs = super().reset()
        if self._world3d and self._scenes is None:
            # One typed list for the batch's life; each reset replaces its env's row.
            self._scenes = numba.typed.List([base.forest3d.scene for base in self._bases])
        for index in range(self.num_envs):
            self._load(index)
        return obs

    def _load(self, index: int) -> None:
        """Copy env ``index``'s freshly reset episode (state, forest, goal) into the batch."""
        base = self._bases[index]
        if self._world3d:
            self._scenes[index] = base.forest3d.scene
            faults = self._faults3d
            if base._faults is None:  # this episode's scans are nominal
                faults.sensed_range[index] = self._beams3d.max_range
                faults.dead[index] = False
                faults.clutter_counts[index] = 0
                faults.clutter_low[index] = faults.clutter_high[index] = 0.0
        else:
            trees = base.forest.trees
            if trees.shape[0] > self._trees.shape[1]:
                grown = np.zeros((self.num_envs, trees.shape[0], 4))
                grown[:, : self._trees.shape[1]] = self._trees
                self._trees = grown
            self._trees[index, : trees.shape[0]] = trees
            self._tree_counts[index] = trees.shape[0]
        self._states[index] = base._state
        self._steps[index] = 0
        self._goal_distance[index] = base._goal_distance
        self._goals[index] = base._goal
        true = base.true_vehicle
        self._mass[index] = true.mass
        self._thrust_scale[index] = true.thrust_scale
        self._drag[index] = true.drag
        self._tau[index] = true.attitude_time_constant
        self._commands[index] = base._commands
        self._previous_actions[index] = base._previous_action

    # ------------------------------------------------------------------ step
    def step_wait(self) -> VecEnvStepReturn:
        config = self._config
        vehicle = config.vehicle
        clipped = self._validated_actions()
        commands = actions_to_commands(clipped, vehicle)
        thrust = commands[:, 0] * self._thrust_scale
        commands[:, 0] = thrust / self._mass
        physics = self._advance(commands)

        position = physics.states[:, dynamics.POSITION_SLICE]
        radius = vehicle.radius
        collision = (physics.swept < radius) | (physics.path_low[:, 2] < radius)
        out_of_bounds = (
            (physics.path_low < self._volume_low) | (physics.path_high > self._volume_high)
        ).any(1)
        offset = self._goals - position
        goal_distance = np.sqrt(
            offset[:, 0] * offset[:, 0] + offset[:, 1] * offset[:, 1] + offset[:, 2] * offset[:, 2]
        )
        success = (goal_distance <= config.goal_radius) & ~collision
        terminated = collision | out_of_bounds | success
        truncated = ~terminated & (self._steps >= config.max_steps)
        velocity = physics.states[:, dynamics.VELOCITY_SLICE]
        speed = np.sqrt(
            velocity[:, 0] * velocity[:, 0]
            + velocity[:, 1] * velocity[:, 1]
            + velocity[:, 2] * velocity[:, 2]
        )
        terms = rewards.reward_terms_batch(
            config.reward,
            self._goal_distance,
            goal_distance,
            reached_goal=success,
            failed=collision | out_of_bounds,
            actions=clipped,
            surface_clearance=physics.end_clearance - radius,
            speed=speed,
            # float32 -> float64 exactly as the single env's float(target_speed32[0]).
            target_speed=self.buf_obs["target_speed"][:, 0].astype(np.float64),
            control_period=config.control_period,
            rotor_acceleration=np.sqrt(
                physics.rotor_acceleration[:, 0] * physics.rotor_acceleration[:, 0]
                + physics.rotor_acceleration[:, 1] * physics.rotor_acceleration[:, 1]
                + physics.rotor_acceleration[:, 2] * physics.rotor_acceleration[:, 2]
            ),
            previous_actions=self._previous_actions,
        )
        self._previous_actions = clipped  # finished envs' rows are zeroed by their reset
        self._goal_distance = goal_distance
        reward = np.zeros(self.num_envs)
        for values in terms.values():  # summed in the single env's order
            reward = reward + values
        self.buf_rews[:] = reward
        self.buf_dones[:] = terminated | truncated
        columns = {
            "time": self._steps * config.control_period,
            "thrust": thrust,
            "clearance": physics.end_clearance,
            "min_clearance_step": physics.swept,
            "goal_distance": goal_distance,
            "collision": collision,
            "out_of_bounds": out_of_bounds,
            "is_success": success,
        }
        columns.update((f"reward_{name}", values) for name, values in terms.items())
        if self._lean:
            rows = np.flatnonzero(self.buf_dones).tolist()
            self.buf_infos = [{} for _ in range(self.num_envs)]
        else:
            rows = range(self.num_envs)
        self._write_infos(physics, columns, truncated, physics.wind[:, -1], rows)
        self._reset_finished()
        if self._lean:
            return (
                self.buf_obs,
                np.copy(self.buf_rews),
                np.copy(self.buf_dones),
                list(self.buf_infos),
            )
        return (
            self._obs_from_buf(),
            np.copy(self.buf_rews),
            np.copy(self.buf_dones),
            list(self.buf_infos),
        )

    def _validated_actions(self) -> np.ndarray:
        """The pending actions as (B, 4) float64 clipped to [-1, 1]; raises before any env
        moves if their shape is wrong or an entry is NaN or inf."""
        n = self.num_envs
        actions = np.asarray(self.actions, dtype=np.float64).reshape(n, -1)
        if actions.shape[1] != 4:
            raise ValueError(
                f"actions have shape {np.shape(self.actions)}: expected ({n}, 4), one "
                "[thrust, roll, pitch, yaw_rate] row in [-1, 1] per env."
            )
        finite = np.isfinite(actions).all(axis=1)
        if not finite.all():
            raise ValueError(
                f"actions of envs {np.flatnonzero(~finite).tolist()} contain NaN or inf; "
                "no env was stepped."
            )
        return np.clip(actions, -1.0, 1.0)

    def _advance(self, commands: np.ndarray) -> _Physics:
        """One control period of every env: the new states, the geometry along the step
        and the observation, written into ``buf_obs`` (faults and noise included).

        ``commands`` (B, 4) are the new actions' [T/m, roll, pitch, yaw rate]."""
        config = self._config
        n = self.num_envs
        rows = self._commands
        if config.action_delay_range[1] > 0:  # each env flies its episode's delay
            for index, base in enumerate(self._bases):
                base._schedule(tuple(commands[index].tolist()), rows[index])
        else:
            rows[:] = commands[:, None, :]
        wind = self._wind
        if config.wind.enabled:
            wind = np.empty_like(self._wind)  # fresh: the infos hold views of it
            for index, base in enumerate(self._bases):
                # An episode that drew no wind (WindConfig.probability) flies in still air.
                wind[index] = 0.0 if base._wind is None else base._wind.advance(base.np_random)
        physics = _Physics(
            states=self._states.copy(),
            acceleration=np.empty((n, 3)),
            rotor_acceleration=np.empty((n, 3)),
            end_clearance=np.empty(n),
            swept=np.empty(n),
            path_low=np.empty((n, 3)),
            path_high=np.empty((n, 3)),
            ranges=np.empty((n, self._directions.shape[0])),
            quaternion=np.empty((n, 4)),
            wind=wind,
        )
        points, hits = self.buf_obs["points"], self.buf_obs["hits"]
        geometry = simulation.BatchGeometry(
            physics.acceleration,
            physics.rotor_acceleration,
            physics.end_clearance,
            physics.swept,
            physics.path_low,
            physics.path_high,
        )
        observations = simulation.ObservationBuffers(
            points,
            hits,
            physics.ranges,
            self.buf_obs["position"],
            self.buf_obs["velocity"],
            physics.quaternion,
        )
        dt = config.control_period / config.substeps
        # After the wind, as the single env draws this step's spurious returns.
        faults3d = self._step_faults3d() if self._world3d else None
        # One thread: the serial twins, which leave numba's (and so OpenMP's, which torch
        # shares) thread count alone; simulation.advance_batch_serial says why.
        parallel = self.threads > 1
        if parallel:
            # Not before: asking numba's thread count launches its OpenMP pool, which sets
            # the calling thread's OpenMP count to every core.
            previous_threads = numba.get_num_threads()
            numba.set_num_threads(self.threads)
        try:
            if faults3d is not None:
                kernel3d = (
                    simulation3d.step3d_batch if parallel else simulation3d.step3d_batch_serial
                )
                kernel3d(
                    simulation3d.BatchInputs3D(physics.states, rows, wind, self._scenes),
                    self._vehicles, dt, COLLISION_SAMPLE_SPACING, self._beams3d, self._bounds,
                    faults3d, geometry, observations,
                )  # fmt: skip
            else:
                kernel = simulation.advance_batch if parallel else simulation.advance_batch_serial
                kernel(
                    simulation.BatchInputs(
                        physics.states, rows, wind, self._trees, self._tree_counts
                    ),
                    self._vehicles, dt, COLLISION_SAMPLE_SPACING, self._lidar, self._bounds,
                    geometry, observations,
                )  # fmt: skip
        finally:
            if parallel:
                numba.set_num_threads(previous_threads)
        self.buf_obs["attitude"][:] = physics.quaternion
        # The infos hold views of physics.states; resets write into the copy kept here.
        self._states = physics.states.copy()
        self._steps += 1
        for index, base in enumerate(self._bases):
            # Each env's episode draws (faults or not, their noise) as the single env's;
            # the 3D scan applied its faults already (as the single 3D env's does).
            if base._faults is not None and not self._world3d:
                base._faults.apply(
                    physics.ranges[index], hits[index], points[index], config.lidar,
                    self._directions, base.np_random,
                )  # fmt: skip
            if base._noise is not None:
                points[index], hits[index] = sensors.apply_noise(
                    physics.ranges[index], hits[index], base._noise, self._directions,
                    base.np_random,
                )  # fmt: skip
        return physics

    def _step_faults3d(self) -> simulation3d.BatchFaults3D:
        """This step's lidar faults of the 3D rows: each faulty episode's row refreshed
        from its env (:meth:`UAVForestEnv._scan3d_arguments`, which draws the step's
        spurious returns from its ``np_random`` as the single env's step does)."""
        faults = self._faults3d
        for index, base in enumerate(self._bases):
            if base._faults is None:
                continue
            sensed, dead, clutter, low, high = base._scan3d_arguments()[-1]
            if clutter.shape[0] > faults.clutter.shape[1]:
                grown = np.zeros((self.num_envs, clutter.shape[0]))
                grown[:, : faults.clutter.shape[1]] = faults.clutter
                faults = self._faults3d = faults._replace(clutter=grown)
            faults.sensed_range[index] = sensed
            faults.dead[index] = dead
            faults.clutter[index, : clutter.shape[0]] = clutter
            faults.clutter_counts[index] = clutter.shape[0]
            faults.clutter_low[index], faults.clutter_high[index] = low, high
        return faults

    def _write_infos(
        self,
        physics: _Physics,
        columns: dict[str, np.ndarray],
        truncated: np.ndarray,
        wind: np.ndarray,
        rows: Sequence[int],
    ) -> None:
        """The info dicts of envs ``rows``, with the single env's keys (plus SB3's
        truncation flag); ``columns`` are the (B,) scalar entries."""
        states = physics.states
        # Python scalars as the single env has them; one tolist per column is the fast
        # way for the whole batch, .item() for a few rows.
        every = len(rows) == self.num_envs
        scalars = {key: values.tolist() if every else values for key, values in columns.items()}
        for index in rows:
            info: dict[str, Any] = {
                "position": states[index, dynamics.POSITION_SLICE],
                "velocity": states[index, dynamics.VELOCITY_SLICE],
                "acceleration": physics.acceleration[index],
                "rotor_acceleration": physics.rotor_acceleration[index],
                "euler": states[index, dynamics.EULER_SLICE],
                "attitude": physics.quaternion[index],
            }
            for key, values in scalars.items():
                info[key] = values[index] if every else values[index].item()
            info["wind"] = wind[index].copy()
            info["TimeLimit.truncated"] = bool(truncated[index])
            self.buf_infos[index] = info

    def _reset_finished(self) -> None:
        """Keep each finished env's last observation in its info, then reset it (as SB3's
        ``DummyVecEnv`` does)."""
        for index in np.flatnonzero(self.buf_dones):
            self.buf_infos[index]["terminal_observation"] = {
                key: value[index].copy() for key, value in self.buf_obs.items()
            }
            obs, self.reset_infos[index] = self.envs[index].reset()
            self._save_obs(index, obs)
            self._load(index)
