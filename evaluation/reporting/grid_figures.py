"""PNG figures of a grid suite (``speed``): how each pilot fares as the task gets harder.

From summary.json's per-cell aggregates (no trajectories needed):

- ``grid_success.png``: success rate against commanded speed, one panel per tree density,
  a line per pilot with its Wilson 95% band (after Loquercio et al. 2021, Fig. 3);
- ``grid_time_energy.png``: mean motion time against mean energy over successful
  episodes, one panel per density, a line per pilot through the commanded speeds;
- ``grid_spl.png``: SPL per cell, a heat map per pilot (density x speed).

Privileged pilots (the oracle) are drawn dashed and labelled as such.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evaluation.reporting.plotting import display_name, new_figure, planner_colour, save

Group = tuple[str, str]
"""(preset, condition): the cells of one grid."""


def _axes_values(summary: Mapping[str, Any], axis: str, group: Group) -> list[float]:
    axes = summary["cell_axes"].values()
    return sorted({float(a[axis]) for a in axes if (a["preset"], a["condition"]) == group})


def _cells_by_axes(
    summary: Mapping[str, Any], group: Group
) -> dict[tuple[float, float], Mapping[str, Any]]:
    """The group's per-planner cell summaries, keyed by (density, commanded speed)."""
    cells = {}
    for name, axes in summary["cell_axes"].items():
        if (axes["preset"], axes["condition"]) == group:
            cells[(float(axes["density"]), float(axes["target_speed"]))] = summary["cells"][name]
    return cells


def _style(planner: str, summary: Mapping[str, Any], planners: Sequence[str]) -> dict[str, Any]:
    dashed = planner in summary.get("privileged", ())
    return {
        "color": planner_colour(planner, planners),
        "linestyle": "--" if dashed else "-",
        "marker": "o",
        "markersize": 4,
    }


def _value(entry: Mapping[str, Any] | None, key: str) -> float:
    value = None if entry is None else entry.get(key)
    return np.nan if value is None else float(value)


def success_figure(
    summary: Mapping[str, Any], planners: Sequence[str], group: Group, path: Path
) -> Path:
    """Success against commanded speed per density, with 95% bands."""
    densities = _axes_values(summary, "density", group)
    speeds = _axes_values(summary, "target_speed", group)
    cells = _cells_by_axes(summary, group)
    figure = new_figure(3.6 * len(densities) + 0.8, 3.8)
    axes = np.atleast_1d(figure.subplots(1, len(densities), sharey=True))
    for ax, density in zip(axes, densities, strict=True):
        for planner in planners:
            rates, lows, highs = [], [], []
            for speed in speeds:
                entry = cells.get((density, speed), {})
                stats = entry.get(planner)
                rates.append(100 * _value(stats, "success_rate"))
                interval = (stats or {}).get("success_rate_interval") or [None, None]
                lows.append(100 * (np.nan if interval[0] is None else interval[0]))
                highs.append(100 * (np.nan if interval[1] is None else interval[1]))
            style = _style(planner, summary, planners)
            ax.plot(speeds, rates, label=display_name(planner), **style)
            ax.fill_between(speeds, lows, highs, color=style["color"], alpha=0.15, linewidth=0)
        ax.set_title(f"{density:g} trees/m²", fontsize=10)
        ax.set_xlabel("commanded speed [m/s]")
        ax.set_xticks(speeds)
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("success [%] (Wilson 95% band)")
    axes[-1].legend(fontsize=8, loc="lower left")
    figure.suptitle(
        f"Success against commanded speed, every pilot on the same seeds ({group[0]}, {group[1]})"
    )
    return save(figure, path)


def time_energy_figure(
    summary: Mapping[str, Any], planners: Sequence[str], group: Group, path: Path
) -> Path:
    """Mean motion time against mean energy (successes), a line per pilot through speeds."""
    densities = _axes_values(summary, "density", group)
    speeds = _axes_values(summary, "target_speed", group)
    cells = _cells_by_axes(summary, group)
    figure = new_figure(3.8 * len(densities) + 0.8, 3.8)
    axes = np.atleast_1d(figure.subplots(1, len(densities), sharey=True))
    for ax, density in zip(axes, densities, strict=True):
        for planner in planners:
            times, energies = [], []
            for speed in speeds:
                entry = cells.get((density, speed), {})
                times.append(_value(entry.get(planner), "motion_time"))
                energies.append(_value(entry.get(planner), "energy"))
            style = _style(planner, summary, planners)
            ax.plot(times, energies, label=display_name(planner), **style)
            for speed, t, e in zip(speeds, times, energies, strict=True):
                if np.isfinite(t) and np.isfinite(e):
                    ax.annotate(f"{speed:g}", (t, e), fontsize=7, xytext=(3, 3),
                                textcoords="offset points")  # fmt: skip
        ax.set_title(f"{density:g} trees/m²", fontsize=10)
        ax.set_xlabel("motion time [s] (successes)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("energy (successes)")
    axes[-1].legend(fontsize=8)
    figure.suptitle("Time against energy; labels: commanded speed [m/s]")
    return save(figure, path)


def spl_figure(
    summary: Mapping[str, Any], planners: Sequence[str], group: Group, path: Path
) -> Path:
    """SPL per (density, speed) cell, a heat map per pilot."""
    densities = _axes_values(summary, "density", group)
    speeds = _axes_values(summary, "target_speed", group)
    cells = _cells_by_axes(summary, group)
    figure = new_figure(3.2 * len(planners) + 1.0, 3.4)
    axes = np.atleast_1d(figure.subplots(1, len(planners), sharey=True))
    image = None
    for ax, planner in zip(axes, planners, strict=True):
        grid = np.full((len(densities), len(speeds)), np.nan)
        for i, density in enumerate(densities):
            for j, speed in enumerate(speeds):
                entry = cells.get((density, speed), {})
                grid[i, j] = _value(entry.get(planner), "spl")
        image = ax.imshow(grid, vmin=0, vmax=1, cmap="viridis", origin="lower", aspect="auto")
        for i in range(len(densities)):
            for j in range(len(speeds)):
                if np.isfinite(grid[i, j]):
                    colour = "white" if grid[i, j] < 0.5 else "black"
                    ax.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center",
                            fontsize=8, color=colour)  # fmt: skip
        ax.set_xticks(range(len(speeds)), [f"{s:g}" for s in speeds])
        ax.set_yticks(range(len(densities)), [f"{d:g}" for d in densities])
        ax.set_xlabel("commanded speed [m/s]")
        ax.set_title(display_name(planner), fontsize=10)
    axes[0].set_ylabel("trees/m²")
    if image is not None:
        figure.colorbar(image, ax=list(axes), label="SPL")
    figure.suptitle("SPL = success x d* / max(L, d*), mean over the seeds of each cell")
    return save(figure, path)


def grid_groups(summary: Mapping[str, Any]) -> list[Group]:
    """The (preset, condition) groups of the 2D world whose cells sweep speed or density
    (each gets its own figures; the 3D world's cells, which also sweep the share of 3D
    obstacles, have theirs in :mod:`evaluation.reporting.forest3d_figures`)."""
    groups = dict.fromkeys(
        (a["preset"], a["condition"])
        for a in summary["cell_axes"].values()
        if a.get("clutter") is None
    )
    return [
        g
        for g in groups
        if len(_axes_values(summary, "density", g)) * len(_axes_values(summary, "target_speed", g))
        > 1
    ]
