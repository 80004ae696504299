"""Named evaluation grids (``evaluate.py --suite NAME``).

A :class:`Suite` gives the default axes of a grid: presets x commanded speeds x tree
densities x conditions, the pilots and the seeds per cell. Any axis can be overridden on
the command line (``--preset``, ``--speeds``, ``--densities``, ``--conditions``,
``--planners``, ``--episodes``); the cells are the product of the axes.

- ``standard``: what ``python evaluate.py`` runs (the default): MPC, APF and PPO on the
  ``paper`` forest and 50 ``default`` forests at the paper's 1 m/s.
- ``table1``: the ``paper`` forest alone (the paper's Table I).
- ``speed``: every pilot, the privileged ``oracle`` included, at commanded speeds 1-4
  m/s and densities 0.05-0.3 trees/m^2 on the ``default`` forest layout, 20 seeds a cell
  (after Loquercio et al. 2021: success rate against commanded speed per density).
- ``robust``: MPC, APF and PPO on the same ``default`` forests under the nominal model and
  each perturbation of :mod:`evaluation.conditions` alone, graded by severity (wind 1-4
  m/s, lidar faults light / moderate / heavy, actuation latency 25 / 50 / 100 ms, measured
  latency, model mismatch +-10 / 20 / 30%: 15 conditions); the summary adds the change of
  each against nominal, paired by seed (:mod:`evaluation.reporting.robustness`). The
  single-severity names (``wind``, ``faults``, ``mismatch``) still fly one severity each
  with ``--conditions``.
- ``forest3d``: the 3D world (``UAVForest3D-v0``): tree density x share of 3D obstacles
  (``Forest3DConfig.density`` 0.06 / 0.11 trunks/m^2 x ``clutter`` 0.3 / 0.9, the
  generator's difficulty knobs; 0.11 / 0.9 are its defaults) at 1 and 2 m/s, 10 seeds a
  cell, with the MPC in its 3D mode (``mpc``), the same MPC in the column mode it flies
  the 2D world with (``mpc_columns``), the APF with its 3D settings (``apf``) and the
  privileged 3D ``oracle`` (:data:`evaluation.plan.PILOTS_3D`), and the PPO with its model
  trained on the 3D world (``ppo``; the suite's note in summary.md names it).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

from evaluation.cells import NOMINAL, Cell
from evaluation.conditions import GRADED_CONDITIONS
from uav_nav_gym.config import PRESET_NAMES_3D


@dataclass(frozen=True)
class Suite:
    """A named grid.

    Attributes:
        name: ``--suite`` value.
        description: one line for ``--help``.
        planners: pilots flown by default.
        presets, speeds, densities, conditions: the default axes (a density of None
            keeps the preset's own).
        episodes: seeds per cell by default (a fixed-forest preset flies one).
        named_axes: cell names spell out speed and density (grids that sweep them).
        clutters: the shares of 3D obstacles of the 3D presets' cells (None keeps the
            preset's own; a 2D preset's cells always have None).
        notes: lines the summary prints with the suite's tables (what it leaves out, why).
    """

    name: str
    description: str
    planners: tuple[str, ...]
    presets: tuple[str, ...]
    speeds: tuple[float, ...] = (1.0,)
    densities: tuple[float | None, ...] = (None,)
    conditions: tuple[str, ...] = (NOMINAL,)
    episodes: int = 50
    named_axes: bool = False
    clutters: tuple[float | None, ...] = (None,)
    notes: tuple[str, ...] = ()

    def cells(
        self,
        presets: tuple[str, ...] | None = None,
        speeds: tuple[float, ...] | None = None,
        densities: tuple[float | None, ...] | None = None,
        conditions: tuple[str, ...] | None = None,
        clutters: tuple[float | None, ...] | None = None,
    ) -> list[Cell]:
        """The grid's cells, each axis either given or the suite's default, in order
        preset, condition, density, clutter (3D presets only), speed (the fastest-varying
        last)."""
        named = self.named_axes or speeds is not None or densities is not None
        named = named or clutters is not None
        cells = []
        for preset in presets or self.presets:
            shares = (clutters or self.clutters) if preset in PRESET_NAMES_3D else (None,)
            for condition, density, clutter, speed in itertools.product(
                conditions or self.conditions, densities or self.densities, shares,
                speeds or self.speeds,
            ):  # fmt: skip
                cells.append(Cell(preset, float(speed), density, condition, named, clutter=clutter))
        return cells


SUITES: dict[str, Suite] = {
    "standard": Suite(
        "standard",
        "MPC, APF and PPO on the paper forest and 50 default forests at 1 m/s (the default)",
        planners=("mpc", "apf", "ppo"),
        presets=("paper", "default"),
    ),
    "table1": Suite(
        "table1",
        "the paper forest alone, at 1 m/s: Table I of Bui et al. 2024",
        planners=("mpc", "apf", "ppo"),
        presets=("paper",),
        episodes=1,
    ),
    "speed": Suite(
        "speed",
        "every pilot (and the privileged oracle) at 1, 2, 3, 4 m/s x 0.05, 0.1, 0.2, 0.3 "
        "trees/m^2, 20 seeds a cell",
        planners=("mpc", "apf", "ppo", "oracle"),
        presets=("default",),
        speeds=(1.0, 2.0, 3.0, 4.0),
        densities=(0.05, 0.1, 0.2, 0.3),
        episodes=20,
        named_axes=True,
    ),
    "robust": Suite(
        "robust",
        "MPC, APF and PPO on 20 default forests under nominal and each perturbation alone, "
        "graded: wind 1-4 m/s, lidar faults light/moderate/heavy, latency 25/50/100 ms, "
        "measured latency, mismatch +-10/20/30%",
        planners=("mpc", "apf", "ppo"),
        presets=("default",),
        conditions=GRADED_CONDITIONS,
        episodes=20,
    ),
    "forest3d": Suite(
        "forest3d",
        "UAVForest3D-v0: MPC (3D and column mode), APF, PPO (its 3D model) and the "
        "privileged oracle at 1 and 2 m/s x 0.06, 0.11 trunks/m^2 x 0.3, 0.9 share of 3D "
        "obstacles, 10 seeds a cell",
        planners=("mpc", "mpc_columns", "apf", "ppo", "oracle"),
        presets=("forest3d",),
        speeds=(1.0, 2.0),
        densities=(0.06, 0.11),
        clutters=(0.3, 0.9),
        episodes=10,
        named_axes=True,
        notes=(
            "PPO flies its model trained on UAVForest3D-v0 (planners/ppo/models/"
            "ppo_uavforest3d.zip, the 3D encoding of planners/ppo/features3d.py).",
        ),
    ),
}
DEFAULT_SUITE = "standard"


def suite_names() -> tuple[str, ...]:
    """Names accepted by ``--suite``."""
    return tuple(SUITES)


def get_suite(name: str) -> Suite:
    """The suite called ``name``.

    Raises:
        ValueError: unknown name (the message lists the valid ones).
    """
    if name not in SUITES:
        raise ValueError(f"unknown suite {name!r}: expected one of {', '.join(SUITES)}.")
    return SUITES[name]
