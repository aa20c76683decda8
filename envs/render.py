"""A NumPy-only rasteriser for the `rgb_array` frames of the environments.

The world is drawn as filled capsules (a segment thickened by a radius; a circle is a capsule of zero
length) into an (H, W, 3) uint8 image. World coordinates are metres with y pointing up; `Canvas` maps
them to pixels with a fixed scale around a chosen centre.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import gymnasium as gym
import numpy as np

Color = tuple[int, int, int]

WHITE: Color = (255, 255, 255)
BLACK: Color = (0, 0, 0)
GREY: Color = (150, 150, 150)
RED: Color = (204, 77, 77)
GREEN: Color = (80, 160, 80)
BROWN: Color = (204, 153, 102)


def warn_no_render_mode(env: gym.Env) -> None:
    """Gymnasium's warning for `render()` on an env made without a render mode (which then returns None)."""
    env_id = env.spec.id if env.spec is not None else type(env).__name__
    gym.logger.warn("You are calling render method without specifying any render mode. You can specify the render_mode "
                    f'at initialization, e.g. gym.make("{env_id}", render_mode="rgb_array")')


class Canvas:
    """An RGB image with a world-to-pixel transform.

    Args:
        width, height: image size in pixels.
        center: world point (x, y) drawn at the image centre.
        scale: pixels per world unit.
        background: fill colour.
    """

    def __init__(
        self,
        width: int,
        height: int,
        center: tuple[float, float],
        scale: float,
        background: Color = WHITE,
    ) -> None:
        self.width, self.height, self.scale = int(width), int(height), float(scale)
        self.image = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self.image[...] = background
        # World coordinates of the pixel centres: column j -> x, row i -> y (row 0 at the top).
        self._x = center[0] + (np.arange(self.width) + 0.5 - self.width / 2) / self.scale
        self._y = center[1] - (np.arange(self.height) + 0.5 - self.height / 2) / self.scale

    def capsule(self, p0: Sequence[float], p1: Sequence[float], radius: float, color: Color) -> None:
        """Fill every pixel within `radius` of the segment p0-p1."""
        (x0, y0), (x1, y1) = (float(p0[0]), float(p0[1])), (float(p1[0]), float(p1[1]))
        # Only the pixels inside the bounding box can be covered.
        cols = np.nonzero((self._x >= min(x0, x1) - radius) & (self._x <= max(x0, x1) + radius))[0]
        rows = np.nonzero((self._y >= min(y0, y1) - radius) & (self._y <= max(y0, y1) + radius))[0]
        if cols.size == 0 or rows.size == 0:
            return
        px = self._x[cols][None, :] - x0
        py = self._y[rows][:, None] - y0
        dx, dy = x1 - x0, y1 - y0
        length2 = dx * dx + dy * dy
        t = np.clip((px * dx + py * dy) / length2, 0.0, 1.0) if length2 > 0.0 else 0.0
        inside = (px - t * dx) ** 2 + (py - t * dy) ** 2 <= radius * radius
        block = self.image[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
        block[inside] = color

    def circle(self, center: Sequence[float], radius: float, color: Color) -> None:
        """Fill a disc."""
        self.capsule(center, center, radius, color)

    def polyline(self, points: np.ndarray, radius: float, color: Color) -> None:
        """Draw consecutive points (N, 2) joined by capsules of `radius`."""
        for p0, p1 in itertools.pairwise(points):
            self.capsule(p0, p1, radius, color)

    def fill_below(self, y: float, color: Color) -> None:
        """Fill everything below the world height `y` (the ground)."""
        self.image[self._y < y] = color
