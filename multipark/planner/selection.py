"""Candidate selection by safety and quality (the paper's onboard step "select the optimal path").

The network proposes several candidate paths (multimodal chains, best model score first). The
planner then picks one, seeing only what the network saw: the OCC raster of its input, in the
ego frame of the planning start, and the target pose. No scene polygon is used here, so the
same selection runs on perceived occupancy.

Each candidate gets:
- ``clearance`` [m]: the smallest estimated distance from the footprint to an occupied OCC
  cell along the path (negative on overlap), from the raster's ESDF sampled at a disc cover of
  the footprint (:func:`multipark.collision.grid.footprint_cover`), so a 0.2 m raster resolves
  contacts to about one cell; poses off the raster see the border value;
- ``endpoint`` ``(|Δx|, |Δy|, |Δψ|)``: the final pose in the target pose's frame.

Ranking, lexicographic (smaller first):
1. unsafe (``clearance < min_clearance``);
2. not at the target (``|Δx| > reach_long`` or ``|Δy| > reach_lat`` or ``|Δψ| > reach_yaw``);
3. the endpoint error ``|Δx| + |Δy| + L·|Δψ|`` (``L``, the wheelbase, turns heading into metres)
   for candidates that miss the target — the closer miss first — and 0 for those that reach it;
4. the model's score (higher first), so among equally good paths the network's choice stands.

The default reach tolerances correspond to a cover rate above 0.9 in a standard slot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multipark.bev.config import BEVConfig
from multipark.bev.grid import Grid
from multipark.bev.raster import bilinear_pixels, signed_distance
from multipark.collision.grid import footprint_cover
from multipark.geometry.se2 import relative
from multipark.plan import Candidate
from multipark.vehicle import Vehicle

SELECTIONS = ("safety", "score")


@dataclass(frozen=True)
class SelectionConfig:
    """Thresholds of the ranking (module docstring)."""

    min_clearance: float = 0.0  # [m] estimated clearance a safe path keeps from occupied cells
    reach_long: float = 0.4  # [m]
    reach_lat: float = 0.25  # [m]
    reach_yaw: float = 0.087  # [rad], 5 degrees


@dataclass(frozen=True)
class CandidateReport:
    """What the selection measured of one candidate."""

    clearance: float
    long_offset: float
    lat_offset: float
    yaw_offset: float
    safe: bool
    reaches: bool


class CandidateSelector:
    """Ranks candidates of one scene on its ego-frame OCC raster (module docstring)."""

    def __init__(self, occ: np.ndarray, bev: BEVConfig, vehicle: Vehicle,
                 config: SelectionConfig = SelectionConfig()):
        """
        Args:
            occ: ``(H, W)`` OCC raster of the planner's input (ego frame of the start, layout
                ``"bev"``); values > 0.5 are occupied.
            bev: the raster's extent and resolution.
            vehicle: whose footprint is checked.
        """
        self.grid = Grid.ego(bev, np.zeros(3))
        if tuple(occ.shape) != self.grid.shape:
            raise ValueError(f"OCC raster is {tuple(occ.shape)}, the BEV config gives {self.grid.shape}")
        self.esdf = signed_distance(np.asarray(occ) > 0.5, bev.resolution)
        self.samples, self.depth = footprint_cover(vehicle, 0.25 * bev.resolution)
        self.wheelbase = float(vehicle.wheelbase)
        self.config = config

    def clearance(self, poses: np.ndarray) -> float:
        """Smallest footprint clearance [m] over ``(N, 3)`` ego-frame poses."""
        p = np.asarray(poses, dtype=float).reshape(-1, 3)
        c, s = np.cos(p[:, 2:3]), np.sin(p[:, 2:3])
        x = p[:, 0:1] + c * self.samples[:, 0] - s * self.samples[:, 1]
        y = p[:, 1:2] + s * self.samples[:, 0] + c * self.samples[:, 1]
        d = bilinear_pixels(self.esdf, self.grid.local_to_pixel(np.stack([x, y], axis=-1)))
        return float((d - self.depth).min())

    def endpoint(self, final_pose: np.ndarray, target: np.ndarray) -> tuple[float, float, float, bool]:
        """``(|Δx|, |Δy|, |Δψ|, reaches)`` of an ego-frame final pose in the target pose's frame."""
        cfg = self.config
        d = relative(np.asarray(target, dtype=float), np.asarray(final_pose, dtype=float))
        lon, lat, yaw = abs(float(d[0])), abs(float(d[1])), abs(float(np.arctan2(np.sin(d[2]), np.cos(d[2]))))
        return lon, lat, yaw, lon <= cfg.reach_long and lat <= cfg.reach_lat and yaw <= cfg.reach_yaw

    def miss(self, final_pose: np.ndarray, target: np.ndarray) -> float:
        """The endpoint error ``|Δx| + |Δy| + L·|Δψ|`` [m] of a path that misses the target, 0 if it reaches it."""
        lon, lat, yaw, reaches = self.endpoint(final_pose, target)
        return self._miss(lon, lat, yaw, reaches)

    def _miss(self, lon: float, lat: float, yaw: float, reaches: bool) -> float:
        return 0.0 if reaches else lon + lat + self.wheelbase * yaw

    def report(self, cand: Candidate, target: np.ndarray) -> CandidateReport:
        """Clearance and endpoint offsets of one ego-frame candidate; ``target`` ``(3,)`` ego frame."""
        clear = self.clearance(cand.path.poses())
        lon, lat, yaw, reaches = self.endpoint(cand.path.final_pose(), target)
        return CandidateReport(clearance=clear, long_offset=lon, lat_offset=lat, yaw_offset=yaw,
                               safe=clear >= self.config.min_clearance, reaches=reaches)

    def rank(self, cands: list[Candidate], target: np.ndarray) -> tuple[list[int], list[CandidateReport]]:
        """Candidate indices best first, and each candidate's report (in input order)."""
        reports = [self.report(c, target) for c in cands]

        def key(i: int) -> tuple:
            r = reports[i]
            miss = self._miss(r.long_offset, r.lat_offset, r.yaw_offset, r.reaches)
            return (not r.safe, not r.reaches, miss, -cands[i].score)

        return sorted(range(len(cands)), key=key), reports
