"""What an evaluation flies: pilots, cells and seeds, expanded into picklable jobs.

In the 3D world's cells the names of :data:`PILOTS_3D` are built with their 3D options
(:meth:`PolicySource.build` with ``world3d=True``).

Every planner flies the same seeds of every cell (a paired comparison; a cell is a preset
at a commanded speed, tree density and condition, :mod:`evaluation.cells`). A cell whose
forest is fixed (``ForestConfig.fixed_seed`` set, e.g. ``paper``) is flown once per
planner: more seeds would only repeat the same deterministic episode.

A pilot's ``reset(seed)`` never receives the episode seed itself, only
:func:`uav_nav_gym.seeding.policy_seed` of it under the run's key (a keyed hash, derived
by :func:`uav_nav_gym.rollout.run_episode`), so a submitted agent cannot regenerate or
recognise the forest it is about to fly.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from evaluation.cells import Cell
from planners.base import Policy, load_policy_from_path, make_policy
from uav_nav_gym.spec import VehicleSpec

# Planner-belief snapshots every this many control steps (1 s at tau = 0.1 s).
SNAPSHOT_EVERY = 10

Key = tuple[str, int, str]
"""(planner, seed, cell name): one row of episodes.csv."""
PRIVILEGED_PILOTS: tuple[str, ...] = ("oracle",)
"""Pilots built by the evaluation with ground truth (never by planners.make_policy)."""
PILOTS_3D: dict[str, tuple[str, dict[str, Any]]] = {
    "mpc": ("mpc", {"planning": "3d"}),
    "mpc_columns": ("mpc", {"planning": "columns"}),
    "apf": ("apf", {"repulsion": "sectors", "influence_distance": 0.8}),
    "apf_rings": ("apf", {}),
    "ppo": ("ppo", {}),
}
"""How the 3D world's cells build these names: (registered planner, options). ``mpc`` is
the MPC in its 3D planning mode, ``mpc_columns`` the same MPC in the column mode it flies
``UAVForest-v0`` with, ``apf`` the APF with its 3D settings (each azimuth sector's nearest
return pushes once, from 0.8 m; chosen on tuning seeds 1000-1007, docs/pilots.md) and
``apf_rings`` the APF as tuned for ``UAVForest-v0``, ``ppo`` the PPO, which picks the model
trained on ``UAVForest3D-v0`` for the 3D lidar (``planners/ppo/models/ppo_uavforest3d.zip``,
:func:`planners.ppo.policy.default_model`). Any other registered name is built as
in 2D; the ``oracle`` of a 3D cell is :class:`~evaluation.measurement.oracle3d.OraclePilot3D`."""
ONLY_3D_PILOTS: tuple[str, ...] = tuple(
    name for name, (planner, _) in PILOTS_3D.items() if name != planner
)
"""Names that exist only in the 3D world's cells (variants of a registered planner)."""


def display_name(planner: str) -> str:
    """How tables, figures and progress lines name a planner: a privileged one (the
    ``oracle``, which reads the true forest) is marked as such wherever it appears."""
    return f"{planner} (privileged)" if planner in PRIVILEGED_PILOTS else planner


_NAME_PATTERN = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")


def valid_name(name: str) -> bool:
    """Whether ``name`` can name a planner (it becomes part of file names)."""
    return bool(_NAME_PATTERN.match(name))


@dataclass(frozen=True)
class PolicySource:
    """How to build one pilot: a registered name, or a user factory's import path.

    Attributes:
        name: the planner's name in the results (``planner`` column, figure legends).
        path: ``"package.module:Factory"`` for a user policy; None for the pilots of
            :func:`planners.base.make_policy`.
    """

    name: str
    path: str | None = None

    @property
    def privileged(self) -> bool:
        """Whether the evaluation hands this pilot the true forest (the ``oracle``)."""
        return self.path is None and self.name in PRIVILEGED_PILOTS

    def build(self, spec: VehicleSpec, world3d: bool = False) -> Policy:
        """A fresh policy for a vehicle ``spec`` (its planner's module imported on first
        use, as :func:`planners.base.make_policy` does); ``world3d``: for a cell of the 3D
        world (then the names of :data:`PILOTS_3D` get their 3D options).

        Raises:
            ValueError: a name of :data:`ONLY_3D_PILOTS` outside the 3D world.
        """
        if self.path is not None:
            return load_policy_from_path(self.path, spec)
        if self.privileged:
            # Imported here: the oracle is the MPC (scipy's SLSQP, the compiled kernels), and
            # a worker that flies only other pilots should not pay for it at start-up.
            if world3d:
                from evaluation.measurement.oracle3d import OraclePilot3D

                return OraclePilot3D(spec)
            from evaluation.measurement.oracle import OraclePilot

            return OraclePilot(spec)
        if world3d and self.name in PILOTS_3D:
            planner, options = PILOTS_3D[self.name]
            return make_policy(planner, spec, **options)
        if self.name in ONLY_3D_PILOTS:
            raise ValueError(
                f"planner {self.name!r} is a pilot of the 3D world (UAVForest3D-v0) only: "
                "fly it in a forest3d cell, or use 'mpc' / 'apf' here."
            )
        return make_policy(self.name, spec)


@dataclass(frozen=True)
class EpisodeJob:
    """One episode to fly.

    Attributes:
        policy: the pilot.
        cell: preset, commanded speed, density and condition.
        seed: ``env.reset(seed=...)``; the policy gets
            ``seeding.policy_seed(seed, policy_key)``.
        policy_key: the run's key (16 bytes, :func:`uav_nav_gym.seeding.new_policy_key`).
        keep_trajectory: save the trajectory (and the policy's diagnostics every
            ``SNAPSHOT_EVERY`` steps) for the figures; set for each cell's first seed.
    """

    policy: PolicySource
    cell: Cell
    seed: int
    policy_key: bytes
    keep_trajectory: bool = False

    @property
    def key(self) -> Key:
        """(planner, seed, cell name)."""
        return (self.policy.name, self.seed, self.cell.name)

    @property
    def preset(self) -> str:
        """The cell's preset."""
        return self.cell.preset


def cell_seeds(cell: Cell, episodes: int, seed: int) -> list[int]:
    """Seeds flown in ``cell``: ``seed .. seed + episodes - 1``, or just ``seed`` when its
    forest is fixed."""
    if cell.fixed_forest:
        return [seed]
    return list(range(seed, seed + episodes))


def build_plan(
    policies: list[PolicySource],
    cells: list[Cell],
    episodes: int,
    seed: int,
    policy_key: bytes,
) -> list[EpisodeJob]:
    """All jobs, seed-major within each cell (every planner on a seed before the next
    seed), so that an interrupted run leaves complete pairs rather than one planner's
    seeds; every job carries the run's ``policy_key``."""
    if episodes < 1:
        raise ValueError(f"episodes={episodes} is invalid: expected at least 1 per cell.")
    names = [cell.name for cell in cells]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ValueError(f"cells {duplicates} appear more than once in the grid.")
    jobs: list[EpisodeJob] = []
    for cell in cells:
        for index, episode_seed in enumerate(cell_seeds(cell, episodes, seed)):
            for policy in policies:
                job = EpisodeJob(policy, cell, episode_seed, policy_key, index == 0)
                jobs.append(job)
    return jobs


def showcase_seeds(jobs: list[EpisodeJob]) -> dict[str, int]:
    """The seed whose trajectories are kept, per cell name (in plan order)."""
    seeds: dict[str, int] = {}
    for job in jobs:
        if job.keep_trajectory:
            seeds.setdefault(job.cell.name, job.seed)
    return seeds
