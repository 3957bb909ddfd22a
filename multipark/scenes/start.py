"""Start poses in the aisle, by rejection sampling (HOPE's ranges, :class:`~.levels.StartSampling`).

A candidate's footprint centre is drawn in the aisle band ``0 <= y <= aisle_width`` of the lot
frame, within ``±along`` of the target's entrance centre along the aisle; its heading is one
of the two aisle directions plus a deviation within ``±heading_deviation``. It is kept when its
footprint

- stays ``obstacle_margin`` inside the lot's bounds,
- keeps every target corner inside the BEV extent of the start (ego frame, shrunk by one pixel),
- does not touch the target slot, and
- stays ``obstacle_margin`` away from every obstacle.

Candidates are drawn in batches; the cheap tests run first on the whole batch in numpy and the
shapely distance only on the survivors. The first survivor in draw order is the start.
"""

from __future__ import annotations

import numpy as np
import shapely

from multipark.bev.config import BEVConfig
from multipark.scenes.levels import StartSampling
from multipark.scenes.lot import Lot
from multipark.vehicle import Vehicle


class StartSampler:
    """Draws start poses for the targets of one lot (lot frame)."""

    def __init__(self, lot: Lot, vehicle: Vehicle, bev: BEVConfig, sampling: StartSampling = StartSampling()):
        self.lot = lot
        self.vehicle = vehicle
        self.bev = bev
        self.sampling = sampling
        self._obstacles = shapely.multipolygons(shapely.polygons(lot.obstacles)) if len(lot.obstacles) else None
        self._slots = shapely.polygons(lot.slots)

    def sample(self, rng: np.random.Generator, target: int) -> np.ndarray | None:
        """A start pose ``(3,)`` for target ``target`` (index into ``lot.targets``), or None when all tries fail."""
        s, lot, v = self.sampling, self.lot, self.vehicle
        corners = lot.slots[lot.targets[target]]  # (4, 2)
        slot = self._slots[lot.targets[target]]
        along = s.along(lot.slot_type)
        lo = lot.bounds[:2] + s.obstacle_margin
        hi = lot.bounds[2:] - s.obstacle_margin
        for _ in range(s.rounds):
            n = s.batch
            cx = lot.anchors[target] + rng.uniform(-along, along, n)
            cy = rng.uniform(0.0, lot.aisle_width, n)
            yaw = np.pi * rng.integers(0, 2, n) + rng.uniform(-s.heading_deviation, s.heading_deviation, n)
            c, si = np.cos(yaw), np.sin(yaw)
            poses = np.stack([cx - v.center_offset * c, cy - v.center_offset * si, yaw], axis=-1)  # (n, 3)
            fp = v.footprint(poses)  # (n, 4, 2)
            ok = np.all((fp >= lo) & (fp <= hi), axis=(1, 2))
            rel = corners[None] - poses[:, None, :2]  # (n, 4, 2) target corners in the ego frame
            ego = np.stack([c[:, None] * rel[..., 0] + si[:, None] * rel[..., 1],
                            -si[:, None] * rel[..., 0] + c[:, None] * rel[..., 1]], axis=-1)
            ok &= np.all(self.bev.contains(ego, margin=self.bev.resolution), axis=1)
            idx = np.flatnonzero(ok)
            if len(idx) == 0:
                continue
            polys = shapely.polygons(fp[idx])
            keep = ~shapely.intersects(polys, slot)
            if self._obstacles is not None:
                keep &= shapely.distance(polys, self._obstacles) >= s.obstacle_margin
            hit = np.flatnonzero(keep)
            if len(hit):
                return poses[idx[hit[0]]]
        return None
