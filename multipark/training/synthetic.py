"""A small synthetic dataset in the batch contract, from hand-made arcs (no data engine needed).

Each sample is one of three manoeuvres built from constant/two-piece-curvature chunks:
a reverse arc into a slot; forward then backward; forward, backward, forward. The target is
the path's end pose, its slot the parked footprint grown by 0.3 m; parked cars stand in the
neighbouring slots unless they would touch the path. Used for smoke runs, overfitting checks
and tests; the real data comes from the data engine's shards.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset

from multipark.geometry.integrate import integrate_chunk
from multipark.model.config import ModelConfig
from multipark.vehicle import DEFAULT_VEHICLE, Vehicle

SLOT_MARGIN = 0.3  # slot = parked footprint grown by this [m]


def _rect(pose: np.ndarray, x0: float, x1: float, y0: float, y1: float) -> tuple[np.ndarray, tuple]:
    """An oriented rectangle given in the body frame of ``pose``: ``(pose, (x0, x1, y0, y1))``."""
    return (np.asarray(pose, dtype=float), (x0, x1, y0, y1))


def _local(rect, pts: np.ndarray) -> np.ndarray:
    pose, _ = rect
    c, s = np.cos(pose[2]), np.sin(pose[2])
    d = pts - pose[:2]
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def _inside(rect, pts: np.ndarray) -> np.ndarray:
    x0, x1, y0, y1 = rect[1]
    q = _local(rect, pts)
    return (q[..., 0] >= x0) & (q[..., 0] <= x1) & (q[..., 1] >= y0) & (q[..., 1] <= y1)


def _outline(rect, pts: np.ndarray, width: float) -> np.ndarray:
    x0, x1, y0, y1 = rect[1]
    q = _local(rect, pts)
    inner = ((q[..., 0] >= x0 + width) & (q[..., 0] <= x1 - width)
             & (q[..., 1] >= y0 + width) & (q[..., 1] <= y1 - width))
    return _inside(rect, pts) & ~inner


def _points_in(rect, spacing: float) -> np.ndarray:
    """Points filling a rectangle (world frame), ``(N, 2)``."""
    pose, (x0, x1, y0, y1) = rect
    u, v = np.meshgrid(np.arange(x0, x1 + 1e-9, spacing), np.arange(y0, y1 + 1e-9, spacing), indexing="ij")
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.stack([pose[0] + c * u - s * v, pose[1] + s * u + c * v], axis=-1).reshape(-1, 2)


class SyntheticParkingDataset(Dataset):
    """``n`` deterministic synthetic samples for a model config's BEV and chunk sizes."""

    def __init__(self, n: int, config: ModelConfig, seed: int = 0, n_points: int = 256,
                 vehicle: Vehicle = DEFAULT_VEHICLE) -> None:
        self.n, self.cfg, self.seed, self.n_points, self.vehicle = n, config, seed, n_points, vehicle
        cfg = config
        i = np.arange(cfg.bev_height)
        j = np.arange(cfg.bev_width)
        x = cfg.bev_x_max - (i + 0.5) * cfg.bev_resolution
        y = cfg.bev_y_max - (j + 0.5) * cfg.bev_resolution
        self.centres = np.stack(np.meshgrid(x, y, indexing="ij"), axis=-1)  # (H, W, 2)

    def __len__(self) -> int:
        return self.n

    def segment_counts(self) -> list[int]:
        """Per item, the segments of its GT path (1-3; as :meth:`ShardDataset.segment_counts`)."""
        return [min(len(self._path(np.random.default_rng([self.seed, i]))), self.cfg.n_segments) for i in range(self.n)]

    def _path(self, rng: np.random.Generator) -> list[tuple[int, float, np.ndarray]]:
        """Segments ``(gear, ds, kappa)`` of a random manoeuvre."""
        cfg, km = self.cfg, self.vehicle.max_curvature * 0.95
        npc = cfg.n_pieces
        kind = rng.integers(3)
        gears = {0: [-1], 1: [1, -1], 2: [1, -1, 1]}[int(kind)]
        segs = []
        for g in gears:
            length = rng.uniform(1.5, 6.0)
            kappa = np.zeros(npc)
            split = rng.integers(0, npc // 2)
            kappa[split:] = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 1.0) * km
            segs.append((g, length / npc, kappa))
        return segs

    def __getitem__(self, idx: int) -> dict[str, torch.Tensor]:
        cfg, veh = self.cfg, self.vehicle
        rng = np.random.default_rng([self.seed, idx])
        ns, npc = cfg.n_segments, cfg.n_pieces
        segs = self._path(rng)[:ns]
        gear = np.zeros(ns, dtype=np.int64)
        ds = np.zeros(ns, dtype=np.float32)
        kappa = np.zeros((ns, npc), dtype=np.float32)
        starts = np.zeros((ns, 3), dtype=np.float32)
        wps = np.zeros((ns, npc + 1, 3), dtype=np.float32)
        pose = np.zeros(3)
        for j, (g, d, k) in enumerate(segs):
            w = integrate_chunk(pose, d, k, g)
            gear[j], ds[j], kappa[j], starts[j], wps[j] = g, d, k, pose, w
            pose = w[-1]
        target = pose.copy()
        path = np.concatenate([w for w in wps[: len(segs)]])
        ol = veh.body_outline()
        r, f, hw = ol[0, 0], ol[1, 0], ol[2, 1]
        slot = _rect(target, r - SLOT_MARGIN, f + SLOT_MARGIN, -hw - SLOT_MARGIN, hw + SLOT_MARGIN)
        pitch = 2 * (hw + SLOT_MARGIN)
        obstacles, slots = [], [slot]
        c, s = np.cos(target[2]), np.sin(target[2])
        for side in (-1.0, 1.0):
            centre = target + np.array([-s * side * pitch, c * side * pitch, 0.0])
            slots.append(_rect(centre, r - SLOT_MARGIN, f + SLOT_MARGIN, -hw - SLOT_MARGIN, hw + SLOT_MARGIN))
            car = _rect(centre, r, f, -hw, hw)
            pts = _points_in(car, 0.3)
            # drop the car if the path's footprint would touch it
            body = [_rect(p, r - 0.1, f + 0.1, -hw - 0.1, hw + 0.1) for p in path]
            if not any(_inside(b, pts).any() for b in body):
                obstacles.append(car)
        occ = np.zeros(self.centres.shape[:2], dtype=np.float32)
        psd = np.zeros_like(occ)
        for o in obstacles:
            occ[_inside(o, self.centres)] = 1.0
        for sl in slots:
            psd[_outline(sl, self.centres, 0.15 + cfg.bev_resolution / 2)] = 1.0
        tgt = _inside(slot, self.centres).astype(np.float32)
        points = np.zeros((self.n_points, 2), dtype=np.float32)
        mask = np.zeros(self.n_points, dtype=bool)
        if obstacles:
            p = np.concatenate([_points_in(o, 0.3) for o in obstacles])
            p = p[rng.permutation(len(p))[: self.n_points]]
            points[: len(p)], mask[: len(p)] = p, True
        bev = np.stack([occ, psd, tgt])
        t = torch.from_numpy
        return {"bev": t(bev), "occ_gt": t(occ.copy()), "psd_gt": t(psd.copy()),
                "target_pose": torch.tensor(target, dtype=torch.float32), "gt_gear": t(gear), "gt_ds": t(ds),
                "gt_kappa": t(kappa), "gt_start": t(starts), "gt_waypoints": t(wps), "obstacle_points": t(points),
                "obstacle_mask": t(mask)}
