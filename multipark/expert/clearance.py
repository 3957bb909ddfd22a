"""What the expert needs of a collision checker (``GridCollisionChecker`` provides both)."""

from __future__ import annotations

from typing import Protocol

import numpy as np


class ClearanceQuery(Protocol):
    """Footprint clearance of poses."""

    def clearance(self, poses: np.ndarray) -> np.ndarray:
        """``(N, 3)`` rear-axle poses → ``(N,)`` footprint-to-obstacle distance [m], negative on overlap."""
        ...


class ClearanceChecker(ClearanceQuery, Protocol):
    """Footprint clearance and collision flags of poses."""

    def collides(self, poses: np.ndarray) -> np.ndarray:
        """``(N, 3)`` rear-axle poses → ``(N,)`` bool."""
        ...
