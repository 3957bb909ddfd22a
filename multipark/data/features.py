"""Feature builder: what the planner sees from a start pose — never the expert's solution.

Everything is in the ego frame of the planning start pose. The builder takes only the scene
geometry (what a perception stack would report) and the start pose, so no label can leak
into the inputs by construction; :mod:`multipark.data.targets` builds the labels apart.
"""

from __future__ import annotations

import numpy as np

from multipark.bev.config import BEVConfig
from multipark.bev.raster import render_bev
from multipark.geometry.se2 import relative, to_frame
from multipark.scenes.model import Scene

BEV_CHANNELS = ("occ", "psd", "target")


def obstacle_points(scene: Scene, start: np.ndarray, bev: BEVConfig, spacing: float = 0.2,
                    max_points: int = 512, rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Points on the obstacle outlines inside the BEV extent, in the ego frame (for EC-ESDF).

    Args:
        scene: the scene.
        start: ``(3,)`` ego pose (world).
        bev: the extent; points outside it are dropped.
        spacing: distance between points along each edge [m].
        max_points: ``M``; more points are subsampled (by ``rng``, or evenly without one).

    Returns:
        ``((M, 2) float32 points, (M,) bool mask)``, zero-padded.
    """
    pts = []
    for poly in scene.obstacle_polygons():
        ring = np.vstack([poly, poly[:1]])
        for a, b in zip(ring[:-1], ring[1:]):
            n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
            t = np.arange(n)[:, None] / n
            pts.append(a + t * (b - a))
    out = np.zeros((max_points, 2), dtype=np.float32)
    mask = np.zeros(max_points, dtype=bool)
    if not pts:
        return out, mask
    local = to_frame(start, np.concatenate(pts))
    local = local[bev.contains(local)]
    if len(local) > max_points:
        idx = (rng.choice(len(local), max_points, replace=False) if rng is not None
               else np.linspace(0, len(local) - 1, max_points).astype(int))
        local = local[np.sort(idx)]
    out[: len(local)] = local
    mask[: len(local)] = True
    return out, mask


def build_features(scene: Scene, start: np.ndarray | None = None, bev: BEVConfig = BEVConfig(),
                   max_points: int = 512) -> dict[str, np.ndarray]:
    """The model inputs for planning ``scene`` from ``start`` (default ``scene.start``).

    Returns:
        ``"bev"`` ``(3, H, W)`` float32 rasters [occ, psd, target]; ``"target_pose"`` ``(3,)``
        float32 target rear-axle pose in the ego frame; ``"obstacle_points"`` ``(M, 2)`` and
        ``"obstacle_mask"`` ``(M,)`` obstacle outline points for the collision loss.
    """
    start = np.asarray(scene.start if start is None else start, dtype=float)
    r = render_bev(scene, pose=start, config=bev, with_esdf=False)
    pts, mask = obstacle_points(scene, start, bev, max_points=max_points)
    return {
        "bev": np.stack([r[c] for c in BEV_CHANNELS]).astype(np.float32),
        "target_pose": relative(start, scene.target.pose).astype(np.float32),
        "obstacle_points": pts,
        "obstacle_mask": mask,
    }


def bev_config_of(model_config) -> BEVConfig:
    """The raster extent a model was built for (from its ``bev_*`` fields)."""
    m = model_config
    return BEVConfig(x_min=m.bev_x_max - m.bev_height * m.bev_resolution, x_max=m.bev_x_max,
                     y_min=m.bev_y_max - m.bev_width * m.bev_resolution, y_max=m.bev_y_max,
                     resolution=m.bev_resolution, occ_fill=getattr(m, "occ_fill", "centre"))
