"""UAVForestEnv: a quadrotor flies through a seeded forest to a goal, sensing by lidar.

## Description
A quadrotor (eq. (1) of Bui et al. 2024) starts level at one end of a forest of vertical
cylindrical trunks and must reach a goal at the other end. It senses the world only
through a spinning 3D lidar and its own state, and is commanded with attitude and
collective thrust. The env only orchestrates: the forest (:mod:`uav_nav_gym.world`),
dynamics (:mod:`uav_nav_gym.dynamics`), lidar (:mod:`uav_nav_gym.sensors`) and reward
terms (:mod:`uav_nav_gym.rewards`) are pure functions over frozen data.
``UAVForest3D-v0`` is the same class in the 3D world (``EnvConfig.forest3d``; its own
section below): leaning trunks, branches, canopy and terrain, and a lidar with a wider
vertical field.

## Action Space
``Box(-1, 1, (4,), float32)`` = [collective thrust, roll, pitch, yaw rate]; 0 is hover
thrust, level, no yaw rotation. The map to physical units is :mod:`uav_nav_gym.actions`.
Out-of-range actions are clipped; a wrong shape or a NaN/inf raises ``ValueError`` and
leaves the state unchanged.

## Observation Space
A ``Dict`` of float32 ``Box``es (N = lidar channels x azimuth bins: 1,440 by default,
2,880 in ``UAVForest3D-v0``; the same keys in both worlds):

| key | shape | frame, unit |
|---|---|---|
| ``points`` | (N, 3) | lidar returns, body frame [m]; no return: max range along the beam |
| ``hits`` | (N,) | 1.0 for a return, 0.0 for none |
| ``position`` | (3,) | world [m] |
| ``velocity`` | (3,) | world [m/s] |
| ``attitude`` | (4,) | quaternion (w, x, y, z), world from body |
| ``goal`` | (3,) | world [m] |
| ``target_speed`` | (1,) | the commanded cruise speed of this episode [m/s], in (0, 5] |

World frame: x along the course (start -> goal roughly +x), y left, z up, ground z = 0
(in the 3D world z = 0 is the terrain's lowest point).

## Rewards
The sum of the named terms of :mod:`uav_nav_gym.rewards` (progress, success, collision,
control effort, proximity, time, speed, energy, action rate), each reported in ``info`` as
``reward_<name>``.
``speed`` penalises the flown speed's error against ``target_speed``:
``-RewardConfig.speed * ||v| - v_c| * control_period`` (weight 2 per metre of mismatch).
``action_rate`` penalises the change of the normalised action between steps:
``-RewardConfig.action_rate * |a_t - a_(t-1)|^2``, the first step against action 0
(hover); weight 0 by default.

## Starting State
Level, at rest, at the forest's start, facing the goal (body x points at the goal's
horizontal direction; yaw = atan2(goal_y - start_y, goal_x - start_x)).

## Episode End
``terminated``: collision with a trunk (distance from the vehicle centre to a trunk
surface below the vehicle radius) or with the ground (z below the vehicle radius),
leaving the flight volume (the ceiling included), or reaching the goal (within
``goal_radius``; ``info["is_success"] = True``). ``truncated``: the time limit. Trunks,
ground, ceiling and volume are checked along the path flown in the step, not only at its
end: at every physics substep, and for trunks also between substeps at points at most
5 cm apart, so nothing tunnels through a thin trunk or dips through the ground unseen.

In the 3D world the trunk check is the check against every surface of the scene
(capsules, spheres and the terrain, :func:`uav_nav_gym.geometry3d.clearance`), at the
same samples; touching the terrain is a collision, and so is dipping below z = radius.

## Info
Ground truth, for measurement only; the same keys at reset and step: ``time``,
``position``, ``velocity``, ``acceleration``, ``rotor_acceleration``, ``euler``,
``attitude``, ``thrust`` (the rotors' true thrust for the step's action [N]), ``wind``,
``clearance`` (centre to nearest trunk surface at the end of the step [m]; in the 3D
world to the nearest surface, the terrain included, negative inside a shape or below the
terrain), ``min_clearance_step`` (the least of it along the step's path, sampled as the
collision check samples it; at reset the start's clearance), ``goal_distance``,
``collision``, ``out_of_bounds``, ``is_success``, ``reward_<term>``.

## Robustness options
All off by default (then nothing extra is drawn from ``np_random``); each is drawn at
reset after the forest and the target speed, in the order wind, mismatch, faults, delay
(:mod:`uav_nav_gym.randomization`): first, when its ``probability`` is below 1, whether
the episode has it at all, then each severity given as a (low, high) range, uniformly,
then its own random parts. A fixed severity draws nothing.
:func:`~uav_nav_gym.config.robust_training_config` gives the robust training
distribution (each option in half the episodes, severities from none up to at least the
``robust`` suite's wind 2 m/s, moderate faults, 50 ms latency and +-20% mismatch).

- ``EnvConfig.wind`` (:class:`~uav_nav_gym.config.WindConfig`): a mean wind (fixed, or
  its speed drawn from a range) plus Ornstein-Uhlenbeck gusts (:mod:`uav_nav_gym.wind`),
  fixed or scaled with the drawn speed (``gust_fraction``); the drag acts on the
  air-relative velocity ``v - w``. Not observed; ``info["wind"]`` (3,) [m/s] is the wind
  over the step's last substep (at reset: the first one).
- ``EnvConfig.sensor_faults`` (:class:`~uav_nav_gym.config.SensorFaultConfig`): a lower
  sensing range, a dead azimuth sector and extra range noise and dropout per episode,
  spurious short returns per scan; a lost beam reads like free space.
- ``EnvConfig.action_delay`` [s]: actions take effect that long after they are given,
  rounded up to a physics substep (:mod:`uav_nav_gym.latency`); fixed, or drawn per
  episode (:attr:`UAVForestEnv.action_delay_substeps`);
  :meth:`UAVForestEnv.delay_next_action` sets the delay of the next action alone.
- ``EnvConfig.mismatch`` (:class:`~uav_nav_gym.config.MismatchConfig`): the true mass,
  drag, thrust and attitude time constant differ from nominal per episode
  (:attr:`UAVForestEnv.true_vehicle`); ``vehicle_spec`` reports the nominal values, which
  is what a pilot believes.

## The 3D world: UAVForest3D-v0
``gym.make("UAVForest3D-v0")`` (:func:`make_forest3d`: the preset ``forest3d``, or a
``config`` whose ``forest3d`` is set) flies this class in the 3D world. At every reset
:func:`uav_nav_gym.world3d.generate_forest3d` draws, from ``np_random``, a forest of
:class:`~uav_nav_gym.config.Forest3DConfig`: capsule trunks leaning 0-15 degrees,
branches, hanging limbs, canopy spheres, bushes, fallen logs and an fBm heightfield
terrain, with a route at the vehicle radius plus 5 cm certified in 3D (so the same seed
gives the same forest, flight and metrics; a reset costs a forest and its route check,
about 0.1 s). Start and goal lie 1.5 m above the terrain under them; the flight volume is
the forest's (x from -4 to 34 m, y +-6 m, z 0 to 5 m by default; ``vehicle_spec`` has
it). The lidar (``LIDAR_3D``) has 32 channels over +-30 degrees, 90 azimuth bins (4
degrees, as the 2D world's) and 5 m range, 2,880 beams, ranged exactly on the capsules,
spheres and terrain (:mod:`uav_nav_gym.lidar3d`, bit-identical to
:func:`uav_nav_gym.geometry3d.cast`). Dynamics, actions, rewards, info keys and the
robustness options are the 2D world's; ``env.unwrapped.forest3d`` is the ground-truth
forest (measurement side). ``reset(options={"scene": Scene, "start": (3,), "goal":
(3,)})`` flies a hand-built :class:`~uav_nav_gym.geometry3d.Scene`.

Not available in the 3D world (it raises
:class:`~uav_nav_gym.world3d.NotAvailableIn3DError`, a ``NotImplementedError`` and a
``ValueError``, saying so): ``env.forest`` (the 2D forest; the evaluation reads
``env.unwrapped.forest3d`` instead: the 3D optimal path d*, SPL and time score, the
privileged 3D oracle and the ``forest3d`` suite).
:class:`~uav_nav_gym.vec_env.BatchedVecEnv` steps 3D envs (all of a batch in one world).
The MPC plans in 3D with ``planning="3d"``; the PPO has a 3D model
(``planners/ppo/models/ppo_uavforest3d.zip``). ``render()`` draws the 3D world from above.

## Arguments
``gym.make("UAVForest-v0", preset="default" | "sparse" | "dense" | "paper",
config=EnvConfig(...), render_mode=None | "rgb_array")``; give a preset or a config, not
both (``gym.make("UAVForest3D-v0", ...)``: the section above). ``render()`` returns a
(H, W, 3) uint8 frame: the top view (forest, trajectory,
vehicle, lidar returns) over the lidar range image (:mod:`uav_nav_gym.render`).
``reset(seed=..., options={"trees": (N, 4) [x, y, radius, height], "start": (3,),
"goal": (3,)})`` flies a hand-built scene; a missing start/goal comes from the seeded
forest; any other key raises ``ValueError``.

## Version History
- v0: initial release.
- v0 (0.2.0): observation key ``target_speed`` added (the commanded cruise speed,
  ``EnvConfig.target_speed``, 1.0 m/s by default, so episodes are unchanged); a fixed
  speed draws nothing from ``np_random``, a range draws once per episode after the forest.
- v0 (after 0.2.0): the ground, the ceiling and the volume's sides are checked at every physics
  substep, not only at the end of a step (a dip below the ground or over the ceiling
  within a step now ends the episode); the trunk check samples the substep path instead
  of the straight segment between step ends; ``info["min_clearance_step"]`` added, and the
  episode metric ``min_clearance`` is now the minimum along the path flown. Observations,
  rewards and dynamics are otherwise unchanged (the paper forest's episodes are the same).
- v0 (issue 14): robustness options ``wind``, ``sensor_faults``, ``action_delay``,
  ``mismatch`` (see above), all off by default; ``info["wind"]`` added. With every option
  off, observations, rewards and dynamics are bit-identical to before.
- v0 (issue 13): reward term ``speed`` added, ``-2 * ||v| - v_c| * control_period`` per step
  by default (``RewardConfig.speed``; 0 restores the previous reward exactly), reported as
  ``info["reward_speed"]``; reward term ``energy`` added, off (weight 0) by default.
  Observations and dynamics are unchanged.
- v0 (issue 27): every robustness option's severity may be a (low, high) range drawn per
  episode (wind ``gust_fraction``; faults ``dead_sector``, ``clutter_probability``, new
  ``range_noise_std`` and ``dropout``; mismatch bounds; ``action_delay``), each option
  with a per-episode ``probability``, and
  :func:`~uav_nav_gym.config.robust_training_config`; reward term ``action_rate`` added,
  off (weight 0) by default, reported as ``info["reward_action_rate"]``. Defaults
  unchanged: with fixed severities and probability 1 nothing new is drawn, and every
  episode's observations, rewards and dynamics are bit-identical to before.
- v0 (issue 25): ``UAVForest3D-v0`` registered beside it, the same class in the 3D world
  (``EnvConfig.forest3d``, preset ``forest3d``; the section above); reset option
  ``scene`` for it. ``UAVForest-v0`` is unchanged: its observations, rewards and
  dynamics are bit-identical to before (``tests/test_env3d.py`` compares digests of
  seeded episodes recorded before the change).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from uav_nav_gym import (
    dynamics,
    lidar3d,
    rewards,
    sensors,
    simulation,
    simulation3d,
    world,
    world3d,
)
from uav_nav_gym.actions import ACTION_DIM, action_to_command, validate_action
from uav_nav_gym.config import (
    MAX_TARGET_SPEED,
    PRESET_NAMES_3D,
    EnvConfig,
    LidarConfig,
    delay_substeps,
)
from uav_nav_gym.config import preset as preset_config
from uav_nav_gym.latency import ActuationQueue
from uav_nav_gym.randomization import draw_severity, episode_has
from uav_nav_gym.spec import VehicleSpec
from uav_nav_gym.wind import WindField

RESET_OPTION_KEYS: tuple[str, ...] = ("trees", "start", "goal")
RESET_OPTION_KEYS_3D: tuple[str, ...] = ("scene", "start", "goal")
"""The reset options of the 3D world (``UAVForest3D-v0``): a hand-built
:class:`~uav_nav_gym.geometry3d.Scene` instead of ``trees``."""
VELOCITY_BOUND = 20.0  # m/s; far above the drag-limited terminal speed (~6 m/s)
# Collision is checked at every physics substep and, between two, at points this far
# apart on the path flown, so a fast vehicle cannot tunnel through a thin trunk.
COLLISION_SAMPLE_SPACING = 0.05


class UAVForestEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """See the module docstring for the full env card."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        preset: str | None = None,
        config: EnvConfig | None = None,
        render_mode: str | None = None,
    ) -> None:
        if preset is not None and config is not None:
            raise ValueError(
                "give either preset= or config=, not both; to change a preset, build it "
                "with uav_nav_gym.config.preset(name) and dataclasses.replace."
            )
        if config is not None and not isinstance(config, EnvConfig):
            raise ValueError(f"config must be an EnvConfig, got {type(config).__name__}.")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r} is not supported: expected None or 'rgb_array'."
            )
        self.config: EnvConfig = (
            config if config is not None else preset_config(preset or "default")
        )
        self.render_mode = render_mode
        self.vehicle_spec = VehicleSpec.from_config(self.config)
        self._body_directions = sensors.beam_directions(self.config.lidar)
        self._substeps = self.config.substeps
        low, high = self.config.flight_volume
        self._volume_low = np.asarray(low, dtype=np.float64)
        self._volume_high = np.asarray(high, dtype=np.float64)
        self.observation_space = self._make_observation_space()
        self._obs_low = self.observation_space["position"].low.astype(np.float64)
        self._obs_high = self.observation_space["position"].high.astype(np.float64)
        self._quaternion = np.array([1.0, 0.0, 0.0, 0.0])
        self._goal32 = np.zeros(3, dtype=np.float32)
        self._target_speed32 = np.zeros(1, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self._forest: world.Forest | None = None
        # The 3D world (config.forest3d): its forest, and the beams as its scan reads them.
        self._forest3d: world3d.Forest3D | None = None
        self._beams3d = lidar3d.beams(self.config.lidar)
        self._no_dead = np.zeros(self.config.lidar.num_rays, dtype=np.bool_)
        self._no_clutter = np.empty(0)
        self._goal = np.zeros(3)
        self._state = np.zeros(dynamics.STATE_DIM)
        self._steps = 0
        self._goal_distance = 0.0
        self._trajectory: list[np.ndarray] = []
        self._last_obs: dict[str, np.ndarray] | None = None
        self._renderer: Any = None  # render.FrameRenderer, built on the first render()
        # Robustness options (EnvConfig.wind, sensor_faults, action_delay, mismatch): the
        # episode's draws, made at reset; None / nominal when an option is off.
        self._true = dynamics.nominal_parameters(self.config.vehicle)
        self._wind: WindField | None = None
        self._faults: sensors.LidarFaults | None = None
        self._actuation: ActuationQueue | None = None
        self._noise: LidarConfig | None = None  # the scans' noise model (lidar + faults)
        self._delay = 0  # this episode's actuation delay [substeps]
        self._next_delay: int | None = None
        # The last action given (the action-rate reward term's reference): hover at reset.
        self._previous_action = np.zeros(ACTION_DIM)
        # Row j: the command acting over substep j of the coming (then the last) period.
        self._commands = np.zeros((self._substeps, 4))
        self._still_air = np.zeros((self._substeps, 3))

    # ------------------------------------------------------------------ spaces
    def _make_observation_space(self) -> spaces.Dict:
        n = self.config.lidar.num_rays
        reach = self.config.lidar.max_range
        margin = VELOCITY_BOUND * self.config.control_period + 1.0
        pos_low = (self._volume_low - margin).astype(np.float32)
        pos_high = (self._volume_high + margin).astype(np.float32)
        return spaces.Dict(
            {
                "points": spaces.Box(-reach, reach, shape=(n, 3), dtype=np.float32),
                "hits": spaces.Box(0.0, 1.0, shape=(n,), dtype=np.float32),
                "position": spaces.Box(pos_low, pos_high, dtype=np.float32),
                "velocity": spaces.Box(-VELOCITY_BOUND, VELOCITY_BOUND, (3,), np.float32),
                "attitude": spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32),
                "goal": spaces.Box(
                    self._volume_low.astype(np.float32),
                    self._volume_high.astype(np.float32),
                    dtype=np.float32,
                ),
                "target_speed": spaces.Box(0.0, MAX_TARGET_SPEED, shape=(1,), dtype=np.float32),
            }
        )

    # ------------------------------------------------------------------ API
    @property
    def forest(self) -> world.Forest:
        """The current episode's ground-truth forest (for evaluation and rendering only).

        Raises:
            NotAvailableIn3DError: in the 3D world (read :attr:`forest3d`; what reads a
                2D forest, the optimal path d*, the privileged oracle and the evaluation
                suites, is not yet available for it).
        """
        if self.config.forest3d is not None:
            raise world3d.NotAvailableIn3DError(
                "env.forest is the 2D world's forest of vertical trunks; this env flies the "
                "3D world (UAVForest3D-v0, config.forest3d): read env.unwrapped.forest3d. "
                "The 3D world's optimal path d*, oracle and suite (forest3d) read that one."
            )
        if self._forest is None:
            raise RuntimeError("call reset() before reading the forest.")
        return self._forest

    @property
    def forest3d(self) -> world3d.Forest3D:
        """The current episode's ground-truth 3D forest (measurement side only).

        Raises:
            ValueError: in the 2D world (``config.forest3d`` is None: read :attr:`forest`).
        """
        if self.config.forest3d is None:
            raise ValueError(
                "this env flies the 2D world (UAVForest-v0, config.forest3d is None): its "
                "forest is env.unwrapped.forest; build the env with preset='forest3d' (or "
                "gym.make('UAVForest3D-v0')) for a 3D forest."
            )
        if self._forest3d is None:
            raise RuntimeError("call reset() before reading the forest.")
        return self._forest3d

    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        options = dict(options or {})
        valid = RESET_OPTION_KEYS if self.config.forest3d is None else RESET_OPTION_KEYS_3D
        unknown = sorted(set(options) - set(valid))
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {unknown}: valid keys are {list(valid)}"
                + (
                    " (this env flies the 3D world: a hand-built scene is given as 'scene', a "
                    "geometry3d.Scene)."
                    if self.config.forest3d is not None
                    else "."
                )
            )
        if self.config.forest3d is not None:
            start, goal = self._reset_world3d(options)
        else:
            generated = world.generate_forest(self.config, self.np_random)
            if options:
                trees = options.get("trees", generated.trees)
                start = options.get("start", generated.start)
                goal = options.get("goal", generated.goal)
                self._forest = world.validate_scene(trees, start, goal, self.config)
            else:
                self._forest = generated
            start = np.asarray(self._forest.start, dtype=np.float64)
            goal = np.asarray(self._forest.goal, dtype=np.float64)
        self._goal = goal
        self._goal32 = goal.astype(np.float32)
        self._target_speed32 = np.array([self._draw_target_speed()], dtype=np.float32)
        self._draw_conditions()
        yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])
        self._state = dynamics.make_state(start, np.zeros(3), np.array([0.0, 0.0, yaw]))
        self._steps = 0
        self._goal_distance = float(np.linalg.norm(goal - start))
        self._trajectory = [start.copy()]
        if self._forest3d is not None:
            clearance = simulation3d.start_clearance(self._forest3d.scene, start)
        else:
            clearance = world.clearance(self._forest.trees, start)
        obs = self._observe()
        info = self._info(
            acceleration=np.zeros(3),
            rotor_acceleration=np.zeros(3),
            thrust=self.config.vehicle.hover_thrust * self._true.thrust_scale,
            clearance=clearance,
            min_clearance_step=clearance,
            collision=False,
            out_of_bounds=False,
            success=False,
            terms=rewards.zero_terms(),
        )
        return obs, info

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self._forest is None and self._forest3d is None:
            raise RuntimeError("call reset() before step().")
        clipped = validate_action(action)
        command = action_to_command(clipped, self.config.vehicle)
        vehicle = self.config.vehicle
        true = self._true
        thrust = command.thrust * true.thrust_scale
        self._schedule(
            (thrust / true.mass, command.roll, command.pitch, command.yaw_rate), self._commands
        )
        # Flat arguments and a plain tuple back, named here: the cheap way across numba's
        # boundary for a per-step call (uav_nav_gym.simulation's docstring).
        wind = self._still_air if self._wind is None else self._wind.advance(self.np_random)
        if self._forest3d is None:
            advanced = simulation.AdvanceResult._make(
                simulation.advance(
                    self._state,
                    self._commands,
                    wind,
                    vehicle.gravity,
                    true.drag,
                    true.attitude_time_constant,
                    self.config.control_period / self._substeps,
                    self._forest.trees,
                    COLLISION_SAMPLE_SPACING,
                )
            )
            scanned = None
        else:
            # The same dynamics; the clearance to every shape and the terrain of the 3D
            # forest, sampled along the substeps as in the 2D world; and the new state's
            # scan in the same compiled call (simulation3d's docstring: one crossing with
            # the scene, not two). This step's spurious returns are drawn here, after the
            # wind, as they were in the scan after the step: nothing between the two draws
            # from np_random, so the same seed gives the same episode.
            stepped = simulation3d.step3d(
                self._state,
                self._commands,
                wind,
                (
                    vehicle.gravity,
                    true.drag,
                    true.attitude_time_constant,
                    self.config.control_period / self._substeps,
                ),
                self._forest3d.scene,
                COLLISION_SAMPLE_SPACING,
                self._scan3d_arguments(),
            )
            advanced = simulation.AdvanceResult._make(stepped[:7])
            scanned = stepped[7:]
        state = self._state = advanced.state
        path_low, path_high = advanced.path_low, advanced.path_high
        clearance, swept = advanced.end_clearance, advanced.swept_clearance
        rotor_acceleration = advanced.rotor_acceleration
        self._steps += 1
        position = state[dynamics.POSITION_SLICE]
        radius = vehicle.radius
        # Along the substeps, not only at the end: a dip below the ground or a hop over
        # the ceiling within one period ends the episode even if the vehicle is back.
        collision = bool(swept < radius or path_low[2] < radius)
        out_of_bounds = bool(
            (path_low < self._volume_low).any() or (path_high > self._volume_high).any()
        )
        offset = self._goal - position
        # Written out (not np.linalg.norm) so BatchedVecEnv's vectorised form is bit-equal.
        goal_distance = math.sqrt(
            offset[0] * offset[0] + offset[1] * offset[1] + offset[2] * offset[2]
        )
        success = bool(goal_distance <= self.config.goal_radius and not collision)
        terminated = bool(collision or out_of_bounds or success)
        truncated = bool(not terminated and self._steps >= self.config.max_steps)
        velocity = state[dynamics.VELOCITY_SLICE]
        speed = math.sqrt(
            velocity[0] * velocity[0] + velocity[1] * velocity[1] + velocity[2] * velocity[2]
        )
        terms = rewards.reward_terms(
            self.config.reward,
            self._goal_distance,
            goal_distance,
            reached_goal=success,
            failed=collision or out_of_bounds,
            action=clipped,
            surface_clearance=clearance - radius,
            speed=speed,
            target_speed=float(self._target_speed32[0]),
            control_period=self.config.control_period,
            rotor_acceleration=math.sqrt(
                rotor_acceleration[0] * rotor_acceleration[0]
                + rotor_acceleration[1] * rotor_acceleration[1]
                + rotor_acceleration[2] * rotor_acceleration[2]
            ),
            previous_action=self._previous_action,
        )
        self._previous_action = clipped.copy()  # validate_action may return the caller's
        self._goal_distance = goal_distance
        if self.render_mode is not None:
            self._trajectory.append(position)
        obs = self._observe(scanned)
        info = self._info(
            acceleration=advanced.acceleration,
            rotor_acceleration=rotor_acceleration,
            thrust=thrust,
            clearance=clearance,
            min_clearance_step=swept,
            collision=collision,
            out_of_bounds=out_of_bounds,
            success=success,
            terms=terms,
        )
        reward = float(sum(terms.values()))
        return obs, reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'.")
            return None
        if self._renderer is None:
            from uav_nav_gym.render import FrameRenderer

            self._renderer = FrameRenderer(self.config)
        forest = self._forest if self._forest3d is None else self._forest3d
        if forest is None:
            raise RuntimeError("call reset() before render().")
        return self._renderer.frame(forest, np.asarray(self._trajectory), self._last_obs)

    @property
    def target_speed(self) -> float:
        """This episode's commanded cruise speed [m/s] (as observed, float32 precision)."""
        return float(self._target_speed32[0])

    def delay_next_action(self, seconds: float) -> int:
        """Make the next :meth:`step`'s action take effect ``seconds`` after it is given
        (rounded up to a whole physics substep), instead of after ``config.action_delay``.

        For the evaluation's compute-aware latency (``--latency measured``): call it with
        the pilot's measured compute time for that action just before ``step``. Applies to
        one action only; until a delayed action arrives the previous command keeps acting.
        :class:`~uav_nav_gym.vec_env.BatchedVecEnv` flies ``config.action_delay`` only.

        Returns:
            The delay in substeps (of ``config.substep_duration`` seconds).

        Raises:
            ValueError: ``seconds`` is negative or not finite.
        """
        if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds >= 0):
            raise ValueError(
                f"seconds={seconds!r} is invalid: expected a finite delay >= 0 s (the "
                "compute time of the action about to be stepped)."
            )
        self._next_delay = delay_substeps(float(seconds), self.config.substep_duration)
        return self._next_delay

    @property
    def action_delay_substeps(self) -> int:
        """This episode's actuation delay in physics substeps (``config.action_delay``,
        drawn at reset when it is a range; 0 in an episode without the delay)."""
        return self._delay

    @property
    def true_vehicle(self) -> dynamics.PhysicalParameters:
        """The vehicle this episode really flies (mass, drag, thrust scale, attitude time
        constant); differs from ``vehicle_spec`` under ``config.mismatch``. Measurement
        side only: a pilot knows ``vehicle_spec``."""
        return self._true

    @property
    def mean_wind(self) -> np.ndarray:
        """(3,) this episode's mean wind [m/s], world frame (zeros without wind).
        Measurement side only; ``info["wind"]`` has the wind including gusts."""
        return np.zeros(3) if self._wind is None else self._wind.mean.copy()

    @property
    def episode_faults(self) -> sensors.LidarFaults | None:
        """This episode's lidar faults (None when ``config.sensor_faults`` is off).
        Measurement side only."""
        return self._faults

    # ------------------------------------------------------------------ internals
    def _reset_world3d(self, options: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        """Draw (always, so the random stream does not depend on the options) and set the
        episode's 3D forest, or the hand-built one of ``options``; its start and goal."""
        config = self.config.forest3d
        assert config is not None
        generated = world3d.generate_forest3d(config, self.np_random, check_route=True)
        if options:
            self._forest3d = world3d.hand_built_forest3d(
                options.get("scene", generated.scene),
                options.get("start", generated.start),
                options.get("goal", generated.goal),
                generated.bounds,
                self.config.vehicle.radius,
            )
        else:
            self._forest3d = generated
        forest = self._forest3d
        return np.array(forest.start, dtype=np.float64), np.array(forest.goal, dtype=np.float64)

    def _draw_target_speed(self) -> float:
        # Drawn after the forest so a speed range leaves each seed's forest unchanged, and
        # not at all for a fixed speed so its random stream is the one of earlier versions.
        return draw_severity(self.config.target_speed, self.np_random)

    def _draw_conditions(self) -> None:
        # Drawn after the forest and the target speed, in this order, each only when its
        # option is on (uav_nav_gym.randomization: whether the episode has it, then its
        # severities and random parts), so with every option off the stream is unchanged.
        config = self.config
        rng = self.np_random
        wind, mismatch, faults = config.wind, config.mismatch, config.sensor_faults
        self._wind = (
            WindField(wind, config.substep_duration, self._substeps, rng)
            if episode_has(wind.enabled, wind.probability, rng)
            else None
        )
        self._true = (
            dynamics.perturbed_parameters(config.vehicle, mismatch, rng)
            if episode_has(mismatch.enabled, mismatch.probability, rng)
            else dynamics.nominal_parameters(config.vehicle)
        )
        self._faults = (
            sensors.draw_faults(faults, config.lidar, self._body_directions, rng)
            if episode_has(faults.enabled, faults.probability, rng)
            else None
        )
        self._noise = sensors.episode_noise(config.lidar, self._faults)
        delayed = episode_has(
            config.action_delay_range[1] > 0, config.action_delay_probability, rng
        )
        self._delay = (
            delay_substeps(draw_severity(config.action_delay, rng), config.substep_duration)
            if delayed
            else 0
        )
        self._actuation = None
        self._next_delay = None
        self._previous_action = np.zeros(ACTION_DIM)
        # Until the first command arrives the vehicle flies action 0 (hover, level).
        true = self._true
        hover = config.vehicle.hover_thrust * true.thrust_scale
        self._commands[:] = (hover / true.mass, 0.0, 0.0, 0.0)

    def _schedule(self, row: tuple[float, float, float, float], commands: np.ndarray) -> None:
        """Write the command acting over each substep of the coming period into
        ``commands`` (S, 4), which holds the last period's on entry. ``row`` is the new
        action's [T/m, roll, pitch, yaw rate] (true thrust over true mass)."""
        delay = self._delay if self._next_delay is None else self._next_delay
        self._next_delay = None
        if self._actuation is None:
            if delay == 0:
                commands[:] = row
                return
            self._actuation = ActuationQueue(self._substeps, commands[-1])
        self._actuation.schedule(np.array(row), delay, commands)

    def _observe(self, scanned: tuple[np.ndarray, ...] | None = None) -> dict[str, np.ndarray]:
        """The observation of the current state; in the 3D world ``scanned`` is its
        observation arrays when :func:`simulation3d.step3d` already made them (None: scan
        here)."""
        state = self._state
        lidar = self.config.lidar
        faults = self._faults
        if scanned is not None:
            points, hits, ranges, position, velocity, self._quaternion = scanned
        elif self._forest3d is not None:
            points, hits, ranges, position, velocity, self._quaternion = self._scan3d(state)
        elif faults is None:
            points, hits, ranges, position, velocity, self._quaternion = simulation.observe(
                state,
                self._forest.trees,
                self._body_directions,
                lidar.max_range,
                self._obs_low,
                self._obs_high,
                VELOCITY_BOUND,
            )
        else:
            points, hits, ranges, position, velocity, self._quaternion = simulation.observe_faulty(
                state,
                self._forest.trees,
                self._body_directions,
                lidar.max_range,
                self._obs_low,
                self._obs_high,
                VELOCITY_BOUND,
                faults.kernel_parameters,
                faults.clutter_draws(lidar.num_rays, self.np_random),
            )
        if self._noise is not None:
            points, hits = sensors.apply_noise(
                ranges, hits, self._noise, self._body_directions, self.np_random
            )
        # The position is clipped only on the step that leaves the volume (which
        # terminates), so the observation always lies inside observation_space.
        obs = {
            "points": points,
            "hits": hits,
            "position": position,
            "velocity": velocity,
            "attitude": self._quaternion.astype(np.float32),
            "goal": self._goal32.copy(),
            "target_speed": self._target_speed32.copy(),
        }
        self._last_obs = obs
        return obs

    def _scan3d(self, state: np.ndarray) -> tuple[np.ndarray, ...]:
        """The 3D world's observation arrays (:func:`simulation3d.observe3d`), with this
        episode's lidar faults when it has them (drawn as in the 2D world)."""
        assert self._forest3d is not None
        return simulation3d.observe3d(state, self._forest3d.scene, *self._scan3d_arguments())

    def _scan3d_arguments(self) -> tuple[Any, ...]:
        """The arguments after the scene of :func:`simulation3d.observe3d` (as one tuple,
        :func:`simulation3d.step3d`'s ``lidar``): the beams, the observation's bounds and the lidar
        faults tuple, this step's spurious returns drawn from ``np_random`` when the
        episode has clutter."""
        beams = self._beams3d
        faults = self._faults
        if faults is None:
            sensed, dead, clutter, low, high = (
                beams.max_range,
                self._no_dead,
                self._no_clutter,
                0.0,
                0.0,
            )
        else:
            sensed, dead = faults.sensed_range, faults.dead
            clutter = faults.clutter_draws(self.config.lidar.num_rays, self.np_random)
            low, high = faults.clutter_range
        return (
            beams,
            self._obs_low,
            self._obs_high,
            VELOCITY_BOUND,
            (float(sensed), dead, clutter, float(low), float(high)),
        )

    def _info(
        self,
        *,
        acceleration: np.ndarray,
        rotor_acceleration: np.ndarray,
        thrust: float,
        clearance: float,
        min_clearance_step: float,
        collision: bool,
        out_of_bounds: bool,
        success: bool,
        terms: dict[str, float],
    ) -> dict[str, Any]:
        # No copies needed: every state array is a fresh one (simulation.advance returns
        # a new array and nothing writes into it), so these views never change later.
        state = self._state
        info: dict[str, Any] = {
            "time": self._steps * self.config.control_period,
            "position": state[dynamics.POSITION_SLICE],
            "velocity": state[dynamics.VELOCITY_SLICE],
            "acceleration": acceleration,
            "rotor_acceleration": rotor_acceleration,
            "euler": state[dynamics.EULER_SLICE],
            "attitude": self._quaternion,
            "thrust": float(thrust),
            "clearance": float(clearance),
            "min_clearance_step": float(min_clearance_step),
            "goal_distance": float(self._goal_distance),
            "collision": collision,
            "out_of_bounds": out_of_bounds,
            "is_success": success,
            "wind": self._still_air[0].copy() if self._wind is None else self._wind.current,
        }
        for name, value in terms.items():
            info[f"reward_{name}"] = float(value)
        return info


def make_forest3d(
    preset: str | None = None, config: EnvConfig | None = None, render_mode: str | None = None
) -> UAVForestEnv:
    """The entry point of ``UAVForest3D-v0``: a :class:`UAVForestEnv` of the 3D world.

    Args:
        preset: a preset of the 3D world (``"forest3d"``, the default when no config is
            given); config: an :class:`EnvConfig` whose ``forest3d`` is set; give one of
            the two. render_mode: as :class:`UAVForestEnv`.

    Raises:
        ValueError: a preset or config of the 2D world (that is ``UAVForest-v0``), or both
            a preset and a config.
    """
    if config is None:
        name = "forest3d" if preset is None else preset
        if name not in PRESET_NAMES_3D:
            raise ValueError(
                f"preset={name!r} is not a preset of the 3D world: UAVForest3D-v0 takes "
                f"{', '.join(PRESET_NAMES_3D)} (the 2D world's presets are UAVForest-v0's)."
            )
        return UAVForestEnv(preset=name, render_mode=render_mode)
    if isinstance(config, EnvConfig) and config.forest3d is None:
        raise ValueError(
            "config.forest3d is None: that config flies the 2D world (UAVForest-v0); give "
            "UAVForest3D-v0 a config with forest3d=Forest3DConfig(...), e.g. "
            "dataclasses.replace(preset('forest3d'), ...)."
        )
    return UAVForestEnv(preset=preset, config=config, render_mode=render_mode)
