"""Figures of the 3D world's cells (the ``forest3d`` suite), drawn from the results folder.

- ``<cell>_scene3d.png``: one forest in 3D (``mpl_toolkits.mplot3d``): its trunks,
  branches, limbs and logs as capsules (drawn as their cylinders), canopy and bushes as
  spheres, the terrain as a surface, and every pilot's true flown path on it (from the
  cell's showcase seed, :data:`evaluation.store.WORLD3D_ARRAYS`), drawn over the shapes;
  below it the paths' altitude against x over the terrain's profile under them (in a
  dense forest the 3D view hides much of a path). The ground truth is the measurement
  side's, the pilots never saw it.
- ``forest3d_success.png``: success rate against cell (density x share of 3D obstacles),
  one panel per commanded speed, a line per pilot with its Wilson 95% interval as a bar
  at each cell (the summary's intervals, scipy.stats; filled bands of four pilots
  overlapped into an unreadable blur).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evaluation.reporting.plotting import new_figure, planner_colour, save
from evaluation.store import Trajectory

__all__ = ["scene3d_figure", "success_by_cell_figure", "world3d_cells"]

# Mesh resolution of the drawn shapes: enough to read them, few enough polygons to draw
# a forest of hundreds of shapes in seconds.
_AROUND = 10
_ALONG = 2


def world3d_cells(summary: Mapping[str, Any]) -> list[str]:
    """The cells of the 3D world (those with a share of 3D obstacles), in summary order."""
    return [n for n, a in summary["cell_axes"].items() if a.get("clutter") is not None]


def _capsule_mesh(row: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X, Y, Z) of the cylinder of a capsule row ``[x0, y0, z0, x1, y1, z1, radius]``."""
    p0, p1, radius = row[:3], row[3:6], row[6]
    axis = p1 - p0
    length = float(np.linalg.norm(axis))
    u = axis / length if length > 0 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    v = np.cross(u, helper)
    v /= np.linalg.norm(v)
    w = np.cross(u, v)
    angle = np.linspace(0, 2 * np.pi, _AROUND)
    t = np.linspace(0, 1, _ALONG)
    ring = radius * (np.cos(angle)[:, None] * v + np.sin(angle)[:, None] * w)  # (A, 3)
    points = p0 + t[None, :, None] * axis + ring[:, None, :]  # (A, T, 3)
    return points[..., 0], points[..., 1], points[..., 2]


def _sphere_mesh(row: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X, Y, Z) of a sphere row ``[x, y, z, radius]``."""
    azimuth, polar = np.meshgrid(np.linspace(0, 2 * np.pi, _AROUND), np.linspace(0, np.pi, 7))
    x = row[0] + row[3] * np.sin(polar) * np.cos(azimuth)
    y = row[1] + row[3] * np.sin(polar) * np.sin(azimuth)
    return x, y, row[2] + row[3] * np.cos(polar)


def scene3d_figure(trajectories: Sequence[Trajectory], path: Path) -> Path:
    """One forest of the 3D world and every pilot's flown path through it (see the module
    docstring); the trajectories must share a forest (one cell's showcase seed)."""
    world = trajectories[0].world3d
    if world is None:
        raise ValueError(
            "scene3d_figure needs trajectories of the 3D world (their world3d arrays); "
            f"{trajectories[0].cell!r} is a 2D cell."
        )
    figure = new_figure(13, 9.0, layout=None)
    # computed_zorder off: the paths are drawn over the shapes instead of being sorted in
    # among hundreds of translucent surfaces (mplot3d has no true depth buffer).
    ax = figure.add_axes((0.0, 0.3, 1.0, 0.64), projection="3d", computed_zorder=False)
    heights = np.asarray(world["heights"])
    ceiling = 5.0
    if heights.size:
        origin, cell = np.asarray(world["terrain_origin"]), float(world["terrain_cell"])
        xs = origin[0] + cell * np.arange(heights.shape[0])
        ys = origin[1] + cell * np.arange(heights.shape[1])
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        ax.plot_surface(gx, gy, heights, color="#b8a98a", alpha=0.45, linewidth=0,
                        rstride=2, cstride=2)  # fmt: skip
    capsules = np.asarray(world["capsules"]).reshape(-1, 7)
    for row in capsules:
        # Grey-brown wood (thick trunks and logs darker than branches and limbs), so the
        # pilots' coloured paths stand out.
        kind_color = "#6e6259" if row[6] >= 0.09 else "#9a8f86"
        ax.plot_surface(*_capsule_mesh(row), color=kind_color, alpha=0.4, linewidth=0,
                        shade=True, zorder=1)  # fmt: skip
    for row in np.asarray(world["spheres"]).reshape(-1, 4):
        ax.plot_surface(*_sphere_mesh(row), color="#3f8f3f", alpha=0.1, linewidth=0, zorder=1)
    order = [t.planner for t in trajectories]
    colors = {name: planner_colour(name, order) for name in order}
    for trajectory in trajectories:
        p = trajectory.positions
        label = f"{trajectory.planner}: {trajectory.outcome}"
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=colors[trajectory.planner], linewidth=2.6,
                label=label, zorder=10)  # fmt: skip
        ax.scatter(*p[-1], color=colors[trajectory.planner], s=25, zorder=11, depthshade=False)
    start, goal = trajectories[0].start, trajectories[0].goal
    ax.scatter(*start, color="black", marker="o", s=60, label="start", zorder=12,
               depthshade=False)  # fmt: skip
    goal_marker = ax.scatter(*goal, color="red", marker="*", s=220, label="goal", zorder=12,
                             depthshade=False)  # fmt: skip
    # The goal lies at the box's far end, where the zoomed box meets the axes' edge.
    goal_marker.set_clip_on(False)
    xs_all = np.concatenate([t.positions[:, 0] for t in trajectories] + [[start[0], goal[0]]])
    ax.set_xlim(float(xs_all.min()) - 1, float(xs_all.max()) + 1)
    ax.set_ylim(-6, 6)
    ax.set_zlim(0, ceiling)
    # Metres on every axis: the forest is long and low, so its box is stretched to match.
    ax.set_box_aspect((float(np.ptp(ax.get_xlim())), 12.0, ceiling), zoom=1.25)
    ax.view_init(elev=32, azim=-62)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="upper left", bbox_to_anchor=(0.02, 0.92), fontsize=9, framealpha=0.9)
    counts = f"{len(capsules)} capsules, {len(np.asarray(world['spheres']).reshape(-1, 4))} spheres"
    figure.suptitle(
        f"Cell '{trajectories[0].cell}', seed {trajectories[0].seed}: every pilot on the same "
        f"3D forest\n({counts}: trunks, branches, limbs and logs grey-brown, canopy and "
        "bushes green, terrain tan; the privileged oracle knew them, the others saw lidar)",
        fontsize=10,
        y=0.99,
    )
    _profile(figure.add_axes((0.07, 0.06, 0.88, 0.22)), trajectories, world, colors)
    return save(figure, path)


def _profile(ax: Any, trajectories: Sequence[Trajectory], world: Mapping[str, np.ndarray],
             colors: Mapping[str, str]) -> None:  # fmt: skip
    """Each path's altitude [m] against x [m], over the terrain's height under it."""
    heights = np.asarray(world["heights"])
    for trajectory in trajectories:
        p = trajectory.positions
        ax.plot(p[:, 0], p[:, 2], color=colors[trajectory.planner], linewidth=1.8,
                label=trajectory.planner)  # fmt: skip
        if heights.size:
            origin, cell = np.asarray(world["terrain_origin"]), float(world["terrain_cell"])
            i = np.clip(((p[:, 0] - origin[0]) / cell).round().astype(int), 0, len(heights) - 1)
            j = np.clip(((p[:, 1] - origin[1]) / cell).round().astype(int), 0,
                        heights.shape[1] - 1)  # fmt: skip
            ax.plot(p[:, 0], heights[i, j], color=colors[trajectory.planner], linewidth=0.8,
                    linestyle=":", alpha=0.8)  # fmt: skip
    start, goal = trajectories[0].start, trajectories[0].goal
    ax.scatter([start[0]], [start[2]], color="black", s=40, zorder=5)
    ax.scatter([goal[0]], [goal[2]], color="red", marker="*", s=160, zorder=5)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_ylim(0, 5)
    ax.grid(alpha=0.3)
    ax.set_title("altitude along the course (dotted: the terrain under each path)", fontsize=9)


def success_by_cell_figure(summary: Mapping[str, Any], planners: Sequence[str], path: Path) -> Path:
    """Success rate per 3D cell (density x share of 3D obstacles on the x axis), a panel
    per commanded speed, a line per pilot with its Wilson 95% interval bars."""
    cells = world3d_cells(summary)
    if not cells:
        raise ValueError("success_by_cell_figure: the summary has no cell of the 3D world.")
    axes_of = summary["cell_axes"]
    speeds = sorted({float(axes_of[c]["target_speed"]) for c in cells})
    tiers = sorted({(float(axes_of[c]["density"]), float(axes_of[c]["clutter"])) for c in cells})
    figure = new_figure(max(7.0, 4.8 * len(speeds) + 1), 4.6)
    panels = figure.subplots(1, len(speeds), sharey=True, squeeze=False)
    colors = {name: planner_colour(name, planners) for name in planners}
    privileged = set(summary.get("privileged", ()))
    x = np.arange(len(tiers))
    for ax, speed in zip(panels[0], speeds, strict=True):
        by_tier = {
            (float(axes_of[c]["density"]), float(axes_of[c]["clutter"])): c
            for c in cells
            if float(axes_of[c]["target_speed"]) == speed
        }
        for offset, planner in enumerate(planners):
            rate, low, high = [], [], []
            for tier in tiers:
                entry = summary["cells"].get(by_tier.get(tier, ""), {}).get(planner, {})
                interval = entry.get("success_rate_interval") or [None, None]
                value = entry.get("success_rate")
                rate.append(np.nan if value is None else 100 * value)
                low.append(np.nan if interval[0] is None else 100 * interval[0])
                high.append(np.nan if interval[1] is None else 100 * interval[1])
            # Pilots side by side within a tier, so overlapping bands stay readable.
            shift = x + 0.08 * (offset - (len(planners) - 1) / 2)
            label = f"{planner} (privileged)" if planner in privileged else planner
            style = "--" if planner in privileged else "-"
            ax.plot(shift, rate, style, marker="o", color=colors[planner], label=label)
            ax.errorbar(shift, rate, yerr=[np.subtract(rate, low), np.subtract(high, rate)],
                        fmt="none", ecolor=colors[planner], alpha=0.6, capsize=3)  # fmt: skip
        ax.set_xticks(x, [f"{d:g} /m²\nshare {c:g}" for d, c in tiers], fontsize=9)
        ax.set_title(f"commanded {speed:g} m/s", fontsize=10)
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
        ax.set_xlabel("trunk density, share of 3D obstacles")
    panels[0][0].set_ylabel("success % (Wilson 95%)")
    panels[0][-1].legend(fontsize=8, loc="lower left")
    n = {summary["cells"][c][p]["episodes"] for c in cells for p in summary["cells"][c]}
    figure.suptitle(
        f"UAVForest3D-v0: success against cell, every pilot on the same forests\n"
        f"({'/'.join(str(v) for v in sorted(n))} a cell; bars: Wilson 95% intervals)",
        fontsize=10,
    )
    return save(figure, path)
