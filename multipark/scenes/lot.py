"""One procedural garage lot, in the lot frame, before it is placed in the world.

Lot frame (metres): x runs along the aisle; the aisle is the band ``0 <= y <= aisle_width``.

- The *target row* lies below the aisle (``y < 0``), its slot entrances on ``y = 0``. Targets
  are drawn among its free slots away from the lot ends, so one lot serves several scenes.
- The *opposite row* mirrors the target row across the aisle (``y > aisle_width``), with the
  same slot and pillar-gap pattern (a garage's structural grid runs across the aisle). It
  holds the obstacles *across the aisle*: parked cars and boxes in a few of its slots.
- Complex and extreme lots group slots between pillar gaps, put a square pillar in every gap
  (so a target often has a pillar beside it), and close both rows with a wall at the back,
  often with a curb between the slots and the wall. Normal lots have open space behind the
  rows instead.
- ``bounds`` is the tight box around the lot: the walls' back faces (or the open space behind
  the rows) across the aisle, and a short stretch of aisle past the outermost slot corners
  along it. The aisle is open at both ends.

Slot sizes, aisle widths and obstacle counts come from :mod:`multipark.scenes.levels`; the
layout of a row from :mod:`multipark.scenes.rows`. Slots of the target row come first in
``Lot.slots``, then those of the opposite row.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from multipark.scenes.levels import Level
from multipark.scenes.occupants import OccupantStyle, park_cars, place_boxes
from multipark.scenes.rows import build_row
from multipark.scenes.structures import band, pillars
from multipark.vehicle import Vehicle


@dataclass(frozen=True)
class LotStyle:
    """Layout choices that do not depend on the difficulty level."""

    row_length: tuple[float, float] = (30.0, 40.0)  # entrance-line length of a row [m]
    end_margin: tuple[float, float] = (1.0, 3.0)  # aisle kept past the outermost slot corner [m]
    target_end_clearance: float = 6.0  # a target's entrance centre at least this far from a row end [m]
    angled_axes_deg: tuple[float, ...] = (45.0, 60.0)  # slot-axis angles to the aisle of angled lots [deg]
    pillar_size: tuple[float, float] = (0.5, 0.8)  # square pillar side [m]
    pillar_clearance: tuple[float, float] = (0.05, 0.15)  # gap between a pillar and the slot lines [m]
    pillar_front_probability: float = 0.6  # chance a pillar stands at the slot mouths, not the back
    curb_probability: float = 0.6  # chance a row has a curb in front of its wall
    curb_gap: tuple[float, float] = (0.05, 0.2)  # slot back line to curb [m]
    curb_thickness: tuple[float, float] = (0.12, 0.25)  # [m]
    wall_gap: tuple[float, float] = (0.1, 0.5)  # slot back line (or curb) to wall [m]
    wall_thickness: tuple[float, float] = (0.2, 0.35)  # [m]
    open_back: tuple[float, float] = (0.3, 1.2)  # free space behind a row without a wall [m]
    box_share: float = 0.3  # chance an obstacle across the aisle is a box, not a car
    occupants: OccupantStyle = field(default_factory=OccupantStyle)  # parked cars and boxes


@dataclass(frozen=True)
class Lot:
    """A garage lot in the lot frame (see the module docstring)."""

    slot_type: str  # "perpendicular" | "parallel" | "angled"
    axis_deg: float  # slot-axis angle to the aisle, 90 for perpendicular and parallel [deg]
    aisle_width: float  # [m]
    slot_width: float  # across the slot (bay) or along the aisle (parallel) [m]
    slot_length: float  # along the slot axis (bay) or across the aisle (parallel) [m]
    slots: np.ndarray  # (N, 4, 2) all slot polygons, target row first; corners 0, 1 back, 2, 3 entrance
    n_target_row: int  # slots[:n_target_row] form the target row, the rest the opposite row
    occupied: np.ndarray  # (N,) bool
    obstacle_kinds: tuple[str, ...]  # (M,) "car" | "pillar" | "wall" | "curb" | "box"
    obstacles: np.ndarray  # (M, 4, 2) obstacle polygons
    bounds: np.ndarray  # (4,) [xmin, ymin, xmax, ymax]
    targets: np.ndarray  # (T,) indices into slots of the target slots (free, target row)
    target_poses: np.ndarray  # (T, 3) rear-axle poses when parked, footprint centred in the slot
    anchors: np.ndarray  # (T,) x of each target's entrance centre, where starts are drawn around [m]


def _pattern(rng: np.random.Generator, level: Level, pitch_slot: float, pitch_gap: float, length: float,
             n_targets: int, clearance: float) -> np.ndarray:
    """Slot / pillar-gap cell pattern: at least ``length`` long with ``n_targets`` eligible slots.

    Returns:
        ``(K,)`` bool, True for a slot.
    """
    cells: list[bool] = []
    lo, hi = level.pillar_group
    first = True
    while True:
        g = int(rng.integers(lo, hi + 1))
        if first and level.structures:
            g = int(rng.integers(1, g + 1))  # random phase of the pillar grid
        first = False
        cells += [True] * g
        pattern = np.array(cells)
        pitch = np.where(pattern, pitch_slot, pitch_gap)
        total = float(pitch.sum())
        entrance = np.cumsum(pitch) - 0.5 * pitch
        eligible = pattern & (entrance >= clearance) & (entrance <= total - clearance)
        if total >= length and eligible.sum() >= n_targets:
            return pattern
        if level.structures:
            cells.append(False)


def _behind(rng: np.random.Generator, level: Level, style: LotStyle, back: float, outward: float,
            x0: float, x1: float) -> tuple[list[tuple[str, np.ndarray]], float]:
    """Curb and wall behind a row whose back line is ``y = back``, ``outward`` = ±1 away from the aisle.

    Returns:
        The ``(kind, (4, 2) polygon)`` pairs and the outer y the lot's bound takes.
    """
    if not level.structures:
        return [], back + outward * rng.uniform(*style.open_back)
    out = []
    y = back
    if rng.random() < style.curb_probability:
        y0 = y + outward * rng.uniform(*style.curb_gap)
        y = y0 + outward * rng.uniform(*style.curb_thickness)
        out.append(("curb", band(x0, x1, min(y0, y), max(y0, y))))
    y0 = y + outward * rng.uniform(*style.wall_gap)
    y = y0 + outward * rng.uniform(*style.wall_thickness)
    out.append(("wall", band(x0, x1, min(y0, y), max(y0, y))))
    return out, y


def build_lot(rng: np.random.Generator, level: Level, slot_type: str, vehicle: Vehicle, n_targets: int,
              style: LotStyle = LotStyle()) -> Lot:
    """Draw one lot of ``slot_type`` at ``level`` with ``n_targets`` free target slots.

    Args:
        rng: the lot's generator; the lot depends on nothing else.
        slot_type: "perpendicular" | "parallel" | "angled".
    """
    aisle = level.aisle_width(slot_type)
    if slot_type == "parallel":
        axis_deg = 90.0
        axis, car_axis = 0.5 * np.pi, 0.0
        slot_width = rng.uniform(*level.parallel_length_range(vehicle.length))  # along the aisle
        slot_length = vehicle.width + rng.uniform(*level.parallel_depth_margin)  # across the aisle
    else:
        axis_deg = float(rng.choice(style.angled_axes_deg)) if slot_type == "angled" else 90.0
        if slot_type == "angled" and rng.random() < 0.5:
            axis_deg = 180.0 - axis_deg  # lean the other way
        axis = np.deg2rad(axis_deg)
        car_axis = axis
        slant = abs(np.cos(axis) / np.sin(axis))
        slot_width = rng.uniform(*level.slot_width_range(vehicle.width))
        slot_length = vehicle.length + vehicle.width * slant + rng.uniform(*level.bay_depth_margin)
    sin = np.sin(axis)

    pillar_side = rng.uniform(*style.pillar_size)
    gap_width = pillar_side + 2.0 * rng.uniform(*style.pillar_clearance)
    pattern = _pattern(rng, level, slot_width / sin, gap_width / sin, rng.uniform(*style.row_length), n_targets,
                       style.target_end_clearance)
    near = build_row(pattern, slot_width, gap_width, slot_length, axis, car_axis)
    far = build_row(pattern, slot_width, gap_width, slot_length, axis, car_axis).mirrored(aisle)

    # targets and the target row's parked cars
    n_near = len(near.slots)
    entrance_x = near.entrance_centres()[:, 0]
    row_end = float(near.slots[:, 2:, 0].max())
    eligible = np.flatnonzero((entrance_x >= style.target_end_clearance)
                              & (entrance_x <= row_end - style.target_end_clearance))
    targets = np.sort(rng.choice(eligible, n_targets, replace=False))
    occupied_near = rng.random(n_near) < rng.uniform(*level.occupancy)
    occupied_near[targets] = False
    kinds: list[str] = []
    polys: list[np.ndarray] = []

    def add(kind: str, p: np.ndarray) -> None:
        p = p.reshape(-1, 4, 2)
        kinds.extend([kind] * len(p))
        polys.append(p)

    add("car", park_cars(rng, near, np.flatnonzero(occupied_near), style.occupants))

    # obstacles across the aisle: cars and boxes in a few slots of the opposite row
    n_far = len(far.slots)
    n_across = min(int(rng.integers(level.min_across_aisle, level.max_across_aisle + 1)), n_far)
    chosen = rng.choice(n_far, n_across, replace=False)
    is_box = rng.random(n_across) < style.box_share
    add("car", park_cars(rng, far, chosen[~is_box], style.occupants))
    add("box", place_boxes(rng, far.slots[chosen[is_box]], style.occupants))
    occupied_far = np.zeros(n_far, dtype=bool)
    occupied_far[chosen] = True

    # structure and bounds
    clearance = 0.5 * (gap_width - pillar_side)
    for row in (near, far):
        add("pillar", pillars(rng, row, pillar_side, style.pillar_front_probability, clearance))
    corners = np.concatenate([near.slots, far.slots, near.gaps, far.gaps]).reshape(-1, 2)
    x0 = float(corners[:, 0].min()) - rng.uniform(*style.end_margin)
    x1 = float(corners[:, 0].max()) + rng.uniform(*style.end_margin)
    behind_near, y0 = _behind(rng, level, style, -near.depth, -1.0, x0, x1)
    behind_far, y1 = _behind(rng, level, style, aisle + far.depth, 1.0, x0, x1)
    for kind, p in behind_near + behind_far:
        add(kind, p)

    # target poses: footprint centred in the slot, nose toward the aisle (bay) or along it (parallel)
    centres = near.slot_centres()[targets]
    if slot_type == "parallel":
        yaw = np.pi * rng.integers(0, 2, n_targets).astype(float)
    else:
        yaw = np.full(n_targets, axis)
    rear = centres - vehicle.center_offset * np.stack([np.cos(yaw), np.sin(yaw)], axis=-1)
    return Lot(
        slot_type=slot_type,
        axis_deg=axis_deg,
        aisle_width=float(aisle),
        slot_width=float(slot_width),
        slot_length=float(slot_length),
        slots=np.concatenate([near.slots, far.slots]),
        n_target_row=n_near,
        occupied=np.concatenate([occupied_near, occupied_far]),
        obstacle_kinds=tuple(kinds),
        obstacles=np.concatenate(polys) if polys else np.zeros((0, 4, 2)),
        bounds=np.array([x0, y0, x1, y1]),
        targets=targets,
        target_poses=np.concatenate([rear, yaw[:, None]], axis=1),
        anchors=entrance_x[targets],
    )
