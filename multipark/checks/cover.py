"""Cover rate: how much of the vehicle's footprint lies inside the target slot (DESIGN.md §3).

The metrics' success needs a cover rate above 0.9; the expert keeps a goal variant only where
its cover rate is high enough.
"""

from __future__ import annotations

import numpy as np
import shapely

from multipark.collision.exact import as_polygon
from multipark.scenes.model import Scene


def cover_rate(scene: Scene, pose: np.ndarray) -> float:
    """area(footprint at ``pose`` ∩ target slot polygon) / area(footprint).

    Args:
        scene: gives the vehicle and the target slot polygon.
        pose: ``(3,)`` rear-axle pose.
    """
    foot = shapely.Polygon(scene.vehicle.footprint(np.asarray(pose, dtype=float)))
    slot = as_polygon(scene.target.corners)
    return float(shapely.intersection(foot, slot).area / foot.area)
