"""What a learned planner checks before it plans: the car is the trained one, and it is not parked in an obstacle.

The start test reads the OCC raster the network sees (the car's perception), not the scene's
polygons: a start whose footprint holds the centre of an occupied cell is already in contact.
"""

from __future__ import annotations

import numpy as np

from multipark.bev.config import BEVConfig
from multipark.bev.grid import Grid
from multipark.vehicle import Vehicle

VEHICLE_TOLERANCE = 1e-6  # [m] dimensions closer than this are the same car


def same_vehicle(a: Vehicle, b: Vehicle) -> bool:
    """Whether two vehicles have the same dimensions and turning radius."""
    return all(abs(float(getattr(a, k)) - float(getattr(b, k))) <= VEHICLE_TOLERANCE
               for k in Vehicle.__dataclass_fields__)


def vehicle_text(v: Vehicle) -> str:
    """A short description: ``wheelbase 2.8 m, ..., R_min 4 m``."""
    return (f"wheelbase {v.wheelbase:g} m, overhangs {v.front_overhang:g}/{v.rear_overhang:g} m, "
            f"width {v.width:g} m, R_min {v.min_turning_radius:g} m")


def vehicle_mismatch(scene_vehicle: Vehicle, trained: Vehicle) -> str | None:
    """Why a scene's vehicle is not the one a checkpoint was trained for, or ``None``."""
    if same_vehicle(scene_vehicle, trained):
        return None
    return (f"the scene's vehicle ({vehicle_text(scene_vehicle)}) is not the one the checkpoint was trained "
            f"for ({vehicle_text(trained)})")


def start_overlaps(occ: np.ndarray, bev: BEVConfig, vehicle: Vehicle) -> bool:
    """Whether the footprint at the ego origin holds the centre of an occupied cell.

    Args:
        occ: ``(H, W)`` OCC raster in the ego frame of the start (layout ``"bev"``); > 0.5 occupied.
        bev: its extent and resolution.
        vehicle: whose footprint.
    """
    grid = Grid.ego(bev, np.zeros(3))
    outline = vehicle.body_outline()
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    # cell centres of the footprint's bounding box, kept if inside the (axis-aligned, ego-frame) footprint
    i0, j0 = np.floor(grid.local_to_pixel(hi[None])[0]).astype(int)
    i1, j1 = np.ceil(grid.local_to_pixel(lo[None])[0]).astype(int)
    h, w = grid.shape
    i0, j0, i1, j1 = max(i0, 0), max(j0, 0), min(i1, h - 1), min(j1, w - 1)
    if i1 < i0 or j1 < j0:
        return False
    ij = np.stack(np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij"), axis=-1)
    xy = grid.pixel_to_local(ij)
    inside = (xy[..., 0] >= lo[0]) & (xy[..., 0] <= hi[0]) & (xy[..., 1] >= lo[1]) & (xy[..., 1] <= hi[1])
    return bool((np.asarray(occ)[i0:i1 + 1, j0:j1 + 1][inside] > 0.5).any())
