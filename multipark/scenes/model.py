"""The scene data model (scene JSON v1, and v2 with movers; DESIGN.md §2). World frame, metres, radians."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from multipark.scenes.movers import Mover
from multipark.vehicle import DEFAULT_VEHICLE, Vehicle

DIFFICULTIES = ("normal", "complex", "extreme", "real")
SLOT_TYPES = ("perpendicular", "parallel", "angled", "unknown")
OBSTACLE_KINDS = ("car", "pillar", "wall", "curb", "box")


@dataclass
class Target:
    """The parking goal: rear-axle pose when parked and the slot polygon (cover rate)."""

    pose: np.ndarray  # (3,) [x, y, yaw]
    corners: np.ndarray  # (K, 2), K >= 3


@dataclass
class Slot:
    """A marked parking slot."""

    corners: np.ndarray  # (K, 2)
    occupied: bool


@dataclass
class Obstacle:
    """A static obstacle polygon."""

    kind: str  # one of OBSTACLE_KINDS
    polygon: np.ndarray  # (K, 2)


@dataclass
class Scene:
    """One planning problem: a lot, a start pose and a target slot."""

    id: str
    difficulty: str
    slot_type: str
    start: np.ndarray  # (3,)
    target: Target
    slots: list[Slot] = field(default_factory=list)
    obstacles: list[Obstacle] = field(default_factory=list)
    bounds: np.ndarray = field(default_factory=lambda: np.array([-50.0, -50.0, 50.0, 50.0]))
    vehicle: Vehicle = DEFAULT_VEHICLE
    vehicle_given: bool = False  # whether the file named a vehicle (kept on write)
    extra: dict = field(default_factory=dict)  # unknown keys, kept on round-trip
    movers: list[Mover] = field(default_factory=list)  # moving obstacles (scene v2); none in a v1 scene

    def obstacle_polygons(self) -> list[np.ndarray]:
        """The obstacle polygons, each ``(K, 2)``."""
        return [o.polygon for o in self.obstacles]

    def to_dict(self) -> dict:
        """The scene-JSON object: version 1, or version 2 with a ``movers`` list when the scene has movers."""
        d = {
            "version": 2 if self.movers else 1,
            "id": self.id,
            "difficulty": self.difficulty,
            "slot_type": self.slot_type,
        }
        if self.vehicle_given or self.vehicle != DEFAULT_VEHICLE:
            d["vehicle"] = self.vehicle.to_dict()
        d["start"] = _r(self.start)
        d["target"] = {"pose": _r(self.target.pose), "corners": _r(self.target.corners)}
        d["slots"] = [{"corners": _r(s.corners), "occupied": bool(s.occupied)} for s in self.slots]
        d["obstacles"] = [{"kind": o.kind, "polygon": _r(o.polygon)} for o in self.obstacles]
        d["bounds"] = _r(self.bounds)
        if self.movers:
            d["movers"] = [m.to_dict() for m in self.movers]
        d.update(self.extra)
        return d


def _r(a, nd: int = 5) -> list:
    """Round an array to ``nd`` decimals as nested lists (0.01 mm, 1e-5 rad)."""
    return np.round(np.asarray(a, dtype=float), nd).tolist()
