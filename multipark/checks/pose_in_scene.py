"""Whether a pose is one a planner can start from or park at: finite, with its footprint inside the scene."""

from __future__ import annotations

import numpy as np

from multipark.vehicle import Vehicle


def pose_problem(pose, bounds, vehicle: Vehicle, name: str) -> str | None:
    """Why the pose ``name`` (``"start"``, ``"target"``) is unusable, or ``None``.

    Args:
        pose: ``[x, y, yaw]`` (world frame).
        bounds: the scene's ``[xmin, ymin, xmax, ymax]``.
        vehicle: whose footprint must lie inside the bounds.
    """
    p = np.asarray(pose, dtype=float)
    if p.shape != (3,) or not np.isfinite(p).all():
        return f"{name} pose is not a finite [x, y, yaw]"
    xmin, ymin, xmax, ymax = np.asarray(bounds, dtype=float)
    corners = vehicle.footprint(p)
    if (corners[:, 0] < xmin).any() or (corners[:, 0] > xmax).any() or \
            (corners[:, 1] < ymin).any() or (corners[:, 1] > ymax).any():
        return f"{name} footprint leaves the scene bounds"
    return None
