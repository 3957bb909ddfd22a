"""BEV extent and resolution."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

OCC_FILLS = ("centre", "cover")


@dataclass(frozen=True)
class BEVConfig:
    """Raster extent in the ego frame of the planning start pose.

    Raster layout: row ``i`` covers x from ``x_max`` downward (forward is up), column ``j``
    covers y from ``y_max`` downward (left is left in the picture), so the raster shape is
    ``(H, W) = ((x_max - x_min) / resolution, (y_max - y_min) / resolution)``.
    The default is 200 × 160 at 0.2 m; the paper's is ``BEVConfig.paper()`` (800 × 400 at 0.05 m).
    """

    x_min: float = -20.0  # [m], behind the ego
    x_max: float = 20.0  # [m], ahead of the ego
    y_min: float = -16.0  # [m], right of the ego
    y_max: float = 16.0  # [m], left of the ego
    resolution: float = 0.2  # [m / pixel]
    occ_fill: str = "centre"  # OCC cells: "centre" (centre inside an obstacle) or "cover" (any part touched)

    def __post_init__(self) -> None:
        if self.occ_fill not in OCC_FILLS:
            raise ValueError(f"occ_fill must be one of {OCC_FILLS}, got {self.occ_fill!r}")

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)`` in pixels."""
        return (int(round((self.x_max - self.x_min) / self.resolution)),
                int(round((self.y_max - self.y_min) / self.resolution)))

    @classmethod
    def paper(cls) -> BEVConfig:
        """The paper's 800 × 400 raster at 0.05 m (x ∈ [−20, 20], y ∈ [−10, 10])."""
        return cls(x_min=-20.0, x_max=20.0, y_min=-10.0, y_max=10.0, resolution=0.05)

    def contains(self, points, margin: float = 0.0) -> np.ndarray:
        """Whether ego-frame points ``(..., 2)`` lie inside the extent shrunk by ``margin``."""
        p = np.asarray(points, dtype=float)
        return ((p[..., 0] >= self.x_min + margin) & (p[..., 0] <= self.x_max - margin)
                & (p[..., 1] >= self.y_min + margin) & (p[..., 1] <= self.y_max - margin))
