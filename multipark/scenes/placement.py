"""Placing a lot in the world: a rotation by a multiple of 90° and a translation.

Quarter turns keep an axis-aligned box axis-aligned, so the lot's tight bounds stay tight in
the world frame. The rotation matrices are exact (entries 0 and ±1), so walls that end on the
bounds in the lot frame still end exactly on them in the world frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multipark.geometry.se2 import wrap_angle

_QUARTER = np.array([[[1, 0], [0, 1]], [[0, -1], [1, 0]], [[-1, 0], [0, -1]], [[0, 1], [-1, 0]]], dtype=float)


@dataclass(frozen=True)
class Placement:
    """World pose of the lot frame: ``world = R(quarter_turns · 90°) · local + offset``."""

    quarter_turns: int  # 0..3
    offset: np.ndarray  # (2,) [m]

    @property
    def rotation(self) -> np.ndarray:
        """``(2, 2)`` exact rotation matrix."""
        return _QUARTER[self.quarter_turns % 4]

    def points(self, p: np.ndarray) -> np.ndarray:
        """Lot-frame points ``(..., 2)`` in the world frame."""
        return np.asarray(p, dtype=float) @ self.rotation.T + self.offset

    def poses(self, q: np.ndarray) -> np.ndarray:
        """Lot-frame poses ``(..., 3)`` in the world frame."""
        q = np.asarray(q, dtype=float)
        xy = self.points(q[..., :2])
        yaw = wrap_angle(q[..., 2] + 0.5 * np.pi * (self.quarter_turns % 4))
        return np.concatenate([xy, yaw[..., None]], axis=-1)

    def box(self, bounds: np.ndarray) -> np.ndarray:
        """Lot-frame ``[xmin, ymin, xmax, ymax]`` as the world-frame box ``(4,)``."""
        b = np.asarray(bounds, dtype=float)
        corners = self.points(np.array([[b[0], b[1]], [b[2], b[3]]]))
        return np.concatenate([corners.min(axis=0), corners.max(axis=0)])


def draw_placement(rng: np.random.Generator, bounds: np.ndarray, spread: float = 30.0) -> Placement:
    """A random quarter turn, and a translation putting the lot's centre in ``[-spread, spread]²``.

    Args:
        bounds: ``(4,)`` the lot-frame box.
        spread: half side of the square the world-frame centre is drawn in [m].
    """
    turns = int(rng.integers(0, 4))
    b = np.asarray(bounds, dtype=float)
    centre = 0.5 * (b[:2] + b[2:])
    target = rng.uniform(-spread, spread, 2)
    return Placement(quarter_turns=turns, offset=target - _QUARTER[turns] @ centre)
