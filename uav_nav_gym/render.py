"""Frames of an episode: ``render_mode="rgb_array"`` (numpy) and figures (matplotlib).

:class:`FrameRenderer` draws with numpy into the frame, about 1-3 ms a frame
(``benchmarks/bench_render.py``; the matplotlib frame it replaced took 190-285 ms). The
forest, flight volume, start and goal are drawn once per forest and copied; each frame
adds the trajectory so far, the vehicle with its heading and lidar range circle, and the
lidar returns. Under the top view, the **lidar range image** of the current scan: one
cell per beam, azimuth across (ahead in the middle, the vehicle's left on the left,
behind at both edges, grey ticks at ahead and +-90 deg), elevation rings up the strip
(highest on top); colour = nearness (yellow near, dark violet at ``max_range``), light
grey = no return.

Top view: world x to the right, y up, 1 m grid lines (darker every 5 m), trunks taller
than the ceiling dark green (they cannot be flown over), lower ones light green.

The 3D world (a :class:`~uav_nav_gym.world3d.Forest3D`) is drawn from above in the same
frame: the terrain in shades of sand (darker is higher; white at its lowest point), then
fallen logs (brown), bushes (light green), trunks (dark green), branches and hanging
limbs (olive) and the canopy (green, half transparent) as their footprints seen from
above; the lidar range image under it is the same.

:func:`draw_forest` (matplotlib, imported lazily) stays for figures.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from uav_nav_gym.config import EnvConfig
from uav_nav_gym.dynamics import rotation_from_quaternion
from uav_nav_gym.wrappers import range_image

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from uav_nav_gym.world import Forest
    from uav_nav_gym.world3d import Forest3D

__all__ = ["FrameRenderer", "draw_forest", "nearness_colours", "top_down_frame"]

WHITE = np.array([255, 255, 255], dtype=np.uint8)
GRID = np.array([236, 236, 236], dtype=np.uint8)
GRID_MAJOR = np.array([205, 205, 205], dtype=np.uint8)
VOLUME = np.array([128, 128, 128], dtype=np.uint8)
TALL_TREE = np.array([0x2E, 0x5E, 0x2E], dtype=np.uint8)
LOW_TREE = np.array([0x8F, 0xBC, 0x8F], dtype=np.uint8)
TREE_EDGE = np.array([0x1B, 0x3B, 0x1B], dtype=np.uint8)
START = np.array([31, 119, 180], dtype=np.uint8)  # matplotlib's tab:blue
GOAL = np.array([214, 39, 40], dtype=np.uint8)  # tab:red, drawn at alpha 0.5
TRAJECTORY = START
RETURNS = np.array([255, 127, 14], dtype=np.uint8)  # tab:orange
RANGE_CIRCLE = np.array([250, 210, 170], dtype=np.uint8)
NO_RETURN = np.array([225, 225, 225], dtype=np.uint8)
LOG = np.array([0x8B, 0x5A, 0x2B], dtype=np.uint8)
BUSH = LOW_TREE
BRANCH = np.array([0x6B, 0x8E, 0x23], dtype=np.uint8)
CANOPY = np.array([0x3C, 0x9A, 0x3C], dtype=np.uint8)
SAND_HIGH = np.array([0xC8, 0xB0, 0x82], dtype=np.float64)  # the terrain's highest point
# Viridis at 0, 1/4, 1/2, 3/4, 1: far (dark violet) -> near (yellow).
_VIRIDIS = np.array(
    [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], dtype=np.float64
)
PAD = 12  # px around the top view
STRIP_GAP = 10  # px between the top view and the range image
RING_PX = 6  # px per elevation ring in the range image


def _colour_table(levels: int = 256) -> np.ndarray:
    t = np.linspace(0.0, 1.0, levels) * (len(_VIRIDIS) - 1)
    low = np.minimum(t.astype(np.int64), len(_VIRIDIS) - 2)
    frac = (t - low)[:, None]
    return np.rint(_VIRIDIS[low] * (1 - frac) + _VIRIDIS[low + 1] * frac).astype(np.uint8)


_COLOURS = _colour_table()


def nearness_colours(nearness: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 colours of nearness values in [0, 1] (0 = at max range, 1 = touching):
    viridis, 256 levels."""
    index = np.rint(np.clip(nearness, 0.0, 1.0) * (len(_COLOURS) - 1)).astype(np.intp)
    return _COLOURS[index]


class FrameRenderer:
    """Draws ``(H, W, 3)`` uint8 frames of one env configuration.

    Args:
        config: the env's configuration (flight volume, ceiling, goal radius, lidar).
        width_px: frame width; the top view keeps the flight volume's aspect ratio.
        lidar_view: draw the lidar range image under the top view.
    """

    def __init__(self, config: EnvConfig, width_px: int = 960, lidar_view: bool = True) -> None:
        if width_px < 200:
            raise ValueError(f"width_px={width_px} is too small: use at least 200 pixels.")
        self.config = config
        low, high = config.flight_volume
        self._x0, self._y1 = float(low[0]), float(high[1])
        self.scale = (width_px - 2 * PAD) / (high[0] - low[0])  # px per m
        self.top_height = round((high[1] - low[1]) * self.scale) + 2 * PAD
        lidar = config.lidar
        self.lidar_view = lidar_view
        self._cell = max(1, (width_px - 2 * PAD) // lidar.azimuth_bins)
        self.strip_height = lidar.channels * RING_PX if lidar_view else 0
        gap = STRIP_GAP + PAD if lidar_view else 0
        self.shape = (self.top_height + gap + self.strip_height, width_px, 3)
        self._background: np.ndarray | None = None
        self._forest: Forest | None = None  # held, so "is" cannot mistake a new forest

    # ------------------------------------------------------------------ geometry
    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) world x, y [m] -> (N, 2) float (row, column) pixel coordinates."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        rows = PAD + (self._y1 - xy[:, 1]) * self.scale
        cols = PAD + (xy[:, 0] - self._x0) * self.scale
        return np.stack([rows, cols], axis=1)

    # ------------------------------------------------------------------ drawing
    def frame(
        self,
        forest: Forest | Forest3D,
        trajectory: np.ndarray,
        obs: dict[str, np.ndarray] | None,
    ) -> np.ndarray:
        """A new (H, W, 3) uint8 frame.

        Args:
            forest: the episode's forest, 2D or 3D (ground truth: the renderer is
                measurement side).
            trajectory: (T, 3) positions flown so far, world frame [m] (may be empty).
            obs: the latest observation (lidar returns, attitude, position), or None.
        """
        if self._background is None or self._forest is not forest:
            self._background = self._draw_background(forest)
            self._forest = forest
        image = self._background.copy()
        trajectory = np.asarray(trajectory, dtype=np.float64).reshape(-1, 3)
        if len(trajectory) > 1:
            _polyline(image, self.to_pixels(trajectory[:, :2]), TRAJECTORY, width=2)
        if obs is not None:
            self._draw_vehicle(image, obs)
            if self.lidar_view:
                self._draw_range_image(image, obs)
        elif len(trajectory):
            _disc(image, self.to_pixels(trajectory[-1, :2])[0], 4.0, TRAJECTORY)
        return image

    def _draw_background(self, forest: Forest | Forest3D) -> np.ndarray:
        image = np.empty(self.shape, dtype=np.uint8)
        image[:] = WHITE
        low, high = self.config.flight_volume
        top = image[: self.top_height]
        three_d = hasattr(forest, "scene")
        if three_d:
            self._draw_terrain(image, forest)
        for metres in range(math.ceil(low[0]), math.floor(high[0]) + 1):
            col = round(self.to_pixels(np.array([metres, 0.0]))[0, 1])
            top[PAD : self.top_height - PAD, col] = GRID_MAJOR if metres % 5 == 0 else GRID
        for metres in range(math.ceil(low[1]), math.floor(high[1]) + 1):
            row = round(self.to_pixels(np.array([0.0, metres]))[0, 0])
            top[row, PAD : image.shape[1] - PAD] = GRID_MAJOR if metres % 5 == 0 else GRID
        corners = np.array(
            [[low[0], low[1]], [high[0], low[1]], [high[0], high[1]], [low[0], high[1]]]
        )
        closed = self.to_pixels(np.vstack([corners, corners[:1]]))
        _polyline(image, closed, VOLUME, width=1, dash=(8, 5))
        if three_d:
            self._draw_shapes3d(image, forest)
        for x, y, radius, height in (
            np.empty((0, 4)) if three_d else np.asarray(forest.trees, dtype=np.float64)
        ).reshape(-1, 4):
            centre = self.to_pixels(np.array([x, y]))[0]
            fill = TALL_TREE if height >= self.config.ceiling else LOW_TREE
            _disc(image, centre, radius * self.scale, TREE_EDGE)
            _disc(image, centre, radius * self.scale - 1.0, fill)
        goal = self.to_pixels(np.asarray(forest.goal)[:2])[0]
        _disc(image, goal, self.config.goal_radius * self.scale, GOAL, alpha=0.5)
        start = self.to_pixels(np.asarray(forest.start)[:2])[0]
        r, c = np.rint(start).astype(int)
        image[max(r - 4, 0) : r + 5, max(c - 4, 0) : c + 5] = START
        if self.lidar_view:
            self._draw_strip_frame(image)
        return image

    def _draw_terrain(self, image: np.ndarray, forest: Forest3D) -> None:
        """The heightfield under the top view: each pixel the height of the vertex nearest
        its centre, white at the lowest point to sand at the highest."""
        scene = forest.scene
        if not scene.heights.size:
            return
        rows = np.arange(PAD, self.top_height - PAD)
        cols = np.arange(PAD, self.shape[1] - PAD)
        x = self._x0 + (cols + 0.5 - PAD) / self.scale
        y = self._y1 - (rows + 0.5 - PAD) / self.scale
        i = np.clip(
            np.rint((x - scene.origin[0]) / scene.cell).astype(int), 0, scene.heights.shape[0] - 1
        )
        j = np.clip(
            np.rint((y - scene.origin[1]) / scene.cell).astype(int), 0, scene.heights.shape[1] - 1
        )
        heights = scene.heights[i[None, :], j[:, None]]
        spread = float(np.ptp(scene.heights))
        level = (heights - scene.heights.min()) / spread if spread > 0 else np.zeros_like(heights)
        shade = WHITE.astype(np.float64) * (1 - level[..., None]) + SAND_HIGH * level[..., None]
        image[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1] = np.rint(shade).astype(np.uint8)

    def _draw_shapes3d(self, image: np.ndarray, forest: Forest3D) -> None:
        """Every shape's footprint from above, the low ones first."""
        for kind, colour in (("logs", LOG), ("bushes", BUSH), ("trunks", TALL_TREE)):
            self._footprints(image, getattr(forest, kind), colour)
        for kind in ("branches", "limbs"):
            self._footprints(image, getattr(forest, kind), BRANCH)
        self._footprints(image, forest.canopy, CANOPY, alpha=0.5)

    def _footprints(
        self, image: np.ndarray, shapes: np.ndarray, colour: np.ndarray, alpha: float = 1.0
    ) -> None:
        """Capsule rows (N, 7) as discs along their axis' ground track, at most half a
        radius apart; sphere rows (N, 4) as discs."""
        for row in np.asarray(shapes, dtype=np.float64):
            if row.shape[0] == 4:
                _disc(image, self.to_pixels(row[:2])[0], row[3] * self.scale, colour, alpha)
                continue
            a, b, radius = row[:2], row[3:5], row[6]
            steps = max(1, math.ceil(np.linalg.norm(b - a) / max(radius / 2, 1e-3)))
            for f in np.linspace(0.0, 1.0, steps + 1):
                _disc(image, self.to_pixels(a + f * (b - a))[0], radius * self.scale, colour)

    def _strip_origin(self) -> tuple[int, int]:
        width = self._cell * self.config.lidar.azimuth_bins
        return self.top_height + STRIP_GAP, (self.shape[1] - width) // 2

    def _draw_strip_frame(self, image: np.ndarray) -> None:
        row0, col0 = self._strip_origin()
        bins = self.config.lidar.azimuth_bins
        for fraction in (0.25, 0.5, 0.75):  # +90 deg (left), ahead, -90 deg (right)
            col = col0 + round(fraction * bins * self._cell)
            image[row0 - 6 : row0 - 1, col] = VOLUME
            image[row0 + self.strip_height + 1 : row0 + self.strip_height + 6, col] = VOLUME

    def _draw_vehicle(self, image: np.ndarray, obs: dict[str, np.ndarray]) -> None:
        position = np.asarray(obs["position"], dtype=np.float64)
        centre = self.to_pixels(position[:2])[0]
        _circle(image, centre, self.config.lidar.max_range * self.scale, RANGE_CIRCLE)
        rotation = rotation_from_quaternion(obs["attitude"])
        hits = obs["hits"] > 0.5
        if np.any(hits):
            world = obs["points"][hits].astype(np.float64) @ rotation.T + position
            _dots(image, self.to_pixels(world[:, :2]), RETURNS)
        nose = position[:2] + 0.6 * rotation[:2, 0] / max(np.linalg.norm(rotation[:2, 0]), 1e-9)
        _polyline(image, self.to_pixels(np.vstack([position[:2], nose])), TRAJECTORY, width=2)
        _disc(image, centre, 4.0, TRAJECTORY)

    def _draw_range_image(self, image: np.ndarray, obs: dict[str, np.ndarray]) -> None:
        lidar = self.config.lidar
        ranges = range_image(obs["points"], obs["hits"], lidar)  # (channels, bins)
        hits = (obs["hits"] > 0.5).reshape(lidar.channels, lidar.azimuth_bins)
        colours = nearness_colours(1.0 - ranges / lidar.max_range)
        colours[~hits] = NO_RETURN
        # Column j shows azimuth bin (bins // 2 - j) mod bins: left of the vehicle on the
        # left, ahead in the middle; the highest ring on top.
        order = (lidar.azimuth_bins // 2 - np.arange(lidar.azimuth_bins)) % lidar.azimuth_bins
        cells = colours[::-1][:, order]
        row0, col0 = self._strip_origin()
        channels, bins = cells.shape[:2]
        region = image[row0 : row0 + channels * RING_PX, col0 : col0 + bins * self._cell]
        # Splitting the axes is a view, so each cell is broadcast into its block in place.
        region.reshape(channels, RING_PX, bins, self._cell, 3)[:] = cells[:, None, :, None]


def top_down_frame(
    forest: Forest | Forest3D,
    trajectory: np.ndarray,
    obs: dict[str, np.ndarray] | None,
    config: EnvConfig,
    width_px: int = 960,
) -> np.ndarray:
    """One (H, W, 3) uint8 frame (a fresh :class:`FrameRenderer`; reuse one for videos)."""
    return FrameRenderer(config, width_px).frame(forest, trajectory, obs)


# ---------------------------------------------------------------------- primitives
def _disc(
    image: np.ndarray, centre: np.ndarray, radius: float, colour: np.ndarray, alpha: float = 1.0
) -> None:
    """Fill the pixels whose centres lie within ``radius`` px of ``centre`` (row, col)."""
    radius = max(radius, 0.5)
    r0, c0 = centre
    rows = np.arange(
        max(math.floor(r0 - radius), 0), min(math.ceil(r0 + radius) + 1, image.shape[0])
    )
    cols = np.arange(
        max(math.floor(c0 - radius), 0), min(math.ceil(c0 + radius) + 1, image.shape[1])
    )
    if not len(rows) or not len(cols):
        return
    inside = (rows[:, None] - r0) ** 2 + (cols[None, :] - c0) ** 2 <= radius * radius
    patch = image[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    if alpha >= 1.0:
        patch[inside] = colour
    else:
        blended = (1 - alpha) * patch[inside] + alpha * colour.astype(np.float64)
        patch[inside] = np.rint(blended).astype(np.uint8)


def _circle(image: np.ndarray, centre: np.ndarray, radius: float, colour: np.ndarray) -> None:
    """A one-pixel ring of ``radius`` px around ``centre`` (row, col)."""
    angles = np.linspace(0.0, 2 * np.pi, max(int(2 * np.pi * radius), 8), endpoint=False)
    ring = centre + radius * np.stack([np.sin(angles), np.cos(angles)], axis=1)
    _set(image, np.rint(ring).astype(np.int64), colour)


def _dots(image: np.ndarray, pixels: np.ndarray, colour: np.ndarray) -> None:
    """2 x 2 px dots at (N, 2) float (row, col) positions."""
    base = np.floor(pixels).astype(np.int64)
    for dr in (0, 1):
        for dc in (0, 1):
            _set(image, base + np.array([dr, dc]), colour)


def _polyline(
    image: np.ndarray,
    pixels: np.ndarray,
    colour: np.ndarray,
    width: int = 1,
    dash: tuple[int, int] | None = None,
) -> None:
    """Segments through (N, 2) float (row, col) points, ``width`` px wide, optionally dashed
    (``dash`` = (on, off) px along the line)."""
    if len(pixels) < 2:
        return
    steps = pixels[1:] - pixels[:-1]
    counts = np.maximum(np.ceil(np.abs(steps).max(axis=1) * 2).astype(np.int64), 1)
    segment = np.repeat(np.arange(len(steps)), counts)
    starts = np.cumsum(counts) - counts
    t = (np.arange(counts.sum()) - np.repeat(starts, counts)) / np.repeat(counts, counts)
    samples = pixels[segment] + steps[segment] * t[:, None]
    if dash is not None:
        along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(samples, axis=0), axis=1))])
        samples = samples[(along % (dash[0] + dash[1])) < dash[0]]
    base = np.rint(samples).astype(np.int64)
    offsets = range(-(width // 2), width - width // 2)
    for dr in offsets:
        for dc in offsets:
            _set(image, base + np.array([dr, dc]), colour)


def _set(image: np.ndarray, pixels: np.ndarray, colour: np.ndarray) -> None:
    """Colour the (N, 2) int (row, col) pixels that lie inside the image."""
    rows, cols = pixels[:, 0], pixels[:, 1]
    keep = (rows >= 0) & (rows < image.shape[0]) & (cols >= 0) & (cols < image.shape[1])
    image[rows[keep], cols[keep]] = colour


def draw_forest(ax: Axes, forest: Forest, config: EnvConfig) -> None:
    """Trunks (shaded by height), start, goal and flight volume on a top-down axis."""
    # Imported here, for figures only: the env imports this module to render frames with
    # numpy, and its workers and renders should not pay matplotlib's start-up.
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle, Rectangle

    low, high = config.flight_volume
    ax.add_patch(
        Rectangle(
            (low[0], low[1]),
            high[0] - low[0],
            high[1] - low[1],
            fill=False,
            linestyle="--",
            edgecolor="0.5",
        )
    )
    if len(forest.trees):
        circles = [Circle((t[0], t[1]), t[2]) for t in forest.trees]
        tall = forest.trees[:, 3] >= config.ceiling
        colours = np.where(tall, "#2e5e2e", "#8fbc8f")
        ax.add_collection(PatchCollection(circles, facecolor=colours, edgecolor="#1b3b1b"))
    ax.plot(*forest.start[:2], marker="s", color="tab:blue", markersize=8, label="start")
    ax.add_patch(
        Circle(forest.goal[:2], config.goal_radius, color="tab:red", alpha=0.5, label="goal")
    )
    ax.set_xlim(low[0], high[0])
    ax.set_ylim(low[1], high[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
