"""The PPO pilot: a stable-baselines3 PPO model trained by ``python -m train.ppo``.

By default it loads the shipped model that fits the vehicle spec it is given
(:func:`default_model`): ``planners/ppo/models/ppo_uavforest.zip`` for ``UAVForest-v0``'s
lidar, ``planners/ppo/models/ppo_uavforest3d.zip`` for ``UAVForest3D-v0``'s (32 x 90 beams,
+-30 degrees, 5 m); how each was trained and how well it flies: the ``.json`` card beside
it. The network acts on the raw observation; its preprocessing lives in
:class:`planners.ppo.features.LidarGoalExtractor` (the 3D model's with ``encoding="3d"``,
:mod:`planners.ppo.features3d`), stored inside the model.

Loading is on CPU, and the model's spaces are checked against the ones the
:class:`~uav_nav_gym.spec.VehicleSpec` implies (lidar rays, range, flight volume), so a
model trained for another sensor or arena fails at construction with an explanation
instead of flying blind.
"""

from __future__ import annotations

import logging
import math
import sys
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces

from planners.base import Observation
from planners.ppo.memory import MEMORY_KEYS, PilotMemory, has_memory
from uav_nav_gym.config import LIDAR_3D
from uav_nav_gym.spec import VehicleSpec

logger = logging.getLogger(__name__)

DEFAULT_MODEL = Path(__file__).resolve().parent / "models" / "ppo_uavforest.zip"
"""The shipped model of ``UAVForest-v0`` (the 2D world's 16 x 90-beam lidar)."""
DEFAULT_MODEL_3D = DEFAULT_MODEL.with_name("ppo_uavforest3d.zip")
"""The shipped model of ``UAVForest3D-v0`` (its 32 x 90-beam lidar, the 3D encoding)."""
SHIPPED_MODELS: tuple[Path, ...] = (DEFAULT_MODEL, DEFAULT_MODEL_3D)
OBSERVATION_KEYS: tuple[str, ...] = (
    "points",
    "hits",
    "position",
    "velocity",
    "attitude",
    "goal",
    "target_speed",
)
"""Every key of the env's observation; a model reads the subset it was trained on (the
shipped model, like every model since v2, reads all of them; a model trained before
``target_speed`` existed ignores that key). A model trained with the pilot's memory
(``--pilot-memory``) also reads :data:`planners.ppo.memory.MEMORY_KEYS`, which the pilot
adds itself (:class:`planners.ppo.memory.PilotMemory`)."""

# Schedules and the rollout buffer are only needed to continue training; replacing them at
# load time means inference never unpickles training-side code (planners/ must not depend
# on train/).
_INFERENCE_OBJECTS: dict[str, Any] = {
    "learning_rate": 0.0,
    "lr_schedule": lambda _: 0.0,
    "clip_range": lambda _: 0.0,
    "rollout_buffer_class": None,
    "rollout_buffer_kwargs": {},
}


def expected_shapes(spec: VehicleSpec) -> dict[str, tuple[int, ...]]:
    """Observation shapes an env with this spec produces (N = spec.lidar.num_rays)."""
    n = spec.lidar.num_rays
    return {
        "points": (n, 3),
        "hits": (n,),
        "position": (3,),
        "velocity": (3,),
        "attitude": (4,),
        "goal": (3,),
        "target_speed": (1,),
        "previous_action": (4,),
        "velocity_change": (3,),
    }


def check_spaces(
    observation_space: spaces.Space,
    action_space: spaces.Space,
    spec: VehicleSpec,
    source: str,
    extractor_kwargs: dict[str, Any] | None = None,
) -> None:
    """Raise ``ValueError`` (naming ``source``) unless the spaces fit ``spec``.

    Checked: the ``Dict`` keys and shapes (the lidar's ray count), the lidar range (the
    ``points`` bound), the flight volume (the ``goal`` bounds), the (4,) [-1, 1] action,
    and, if given, the extractor's ring count and field of view.
    """
    fix = "train a model for this configuration with `python -m train.ppo` (see train/)."
    if not isinstance(observation_space, spaces.Dict):
        raise ValueError(
            f"{source}: expected a Dict observation space with keys {list(OBSERVATION_KEYS)}, "
            f"got {observation_space}; {fix}"
        )
    got_keys = sorted(observation_space.spaces)
    foreign = sorted(set(got_keys) - set(OBSERVATION_KEYS) - set(MEMORY_KEYS))
    missing_lidar = sorted({"points", "hits", "goal"} - set(got_keys))
    if foreign or missing_lidar:
        raise ValueError(
            f"{source}: observation keys {got_keys} are not a subset of the env's "
            f"{sorted(OBSERVATION_KEYS)} that includes points, hits and goal; {fix}"
        )
    shapes = expected_shapes(spec)
    known = OBSERVATION_KEYS + MEMORY_KEYS
    for key in sorted(got_keys, key=known.index):
        shape = shapes[key]
        got = tuple(observation_space[key].shape)
        if got != shape:
            raise ValueError(
                f"{source}: observation {key!r} has shape {got}, but this vehicle spec implies "
                f"{shape} (lidar {spec.lidar.channels} channels x {spec.lidar.azimuth_bins} "
                f"bins = {spec.lidar.num_rays} rays); the model was trained for a different "
                f"sensor; {fix}"
            )
    trained_range = float(np.max(observation_space["points"].high))
    if not math.isclose(trained_range, spec.lidar.max_range, rel_tol=1e-5):
        raise ValueError(
            f"{source}: the model was trained with lidar max_range {trained_range} m, the spec "
            f"has {spec.lidar.max_range} m; {fix}"
        )
    goal = observation_space["goal"]
    same_volume = np.allclose(goal.low, spec.flight_volume_low, atol=1e-4) and np.allclose(
        goal.high, spec.flight_volume_high, atol=1e-4
    )
    # A smaller volume inside the trained one (the `paper` preset's 32 x 14 m course for a
    # model trained on the default 38 x 16 m) still gives observations the model has seen;
    # only its sense of where the geofence lies is then too generous, which the evaluation
    # reports as out-of-bounds episodes if it matters.
    inside = np.all(goal.low <= np.asarray(spec.flight_volume_low) + 1e-4) and np.all(
        goal.high >= np.asarray(spec.flight_volume_high) - 1e-4
    )
    if not inside:
        raise ValueError(
            f"{source}: the model was trained for the flight volume {goal.low.tolist()} .. "
            f"{goal.high.tolist()} m, the spec has {list(spec.flight_volume_low)} .. "
            f"{list(spec.flight_volume_high)} m, which does not lie inside it; {fix}"
        )
    if not same_volume:
        logger.warning(
            "%s: trained for the flight volume %s .. %s m; flying the smaller %s .. %s m.",
            source,
            goal.low.tolist(),
            goal.high.tolist(),
            list(spec.flight_volume_low),
            list(spec.flight_volume_high),
        )
    if not (
        isinstance(action_space, spaces.Box)
        and action_space.shape == (4,)
        and np.allclose(action_space.low, -1.0)
        and np.allclose(action_space.high, 1.0)
    ):
        raise ValueError(
            f"{source}: expected the action space Box(-1, 1, (4,)), got {action_space}; {fix}"
        )
    if extractor_kwargs:
        channels = extractor_kwargs.get("channels", spec.lidar.channels)
        fov = extractor_kwargs.get("elevation_fov", spec.lidar.elevation_fov)
        if channels != spec.lidar.channels or not math.isclose(
            fov, spec.lidar.elevation_fov, rel_tol=1e-6
        ):
            raise ValueError(
                f"{source}: the model's extractor expects {channels} lidar channels over "
                f"+-{fov:.4f} rad, the spec has {spec.lidar.channels} over "
                f"+-{spec.lidar.elevation_fov:.4f} rad; {fix}"
            )


def _alias_pre_package_modules() -> None:
    """Let models pickled before the pilots became packages find their classes.

    Models saved before version 0.2 store the extractor and policy classes under
    ``planners.ppo_features``; that module now lives at ``planners.ppo.features``.
    """
    from planners.ppo import features

    sys.modules.setdefault("planners.ppo_features", features)


def _missing_module_hint(path: Path, error: ModuleNotFoundError) -> str:
    """What to install when unpickling ``path`` needs a module that is not importable."""
    missing = error.name or str(error)
    if missing.split(".")[0] == "numpy":
        # numpy 2 renamed numpy.core to numpy._core; its pickles name the new module.
        return (
            f"PPO model file {path} was saved with numpy >= 2 (it refers to {missing}) "
            f"but numpy {np.__version__} is installed: run `pip install 'numpy>=2'`."
        )
    return (
        f"PPO model file {path} needs the module {missing}, which is not installed: "
        f"install the package that provides it ({type(error).__name__}: {error})."
    )


_ModelKey = tuple[str, int, int]
"""(resolved path, modification time [ns], size [bytes]) of a model file."""

_LOADED: dict[_ModelKey, Any] = {}
"""Models this process has loaded, shared read-only by every :class:`PpoPolicy` built from
the same unchanged file: an evaluation worker flies many episodes and builds a fresh
policy for each, and reading the zip cost more than a short episode's flight."""


def load_model(path: str | Path, spec: VehicleSpec) -> Any:
    """The PPO model at ``path`` on CPU, checked against ``spec``.

    Loaded once per process and file version: later calls for the same resolved path,
    with the file's modification time and size unchanged, return the same object (treat
    it as read-only; inference does not change it). A rewritten file is loaded afresh.

    Raises:
        FileNotFoundError: no file at ``path``.
        ValueError: the file is not a readable PPO model, or its spaces do not fit ``spec``.
        ImportError: the model needs a module this environment lacks (a model saved with
            numpy 2, such as the shipped one, loaded under numpy 1.x); says what to install.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"PPO model file {path} does not exist: pass model=PATH to a .zip saved by "
            "`python -m train.ppo`, or omit model= to use the shipped "
            f"{DEFAULT_MODEL.relative_to(DEFAULT_MODEL.parents[3])}."
        )
    status = path.stat()
    key = (str(path.resolve()), status.st_mtime_ns, status.st_size)
    model = _LOADED.get(key)
    if model is None:
        model = _read_model(path)
        # Only the newest version of a file is kept: a retrained model replaces the old.
        for stale in [k for k in _LOADED if k[0] == key[0]]:
            del _LOADED[stale]
        _LOADED[key] = model
    # Checked on every call: one file may be asked to fit different vehicle specs.
    extractor_kwargs = dict(model.policy_kwargs.get("features_extractor_kwargs") or {})
    check_spaces(model.observation_space, model.action_space, spec, str(path), extractor_kwargs)
    return model


def _read_model(path: Path) -> Any:
    """Read the zip at ``path`` on CPU, in inference mode (no space checks)."""
    from stable_baselines3 import PPO  # deferred: importing SB3 takes about a second

    _alias_pre_package_modules()
    try:
        model = PPO.load(path, device="cpu", custom_objects=_INFERENCE_OBJECTS)
    except ModuleNotFoundError as error:
        raise ImportError(_missing_module_hint(path, error)) from error
    except (zipfile.BadZipFile, EOFError, OSError, KeyError, ValueError, RuntimeError) as error:
        raise ValueError(
            f"PPO model file {path} is corrupt or not a stable-baselines3 PPO model "
            f"({type(error).__name__}: {error}); re-download it or retrain with "
            "`python -m train.ppo`."
        ) from error
    except Exception as error:  # unpickling arbitrary bytes can raise almost anything
        raise ValueError(
            f"PPO model file {path} could not be loaded ({type(error).__name__}: {error}); "
            "it is corrupt or was saved by an incompatible stable-baselines3; retrain with "
            "`python -m train.ppo`."
        ) from error
    model.policy.set_training_mode(False)
    return model


def default_model(spec: VehicleSpec) -> Path:
    """The shipped model that fits ``spec`` (:func:`check_spaces`): the 3D world's when the
    spec's lidar has the 3D lidar's rings and field, otherwise the 2D world's, tried in
    that order of preference and the other next.

    Raises:
        ValueError: no shipped model fits; the message says what each expects and how to
            fly this spec (train a model for it, pass ``model=PATH``).
    """
    lidar = spec.lidar
    looks_3d = lidar.channels == LIDAR_3D.channels and math.isclose(
        lidar.elevation_fov, LIDAR_3D.elevation_fov, rel_tol=1e-6
    )
    order = (DEFAULT_MODEL_3D, DEFAULT_MODEL) if looks_3d else SHIPPED_MODELS
    reasons = []
    for path in order:
        if not path.is_file():
            reasons.append(f"{path.name}: not installed")
            continue
        try:
            load_model(path, spec)
        except ValueError as error:
            reasons.append(str(error))
            continue
        return path
    raise ValueError(
        f"no shipped PPO model fits this vehicle spec (lidar {lidar.channels} channels x "
        f"{lidar.azimuth_bins} bins over +-{math.degrees(lidar.elevation_fov):g} degrees, "
        f"{lidar.max_range:g} m): " + " | ".join(reasons) + ". Train one for it "
        "(`python -m train.ppo`, `--world 3d` for UAVForest3D-v0) and pass model=PATH."
    )


class PpoPolicy:
    """The PPO pilot (see the module docstring).

    Args:
        spec: the vehicle the model must fit.
        model: path to a ``.zip`` from ``python -m train.ppo``; None = the shipped model
            that fits ``spec`` (:func:`default_model`: the 2D or the 3D world's). An
            explicit model that does not fit ``spec`` (the 2D model on the 3D lidar, say)
            is refused with a ``ValueError`` saying what it expects.
        deterministic: act with the Gaussian's mean (True, the evaluated behaviour) or
            sample from it (False; ``reset(seed)`` then seeds torch's global generator so
            a seeded episode is reproducible).
    """

    name = "ppo"
    OPTIONS = ("model", "deterministic")

    def __init__(
        self, spec: VehicleSpec, model: str | Path | None = None, deterministic: bool = True
    ) -> None:
        self.spec = spec
        self.model_path = Path(model) if model is not None else default_model(spec)
        self.deterministic = bool(deterministic)
        # Shared with every other PpoPolicy of this process on the same file (read-only).
        self.model = load_model(self.model_path, spec)
        shapes = expected_shapes(spec)
        self._shapes = {key: shapes[key] for key in self.model.observation_space.spaces}
        # A model trained with the pilot's memory gets it from the pilot, not the env.
        self._memory = PilotMemory() if has_memory(self.model.observation_space) else None
        self.diagnostics: dict[str, Any] = {}

    def reset(self, seed: int | None = None) -> None:
        self.diagnostics = {}
        if self._memory is not None:
            self._memory.reset()
        if seed is not None and not self.deterministic:
            torch.manual_seed(seed)

    def act(self, obs: Observation) -> np.ndarray:
        """(4,) float32 action in [-1, 1] for one observation (shapes of the spec)."""
        if self._memory is not None:
            obs = self._memory.augment(obs)
        batch: dict[str, torch.Tensor] = {}
        for key, shape in self._shapes.items():
            value = np.asarray(obs[key], dtype=np.float32)
            if value.shape != shape:
                raise ValueError(
                    f"obs[{key!r}] has shape {value.shape}, expected {shape} for this spec; "
                    "pass one unbatched observation from the env."
                )
            batch[key] = torch.from_numpy(np.ascontiguousarray(value)[None])
        # One intra-op thread for a batch of one: with two, thread hand-offs made a step
        # ~10x slower on a busy 2-core machine. Restored afterwards (no global side effect).
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            with torch.no_grad():
                # SB3's predict() minus its generic input checks (done above for this spec).
                action = self.model.policy._predict(batch, deterministic=self.deterministic)
        finally:
            torch.set_num_threads(threads)
        action = np.clip(action.numpy().astype(np.float32).reshape(4), -1.0, 1.0)
        if self._memory is not None:
            self._memory.record(action)
        return action
