"""A raster's geometry: where its pixels are, and how points map to pixels.

A :class:`Grid` is an ``(H, W)`` array of square cells of side ``resolution`` laid over a
rectangle ``[x_min, x_max] × [y_min, y_max]`` of a *grid frame*; ``frame`` is that frame's
pose ``[x, y, yaw]`` in the world. Two layouts exist:

- ``"bev"`` (:meth:`Grid.ego`, the model's BEV rasters, as :class:`BEVConfig` documents):
  row ``i`` runs along x from ``x_max`` downward, column ``j`` along y from ``y_max`` downward.
  Shown with ``imshow`` (origin upper left), forward is up and left is left.
- ``"xy"`` (:meth:`Grid.world`, world-frame maps such as the collision grid): row ``i`` runs
  along y from ``y_min`` upward, column ``j`` along x from ``x_min`` upward, i.e. the layout of
  ``np.meshgrid(xs, ys)``; ``imshow(..., origin="lower")`` shows it as a map.

*Pixel coordinates* ``(i, j)`` are continuous: the centre of cell ``[i, j]`` is at the integers
``(i, j)``, its edges at ``± 0.5``. Cell ``[i, j]`` therefore holds the points whose pixel
coordinates round to ``(i, j)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from multipark.bev.config import BEVConfig
from multipark.geometry.se2 import to_frame, transform_points

Layout = Literal["bev", "xy"]


@dataclass(frozen=True)
class Grid:
    """The geometry of one raster (see the module docstring for the conventions)."""

    frame: tuple[float, float, float]  # pose of the grid frame in the world [x, y, yaw]
    x_min: float  # extent in the grid frame [m]
    x_max: float
    y_min: float
    y_max: float
    resolution: float  # cell side [m]
    layout: Layout = "bev"  # "bev": row = x descending, col = y descending; "xy": row = y, col = x

    def __post_init__(self) -> None:
        if self.resolution <= 0.0:
            raise ValueError(f"grid resolution must be positive, got {self.resolution}")
        if self.x_max <= self.x_min or self.y_max <= self.y_min:
            raise ValueError("grid extent is empty")
        if self.layout not in ("bev", "xy"):
            raise ValueError(f"unknown grid layout {self.layout!r}")

    # ------------------------------------------------------------------ construction
    @classmethod
    def ego(cls, config: BEVConfig, pose) -> Grid:
        """The BEV raster of ``config`` in the ego frame of ``pose`` (layout ``"bev"``).

        Args:
            config: extent and resolution.
            pose: ``(3,)`` world pose of the ego (rear axle) frame.
        """
        p = np.asarray(pose, dtype=float).reshape(3)
        return cls((float(p[0]), float(p[1]), float(p[2])), config.x_min, config.x_max,
                   config.y_min, config.y_max, config.resolution, "bev")

    @classmethod
    def world(cls, bounds, resolution: float) -> Grid:
        """An axis-aligned world raster over ``bounds = [xmin, ymin, xmax, ymax]`` (layout ``"xy"``).

        The extent is grown up to a whole number of cells (``x_max`` and ``y_max`` move).
        """
        xmin, ymin, xmax, ymax = (float(v) for v in np.asarray(bounds, dtype=float).reshape(4))
        w = max(1, int(np.ceil((xmax - xmin) / resolution - 1e-9)))
        h = max(1, int(np.ceil((ymax - ymin) / resolution - 1e-9)))
        return cls((0.0, 0.0, 0.0), xmin, xmin + w * resolution, ymin, ymin + h * resolution,
                   float(resolution), "xy")

    # ------------------------------------------------------------------ shape
    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)`` in cells."""
        nx = int(round((self.x_max - self.x_min) / self.resolution))
        ny = int(round((self.y_max - self.y_min) / self.resolution))
        return (nx, ny) if self.layout == "bev" else (ny, nx)

    def _affine(self) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)`` with grid-frame ``p = A @ (i, j) + b``; ``A`` is ``(2, 2)``, ``b`` ``(2,)``."""
        r, h = self.resolution, 0.5 * self.resolution
        if self.layout == "bev":
            return (np.array([[-r, 0.0], [0.0, -r]]), np.array([self.x_max - h, self.y_max - h]))
        return (np.array([[0.0, r], [r, 0.0]]), np.array([self.x_min + h, self.y_min + h]))

    # ------------------------------------------------------------------ frames
    def world_to_local(self, points) -> np.ndarray:
        """World points ``(..., 2)`` in the grid frame ``(..., 2)``."""
        return to_frame(np.asarray(self.frame), points)

    def local_to_world(self, points) -> np.ndarray:
        """Grid-frame points ``(..., 2)`` in the world ``(..., 2)``."""
        return transform_points(np.asarray(self.frame), points)

    def local_to_pixel(self, points) -> np.ndarray:
        """Grid-frame points ``(..., 2)`` to continuous pixel coordinates ``(..., 2)`` = ``(i, j)``."""
        p = np.asarray(points, dtype=float)
        r, h = self.resolution, 0.5 * self.resolution
        if self.layout == "bev":
            return np.stack([(self.x_max - h - p[..., 0]) / r, (self.y_max - h - p[..., 1]) / r], axis=-1)
        return np.stack([(p[..., 1] - self.y_min - h) / r, (p[..., 0] - self.x_min - h) / r], axis=-1)

    def pixel_to_local(self, ij) -> np.ndarray:
        """Continuous pixel coordinates ``(..., 2)`` to grid-frame points ``(..., 2)``."""
        a, b = self._affine()
        return np.asarray(ij, dtype=float) @ a.T + b

    def world_to_pixel(self, points) -> np.ndarray:
        """World points ``(..., 2)`` to continuous pixel coordinates ``(..., 2)``."""
        return self.local_to_pixel(self.world_to_local(points))

    def pixel_to_world(self, ij) -> np.ndarray:
        """Continuous pixel coordinates ``(..., 2)`` to world points ``(..., 2)``."""
        return self.local_to_world(self.pixel_to_local(ij))

    # ------------------------------------------------------------------ cells
    def local_centres(self) -> np.ndarray:
        """Grid-frame coordinates of every cell centre, ``(H, W, 2)``."""
        h, w = self.shape
        ij = np.stack(np.meshgrid(np.arange(h), np.arange(w), indexing="ij"), axis=-1)
        return self.pixel_to_local(ij)

    def world_centres(self) -> np.ndarray:
        """World coordinates of every cell centre, ``(H, W, 2)``."""
        return self.local_to_world(self.local_centres())

    def cell_of(self, points, local: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The cell holding each point.

        Args:
            points: ``(..., 2)`` world points (grid-frame points when ``local``).

        Returns:
            ``(ij, inside)``: ``(..., 2)`` int cell indices (clipped into the grid) and a
            ``(...)`` bool mask of the points that lie on the raster.
        """
        ij = self.local_to_pixel(points) if local else self.world_to_pixel(points)
        cell = np.floor(ij + 0.5).astype(np.int64)
        h, w = self.shape
        inside = (cell[..., 0] >= 0) & (cell[..., 0] < h) & (cell[..., 1] >= 0) & (cell[..., 1] < w)
        cell[..., 0] = np.clip(cell[..., 0], 0, h - 1)
        cell[..., 1] = np.clip(cell[..., 1], 0, w - 1)
        return cell, inside
