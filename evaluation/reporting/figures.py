"""PNG figures of an evaluation, after Figs. 3-6 of Bui et al. 2024 (matplotlib, Agg).

Per cell (a preset at a commanded speed, density and condition; for the ``standard``
suite the cell is named after its preset), from the saved trajectories of its first seed
(``trajectories/*.npz``):

- ``<cell>_trajectories.png`` (Fig. 5): each planner's top view coloured by speed,
  with its speed profile below;
- ``<cell>_3d.png`` (Fig. 4): the forest in 3D (trunks as cylinders) and every path;
- ``<cell>_belief_<planner>.png`` (Figs. 3 and 6): snapshots of what the policy believed
  along the flight (its ``diagnostics``: the MPC's occupied voxels, JPS path, reference
  points and horizon; any other policy's arrays are drawn generically), over the true
  trunks for context; ``<cell>_belief3d_<planner>.png``: one snapshot in 3D.

Per seeded cell, from episodes.csv: ``<cell>_outcomes.png``: outcome rates and the
spread of time, length and energy over successful episodes.

Grid suites (``speed``) add the figures of :mod:`evaluation.reporting.grid_figures` and draw the
per-cell figures for their densest cells only. The 3D world's cells (``forest3d`` suite)
get the figures of :mod:`evaluation.reporting.forest3d_figures` instead: success against
cell, and the 3D scene of the hardest tier's showcase forest with every pilot's path.

The ground truth drawn here (trunks) is read by the evaluation, never by a policy.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.colors import Normalize
from matplotlib.patches import Circle

from evaluation.reporting import forest3d_figures, grid_figures, robustness
from evaluation.reporting.plotting import display_name, new_figure, planner_colour, save
from evaluation.store import Row, Trajectory
from uav_nav_gym.config import EnvConfig
from uav_nav_gym.config import preset as preset_config
from uav_nav_gym.render import draw_forest
from uav_nav_gym.world import Forest

logger = logging.getLogger(__name__)

SPEED_CMAP = "viridis"
_OUTCOME_COLOURS = {
    "success": "#4caf50",
    "collision": "#e53935",
    "out_of_bounds": "#8e24aa",
    "timeout": "#fb8c00",
    "error": "#616161",
}
BELIEF_PANELS = 6
_VECTOR_COLOURS = ("tab:green", "tab:red", "tab:purple", "tab:brown", "tab:olive")
# How the known diagnostics keys are drawn: (label, draw kind, style).
_BELIEF_STYLES: dict[str, tuple[str, str, dict[str, Any]]] = {
    "occupied": ("occupied voxels", "points", {"marker": "s", "s": 7, "color": "tab:red"}),
    "jps_path": (
        "JPS path",
        "line",
        {"color": "tab:purple", "linestyle": "--", "marker": "o", "markersize": 3},
    ),
    "reference": ("reference points", "points", {"marker": "x", "s": 18, "color": "black"}),
    "horizon": (
        "planned horizon",
        "line",
        {"color": "tab:cyan", "linewidth": 2.2, "marker": ".", "markersize": 4},
    ),
}


def _forest(trajectory: Trajectory) -> Forest:
    return Forest(trees=trajectory.trees, start=trajectory.start, goal=trajectory.goal)


def _title(trajectory: Trajectory) -> str:
    m = trajectory.metrics
    return (
        f"{display_name(trajectory.planner)}: {trajectory.outcome.replace('_', ' ')} after "
        f"{m.get('motion_time', math.nan):.1f} s, path {m.get('path_length', math.nan):.1f} m, "
        f"energy {m.get('energy', math.nan):.0f}"
    )


# --------------------------------------------------------------------- Fig. 5: top + speed
def trajectories_figure(trajectories: Sequence[Trajectory], config: EnvConfig, path: Path) -> Path:
    """Top views coloured by speed (shared colour scale) with speed profiles below."""
    low, high = config.flight_volume
    aspect = (high[1] - low[1]) / (high[0] - low[0])
    width = 12.0
    top_height = max(2.5, width * 0.92 * aspect)
    n = len(trajectories)
    figure = new_figure(width, n * (top_height + 1.9) + 0.4)
    grid = figure.add_gridspec(2 * n, 2, height_ratios=[top_height, 1.6] * n, width_ratios=[60, 1])
    vmax = max(float(t.speeds.max()) for t in trajectories) or 1.0
    norm = Normalize(0.0, vmax)
    t_max = max(float(t.times[-1]) for t in trajectories) or 1.0
    for i, trajectory in enumerate(trajectories):
        ax = figure.add_subplot(grid[2 * i, 0])
        draw_forest(ax, _forest(trajectory), config)
        xy = trajectory.positions[:, :2]
        speeds = trajectory.speeds
        segments = np.stack([xy[:-1], xy[1:]], axis=1)
        lines = LineCollection(segments, cmap=SPEED_CMAP, norm=norm, linewidth=2.6, zorder=4)
        lines.set_array(0.5 * (speeds[:-1] + speeds[1:]))
        ax.add_collection(lines)
        end_marker = "o" if trajectory.outcome == "success" else "X"
        ax.plot(*xy[-1], marker=end_marker, color="black", markersize=7, zorder=5)
        ax.set_title(_title(trajectory), loc="left", fontsize=10)
        ax.legend(loc="upper right", fontsize=8)
        speed_ax = figure.add_subplot(grid[2 * i + 1, 0])
        speed_ax.plot(trajectory.times, speeds, color=planner_colour(trajectory.planner, []))
        speed_ax.axhline(float(np.mean(speeds)), color="0.4", linestyle=":", linewidth=1)
        speed_ax.set_xlim(0, t_max)
        speed_ax.set_ylim(0, vmax * 1.1)
        speed_ax.set_ylabel("speed [m/s]")
        speed_ax.set_xlabel("time [s]")
        speed_ax.grid(alpha=0.3)
    figure.colorbar(
        ScalarMappable(norm=norm, cmap=SPEED_CMAP),
        cax=figure.add_subplot(grid[:, 1]),
        label="speed [m/s]",
    )
    figure.suptitle(f"Trajectories and speed profiles, cell '{trajectories[0].cell}'")
    return save(figure, path)


# ------------------------------------------------------------------------- Fig. 4: 3D view
def _draw_trunks_3d(ax: Any, trees: np.ndarray, ceiling: float, alpha: float = 0.55) -> None:
    theta = np.linspace(0.0, 2.0 * math.pi, 18)
    for x, y, radius, height in trees:
        top = min(float(height), ceiling)
        xs = x + radius * np.cos(theta)
        ys = y + radius * np.sin(theta)
        colour = "#2e5e2e" if height >= ceiling else "#8fbc8f"
        ax.plot_surface(
            np.vstack([xs, xs]),
            np.vstack([ys, ys]),
            np.vstack([np.zeros_like(xs), np.full_like(xs, top)]),
            color=colour,
            alpha=alpha,
            linewidth=0,
            shade=True,
            zorder=1,
        )


def scene_3d_figure(trajectories: Sequence[Trajectory], config: EnvConfig, path: Path) -> Path:
    """The forest as cylinders (cut at the ceiling) and every planner's path in 3D."""
    low, high = config.flight_volume
    figure = new_figure(12.0, 5.6, layout=None)
    # mplot3d leaves a wide empty margin around a long, flat box, and its `zoom` clips
    # what leaves the axes rectangle; an axes larger than the figure crops the margin
    # instead. computed_zorder=False: the depth sort would hide paths behind trunks they
    # pass in front of; paths drawn last are always legible.
    ax = figure.add_axes((-0.1, -0.28, 1.2, 1.5), projection="3d", computed_zorder=False)
    _draw_trunks_3d(ax, trajectories[0].trees, config.ceiling)
    order = [t.planner for t in trajectories]
    for trajectory in trajectories:
        p = trajectory.positions
        ax.plot(
            p[:, 0],
            p[:, 1],
            p[:, 2],
            color=planner_colour(trajectory.planner, order),
            linewidth=2.2,
            label=f"{display_name(trajectory.planner)} ({trajectory.outcome.replace('_', ' ')})",
            zorder=5,
        )
    start, goal = trajectories[0].start, trajectories[0].goal
    ax.scatter(
        *start, color="tab:blue", marker="s", s=50, label="start", zorder=6, depthshade=False
    )
    ax.scatter(*goal, color="tab:red", marker="*", s=160, label="goal", zorder=6, depthshade=False)
    ax.set_xlim(low[0], high[0])
    ax.set_ylim(low[1], high[1])
    ax.set_zlim(0.0, config.ceiling)
    ax.set_box_aspect((high[0] - low[0], high[1] - low[1], config.ceiling))  # true proportions
    ax.view_init(elev=32, azim=-62)
    ax.set_xlabel("x [m]", labelpad=12)
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    figure.legend(*ax.get_legend_handles_labels(), loc="upper left", fontsize=8)
    figure.suptitle(
        f"Forest and paths, cell '{trajectories[0].cell}' "
        "(trunks cut at the ceiling; dark: taller than it)",
        fontsize=10,
    )
    return save(figure, path)


# ------------------------------------------------------------------- Figs. 3 and 6: belief
def _belief_arrays(diagnostics: Mapping[str, Any]) -> tuple[dict[str, np.ndarray], dict]:
    """(the (K, 3) point sets and (3,) vectors worth drawing, the scalars for the title)."""
    arrays: dict[str, np.ndarray] = {}
    scalars: dict[str, Any] = {}
    for name, value in diagnostics.items():
        if isinstance(value, np.ndarray) and value.ndim >= 1:
            if value.dtype.kind in "biuf" and value.shape[-1] == 3 and value.ndim <= 2:
                arrays[name] = value.astype(np.float64).reshape(-1, 3) if value.ndim == 2 else value
        elif isinstance(value, (int, float, str, np.generic)):
            scalars[name] = value
    return arrays, scalars


def has_belief(trajectory: Trajectory) -> bool:
    """Whether any snapshot holds something drawable (a point set or a vector)."""
    return any(_belief_arrays(d)[0] for _, d in trajectory.snapshots)


def has_point_sets(trajectory: Trajectory) -> bool:
    """Whether any snapshot holds a (K, 3) point set (worth a 3D view)."""
    return any(
        value.ndim == 2 and len(value)
        for _, d in trajectory.snapshots
        for name, value in _belief_arrays(d)[0].items()
        if name != "position"
    )


def _snapshot_caption(step: int, tau: float, scalars: Mapping[str, Any]) -> str:
    parts = [f"t = {step * tau:.1f} s"]
    solve = scalars.get("solve_time_s")
    if isinstance(solve, (int, float, np.generic)) and math.isfinite(float(solve)):
        parts.append(f"solve {1e3 * float(solve):.1f} ms")
    if scalars.get("status"):
        parts.append(str(scalars["status"]))
    if scalars.get("fallback"):
        parts.append(f"fallback: {scalars['fallback']}")
    return ", ".join(parts)


def _draw_belief_top(
    ax: Axes, trajectory: Trajectory, step: int, diagnostics: Mapping[str, Any], radius: float
) -> np.ndarray:
    """One snapshot from above; returns the vehicle position it is centred on."""
    arrays, _ = _belief_arrays(diagnostics)
    true_position = trajectory.positions[min(step, len(trajectory.positions) - 1)]
    position = arrays.get("position")
    centre = (
        np.asarray(position, dtype=np.float64).reshape(-1)[:3]
        if position is not None and np.size(position) == 3
        else true_position
    )
    trunks = [Circle((t[0], t[1]), t[2]) for t in trajectory.trees]
    if trunks:
        ax.add_collection(
            PatchCollection(trunks, facecolor="0.88", edgecolor="0.6", label="true trunks")
        )
    p = trajectory.positions
    ax.plot(p[:, 0], p[:, 1], color="0.75", linewidth=1, zorder=1)
    ax.plot(p[: step + 1, 0], p[: step + 1, 1], color="0.35", linewidth=1.3, zorder=2)
    vectors = 0
    for name, value in arrays.items():
        if name == "position":
            continue
        label, kind, style = _BELIEF_STYLES.get(name, (name, "points", {"s": 10}))
        if value.ndim == 1:
            # A (3,) vector, e.g. a desired velocity: an arrow from the vehicle, drawn as
            # the distance it would cover in 1 s.
            colour = _VECTOR_COLOURS[vectors % len(_VECTOR_COLOURS)]
            vectors += 1
            ax.annotate(
                "",
                xy=(centre[0] + value[0], centre[1] + value[1]),
                xytext=(centre[0], centre[1]),
                arrowprops={"arrowstyle": "->", "linewidth": 1.8, "color": colour},
                zorder=6,
            )
            ax.plot([], [], color=colour, label=f"{name} (x 1 s)")
            continue
        if not len(value):
            continue
        if kind == "line":
            ax.plot(value[:, 0], value[:, 1], label=label, zorder=4, **style)
        else:
            ax.scatter(value[:, 0], value[:, 1], label=label, zorder=3, alpha=0.8, **style)
    ax.add_patch(Circle(centre[:2], radius, color="tab:blue", alpha=0.8, zorder=5))
    ax.set_aspect("equal")
    return centre


def belief_figure(trajectory: Trajectory, config: EnvConfig, path: Path) -> Path:
    """Up to BELIEF_PANELS snapshots along the flight, each a top view around the vehicle."""
    drawable = [(s, d) for s, d in trajectory.snapshots if _belief_arrays(d)[0]]
    picks = sorted(set(np.linspace(0, len(drawable) - 1, BELIEF_PANELS).round().astype(int)))
    columns = min(3, len(picks))
    rows = math.ceil(len(picks) / columns)
    figure = new_figure(4.6 * columns, 4.3 * rows + 0.6)
    half = config.lidar.max_range + 1.0
    for panel, index in enumerate(picks):
        step, diagnostics = drawable[index]
        ax = figure.add_subplot(rows, columns, panel + 1)
        centre = _draw_belief_top(ax, trajectory, step, diagnostics, config.vehicle.radius)
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_title(
            _snapshot_caption(step, trajectory.control_period, _belief_arrays(diagnostics)[1]),
            fontsize=9,
        )
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        if panel == 0:
            ax.legend(loc="lower left", fontsize=7, framealpha=0.85)
    figure.suptitle(
        f"{display_name(trajectory.planner)}'s belief along its flight, cell '{trajectory.cell}' "
        "(grey discs: the true trunks, for reference; blue: the vehicle)",
        fontsize=10,
    )
    return save(figure, path)


def belief_3d_figure(trajectory: Trajectory, config: EnvConfig, path: Path) -> Path:
    """The snapshot with the most drawn points, in 3D (the paper's Fig. 3)."""
    drawable = [(s, d) for s, d in trajectory.snapshots if _belief_arrays(d)[0]]

    def size(item: tuple[int, Mapping[str, Any]]) -> int:
        return sum(len(v) for v in _belief_arrays(item[1])[0].values() if v.ndim == 2)

    step, diagnostics = max(drawable, key=size)
    arrays, scalars = _belief_arrays(diagnostics)
    position = arrays.get("position")
    centre = (
        np.asarray(position, dtype=np.float64).reshape(-1)[:3]
        if position is not None and np.size(position) == 3
        else trajectory.positions[min(step, len(trajectory.positions) - 1)]
    )
    half = config.lidar.max_range + 1.0
    near = np.all(np.abs(trajectory.trees[:, :2] - centre[:2]) < half, axis=1)
    figure = new_figure(9.0, 7.0)
    ax = figure.add_subplot(projection="3d", computed_zorder=False)
    _draw_trunks_3d(ax, trajectory.trees[near], config.ceiling, alpha=0.18)
    for name, value in arrays.items():
        if name == "position" or value.ndim != 2:
            continue
        # mplot3d does not clip to the axis limits: drop what lies outside the window.
        value = value[np.all(np.abs(value[:, :2] - centre[:2]) <= half, axis=1)]
        if not len(value):
            continue
        label, kind, style = _BELIEF_STYLES.get(name, (name, "points", {"s": 10}))
        if kind == "line":
            ax.plot(value[:, 0], value[:, 1], value[:, 2], label=label, **style)
        else:
            ax.scatter(value[:, 0], value[:, 1], value[:, 2], label=label, alpha=0.7, **style)
    ax.scatter(*centre, color="tab:blue", s=80, label="vehicle")
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(0.0, config.ceiling)
    ax.set_box_aspect((2 * half, 2 * half, config.ceiling))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(
        f"{display_name(trajectory.planner)}'s belief, cell '{trajectory.cell}': "
        f"{_snapshot_caption(step, trajectory.control_period, scalars)} "
        "(faint: true trunks)",
        fontsize=10,
    )
    return save(figure, path)


# ---------------------------------------------------------------- seeded presets: outcomes
def outcomes_figure(rows: Sequence[Row], planners: Sequence[str], preset: str, path: Path) -> Path:
    """Outcome rates per planner and box plots of time, length, energy over successes."""
    figure = new_figure(15.0, 4.2)
    axes = figure.subplots(1, 4, width_ratios=[1.3, 1, 1, 1])
    names = list(planners)
    mine = {p: [r for r in rows if r["planner"] == p] for p in names}
    labels = [display_name(name) for name in names]
    left = np.zeros(len(names))
    for outcome, colour in _OUTCOME_COLOURS.items():
        share = np.array(
            [
                100.0
                * sum(bool(r["error"]) if outcome == "error" else bool(r[outcome]) for r in mine[p])
                / max(1, len(mine[p]))
                for p in names
            ]
        )
        axes[0].barh(labels, share, left=left, color=colour, label=outcome.replace("_", " "))
        left += share
    axes[0].set_xlim(0, 100)
    axes[0].set_xlabel("% of episodes")
    axes[0].invert_yaxis()
    axes[0].legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=3)
    axes[0].set_title(f"outcomes over {max(len(v) for v in mine.values())} seeds", fontsize=10)
    for ax, (metric, label) in zip(
        axes[1:],
        (
            ("motion_time", "motion time [s]"),
            ("path_length", "path length [m]"),
            ("energy", "energy"),
        ),
        strict=True,
    ):
        data = [
            [float(r[metric]) for r in mine[p] if r["success"] and not r["error"]] for p in names
        ]
        positions = [i for i, d in enumerate(data) if d]
        if positions:
            ax.boxplot([data[i] for i in positions], positions=positions, widths=0.5)
        rng = np.random.default_rng(0)  # jitter only; fixed so reruns draw the same picture
        for i, values in enumerate(data):
            ax.scatter(
                i + rng.uniform(-0.12, 0.12, len(values)),
                values,
                s=12,
                alpha=0.7,
                color=planner_colour(names[i], names),
                zorder=3,
            )
        ax.set_xticks(range(len(names)), labels, rotation=15 if len(names) > 3 else 0)
        ax.set_xlim(-0.6, len(names) - 0.4)
        ax.set_title(f"{label}, successful episodes", fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    figure.suptitle(f"Cell '{preset}': every planner on the same seeds")
    return save(figure, path)


# ------------------------------------------------------------------------------ all of them
def draw_all(
    out_dir: Path,
    trajectories: Mapping[str, Sequence[Trajectory]],
    rows: Sequence[Row],
    planners: Sequence[str],
    summary: Mapping[str, Any],
) -> tuple[list[Path], list[str]]:
    """Every figure that the data allows; returns (written files, problems).

    ``trajectories`` are keyed by cell name. On a grid suite (cells sweeping speed or
    density) the per-cell figures are drawn for the densest cells only (one per speed),
    beside the grid figures of :mod:`evaluation.reporting.grid_figures`. A figure that fails is
    reported and skipped, so one bad diagnostics array cannot cost the others (the CSV
    and summary are already written by then).
    """
    matplotlib.use("Agg", force=False)
    folder = out_dir / "figures"
    written: list[Path] = []
    problems: list[str] = []

    def attempt(name: str, draw: Any, *args: Any) -> None:
        try:
            written.append(draw(*args, folder / name))
        except Exception as error:
            logger.exception("figure %s failed", name)
            problems.append(f"{name}: {type(error).__name__}: {error}")

    axes = summary["cell_axes"]
    conditions = grid_figures.grid_groups(summary)
    cells3d = forest3d_figures.world3d_cells(summary)
    if cells3d:
        attempt("forest3d_success.png", forest3d_figures.success_by_cell_figure, summary,
                planners)  # fmt: skip
        # The scene of the hardest tier (densest, most 3D obstacles), one per speed.
        hardest = max((float(axes[c]["density"]), float(axes[c]["clutter"])) for c in cells3d)
        for cell in cells3d:
            flown = [t for t in trajectories.get(cell, []) if len(t.positions) > 1]
            tier = (float(axes[cell]["density"]), float(axes[cell]["clutter"]))
            if flown and tier == hardest:
                attempt(f"{cell}_scene3d.png", forest3d_figures.scene3d_figure, flown)
    shown = [name for name in axes if name not in cells3d]
    for group in conditions:
        suffix = "" if group == ("default", "nominal") else f"_{group[0]}_{group[1]}"
        attempt(f"grid_success{suffix}.png", grid_figures.success_figure, summary, planners,
                group)  # fmt: skip
        attempt(f"grid_time_energy{suffix}.png", grid_figures.time_energy_figure, summary,
                planners, group)  # fmt: skip
        attempt(f"grid_spl{suffix}.png", grid_figures.spl_figure, summary, planners, group)
    if conditions:
        densest = max(float(axes[name]["density"]) for name in shown)
        shown = [name for name in shown if float(axes[name]["density"]) == densest]
    if summary.get("conditions"):
        # Conditions against nominal (the robust suite): robust.png is their figure; the
        # per-cell figures are drawn for the nominal cells only.
        shown = [name for name in shown if axes[name]["condition"] == "nominal"]
    for cell in shown:
        config = preset_config(axes[cell]["preset"])
        flown = [t for t in trajectories.get(cell, []) if len(t.positions) > 1]
        if flown:
            attempt(f"{cell}_trajectories.png", trajectories_figure, flown, config)
            if not conditions:
                attempt(f"{cell}_3d.png", scene_3d_figure, flown, config)
        for trajectory in flown if not conditions else ():
            if has_belief(trajectory):
                attempt(f"{cell}_belief_{trajectory.planner}.png", belief_figure, trajectory,
                        config)  # fmt: skip
            if has_point_sets(trajectory):
                attempt(f"{cell}_belief3d_{trajectory.planner}.png", belief_3d_figure,
                        trajectory, config)  # fmt: skip
        cell_rows = [r for r in rows if r["cell"] == cell and r["planner"] in planners]
        if not conditions and len({r["seed"] for r in cell_rows}) > 1:
            attempt(f"{cell}_outcomes.png", outcomes_figure, cell_rows, planners, cell)
    if summary.get("conditions"):
        attempt("robust.png", robustness.figure, summary["conditions"], planners)
    return written, problems
