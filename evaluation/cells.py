"""A cell of an evaluation grid: the preset, commanded speed, tree density and condition
(and, in the 3D world, the share of 3D obstacles).

Every pilot flies the same seeds in every cell (a paired comparison). A cell's name is
the preset's own name when only the preset is set (the ``standard`` suite's cells are
``paper`` and ``default``, as before suites existed), otherwise it spells out the axes,
for example ``default_d0.2_v3``, ``default_wind`` or, in the 3D world,
``forest3d_d0.11_c0.9_v1`` (``c``: :attr:`Cell.clutter`).

A cell of a 3D preset (``forest3d``, :data:`uav_nav_gym.config.PRESET_NAMES_3D`) sets its
density and clutter on ``EnvConfig.forest3d`` (:class:`~uav_nav_gym.config.Forest3DConfig`:
trunks per m^2, and the chance each slot of branches, limbs, canopy, bushes and logs is
filled); a 2D cell has no clutter.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from evaluation.conditions import get_condition
from uav_nav_gym.config import PRESET_NAMES_3D, EnvConfig, with_forest
from uav_nav_gym.config import preset as preset_config

NOMINAL = "nominal"


@dataclass(frozen=True)
class Cell:
    """One cell.

    Attributes:
        preset: the env preset (``uav_nav_gym.config.preset`` name).
        target_speed: the commanded cruise speed [m/s] (``EnvConfig.target_speed``).
        density: trees per m^2, or None for the preset's own.
        condition: an :mod:`evaluation.conditions` name.
        clutter: the share of 3D obstacles in [0, 1] (``Forest3DConfig.clutter``) of a 3D
            preset, or None for the preset's own; a 2D preset has none (ValueError).
        named_axes: whether the name spells out speed and density even at their defaults
            (set by suites that sweep them, so every cell of the grid is named alike).
    """

    preset: str
    target_speed: float = 1.0
    density: float | None = None
    condition: str = NOMINAL
    named_axes: bool = False
    clutter: float | None = None

    def __post_init__(self) -> None:
        if self.clutter is not None and not self.world3d:
            raise ValueError(
                f"clutter={self.clutter!r} is invalid for preset {self.preset!r}: only the "
                f"3D world ({', '.join(PRESET_NAMES_3D)}) has 3D obstacles; leave it None."
            )

    @property
    def world3d(self) -> bool:
        """Whether the cell flies the 3D world (``UAVForest3D-v0``)."""
        return self.preset in PRESET_NAMES_3D

    @property
    def name(self) -> str:
        """The cell's name in the results (``cell`` column, file names)."""
        parts = [self.preset]
        if self.named_axes or self.density is not None:
            parts.append(f"d{self.forest_density:g}")
        if self.world3d and (self.named_axes or self.clutter is not None):
            parts.append(f"c{self.forest_clutter:g}")
        if self.named_axes or self.target_speed != 1.0:
            parts.append(f"v{self.target_speed:g}")
        if self.condition != NOMINAL:
            parts.append(self.condition)
        return "_".join(parts)

    def nominal_config(self, base: EnvConfig | None = None) -> EnvConfig:
        """The config of the preset with this cell's speed and density (no condition).

        Args:
            base: flown in the preset's place (training validates on the env it trains
                on, ``train.ppo.train``'s ``base_config``); None: the preset's config.
        """
        config = base if base is not None else preset_config(self.preset)
        config = replace(config, target_speed=float(self.target_speed))
        if config.forest3d is not None:
            changes = {"density": self.density, "clutter": self.clutter}
            changes = {k: float(v) for k, v in changes.items() if v is not None}
            return replace(config, forest3d=replace(config.forest3d, **changes))
        if self.density is not None:
            config = with_forest(config, density=float(self.density))
        return config

    @property
    def forest_density(self) -> float:
        """The density flown [trunks per m^2]: the cell's, or its preset's own."""
        config = self.nominal_config()
        world = config.forest3d if config.forest3d is not None else config.forest
        return float(world.density)

    @property
    def forest_clutter(self) -> float | None:
        """The share of 3D obstacles flown (3D cells), None in the 2D world."""
        world = self.nominal_config().forest3d
        return None if world is None else float(world.clutter)

    def axes(self) -> dict[str, object]:
        """The cell's axes as the summary keys them: ``name``, ``preset``,
        ``condition``, ``density`` [1/m^2], ``clutter`` (None in 2D) and ``target_speed``
        [m/s]."""
        return {
            "name": self.name,
            "preset": self.preset,
            "condition": self.condition,
            "density": self.forest_density,
            "clutter": self.forest_clutter,
            "target_speed": float(self.target_speed),
        }

    def config(self, base: EnvConfig | None = None) -> EnvConfig:
        """The config flown in this cell, condition applied (``base`` as in
        :meth:`nominal_config`)."""
        return get_condition(self.condition).apply(self.nominal_config(base))

    @property
    def fixed_forest(self) -> bool:
        """Whether the preset flies one fixed forest (then one seed is enough)."""
        config = self.nominal_config()
        return config.forest3d is None and config.forest.fixed_seed is not None
