"""Rows of parking slots, in the row frame.

Row frame: x runs along the aisle, the row's entrance line is ``y = 0`` and the row lies at
``y < 0`` (the aisle is at ``y > 0``). A row is a sequence of *cells* side by side along x:
slots, and the pillar gaps between groups of slots. Every cell is a parallelogram with two
edges on the lines ``y = 0`` (entrance) and ``y = -depth`` (back) and two edges along the
row's *cell axis*, the unit vector ``a = (cos θ, sin θ)``, ``0 < θ < π``, that points out of
the cell toward the aisle:

- perpendicular slots: ``θ = 90°``; cell width across the axis = slot width, cell length
  along the axis = slot length;
- angled slots: ``θ ∈ {45°, 60°, 120°, 135°}`` (the lean is mirrored when ``θ > 90°``); the
  along-aisle pitch of a cell is ``width / sin θ`` and the back corners are shifted by
  ``-length · cos θ`` in x;
- parallel slots: ``θ = 90°`` as well, but the slot's *width* across the axis is its length
  along the aisle and its *length* along the axis is its depth; the parked car's axis is x.

Corners of every cell are counter-clockwise: back-left, back-right, entrance-right,
entrance-left (left/right as seen along +x); in every row, mirrored ones included, corners
0 and 1 are on the back edge and 2 and 3 on the entrance edge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SlotRow:
    """A row of slots and pillar gaps (row frame, see the module docstring)."""

    slots: np.ndarray  # (N, 4, 2) slot corners, counter-clockwise
    gaps: np.ndarray  # (G, 4, 2) pillar-gap corners, counter-clockwise
    axis: float  # θ: yaw of the cell axis, pointing out of the cells toward the aisle [rad]
    length: float  # cell length along the axis [m]
    slot_width: float  # slot cell width across the axis [m]
    car_axis: float  # yaw of a car parked in a slot (nose direction up to a half turn) [rad]

    @property
    def depth(self) -> float:
        """Extent of the row across the aisle [m]."""
        return self.length * abs(float(np.sin(self.axis)))

    @property
    def slant(self) -> float:
        """``|cot θ|``: how much the cell ends lean against the axis (0 for rectangles)."""
        return abs(float(np.cos(self.axis) / np.sin(self.axis)))

    @property
    def is_parallel(self) -> bool:
        """Whether cars park along the aisle (their axis across the cell axis)."""
        return abs(float(np.cos(self.car_axis - self.axis))) < 0.5

    def max_car_width(self, clearance: float) -> float:
        """Widest car that fits a slot with ``clearance`` to its lines [m]."""
        room = self.length if self.is_parallel else self.slot_width
        return room - 2.0 * clearance

    def max_car_length(self, car_width: float, clearance: float) -> float:
        """Longest car of ``car_width`` that fits a slot, centred and aligned, with ``clearance`` [m].

        A centred rectangle of length ``l`` and width ``w`` fits a parallelogram cell of
        length ``d`` (along the axis) iff ``l + w·|cot θ| + 2·clearance / |sin θ| <= d``.
        """
        if self.is_parallel:
            return self.slot_width - 2.0 * clearance
        return self.length - car_width * self.slant - 2.0 * clearance / abs(float(np.sin(self.axis)))

    def entrance_centres(self) -> np.ndarray:
        """``(N, 2)`` midpoints of the slots' entrance edges."""
        return 0.5 * (self.slots[:, 2] + self.slots[:, 3])

    def slot_centres(self) -> np.ndarray:
        """``(N, 2)`` centroids of the slots (parallelograms: the corner mean)."""
        return self.slots.mean(axis=1)

    def gap_centres(self) -> np.ndarray:
        """``(G, 2)`` centroids of the pillar gaps."""
        return self.gaps.mean(axis=1).reshape(-1, 2)

    def mirrored(self, aisle_width: float) -> SlotRow:
        """The row reflected across the aisle: ``y → aisle_width − y``.

        The result faces this row from the other side of an aisle ``[0, aisle_width]``; its
        corners stay counter-clockwise with the back edge first (indices 0, 1) and the
        entrance edge last (2, 3), and its axis points down toward the aisle.
        """
        def flip(p: np.ndarray) -> np.ndarray:
            q = p.copy()
            q[..., 1] = aisle_width - q[..., 1]
            return q[:, [1, 0, 3, 2]]

        return SlotRow(slots=flip(self.slots), gaps=flip(self.gaps), axis=-self.axis, length=self.length,
                       slot_width=self.slot_width, car_axis=-self.car_axis)


def cells(widths: np.ndarray, length: float, axis: float, x0: float = 0.0) -> np.ndarray:
    """Parallelogram cells side by side along x (row frame).

    Args:
        widths: ``(K,)`` cell widths across the axis [m].
        length: cell length along the axis [m].
        axis: θ ∈ (0, π) [rad].
        x0: x of the first cell's entrance-left corner [m].

    Returns:
        ``(K, 4, 2)`` corners: back-left, back-right, entrance-right, entrance-left.
    """
    widths = np.asarray(widths, dtype=float)
    pitch = widths / np.sin(axis)
    left = x0 + np.concatenate([[0.0], np.cumsum(pitch)[:-1]])
    right = left + pitch
    back = -length * np.array([np.cos(axis), np.sin(axis)])
    zeros = np.zeros_like(left)
    entrance_left = np.stack([left, zeros], axis=-1)
    entrance_right = np.stack([right, zeros], axis=-1)
    return np.stack([entrance_left + back, entrance_right + back, entrance_right, entrance_left], axis=1)


def build_row(is_slot: np.ndarray, slot_width: float, gap_width: float, length: float, axis: float,
              car_axis: float) -> SlotRow:
    """A row from its cell pattern.

    Args:
        is_slot: ``(K,)`` True for a slot cell, False for a pillar gap.
        slot_width: slot cell width across the axis [m].
        gap_width: pillar-gap width across the axis [m].
        length: cell length along the axis [m].
        axis: θ [rad].
        car_axis: parked-car yaw in a slot [rad].
    """
    is_slot = np.asarray(is_slot, dtype=bool)
    corners = cells(np.where(is_slot, slot_width, gap_width), length, axis)
    return SlotRow(slots=corners[is_slot], gaps=corners[~is_slot].reshape(-1, 4, 2), axis=float(axis),
                   length=float(length), slot_width=float(slot_width), car_axis=float(car_axis))
