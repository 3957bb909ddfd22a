"""The plan data model (plan JSON v1, DESIGN.md §2): paths as sequences of gear segments."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from multipark.scenes.model import _r


@dataclass
class Segment:
    """A piece of path driven in one gear."""

    gear: int  # +1 forward, -1 backward
    poses: np.ndarray  # (N, 3) rear-axle poses, N >= 2 (a single pose is allowed but degenerate)


@dataclass
class Path:
    """A multi-segment path; consecutive segments alternate gears and share their joint pose."""

    segments: list[Segment]

    def poses(self) -> np.ndarray:
        """All poses, joints once: ``(N, 3)``."""
        if not self.segments:
            return np.zeros((0, 3))
        parts = [self.segments[0].poses] + [s.poses[1:] for s in self.segments[1:]]
        return np.concatenate(parts, axis=0)

    def gears(self) -> np.ndarray:
        """Gear of each pose of :meth:`poses` (a joint pose takes the earlier segment's gear)."""
        if not self.segments:
            return np.zeros((0,), dtype=int)
        parts = [np.full(len(self.segments[0].poses), self.segments[0].gear)]
        parts += [np.full(len(s.poses) - 1, s.gear) for s in self.segments[1:]]
        return np.concatenate(parts)

    def final_pose(self) -> np.ndarray:
        """The last pose ``(3,)``."""
        return np.asarray(self.segments[-1].poses[-1], dtype=float)

    def length(self) -> float:
        """Total driven length [m]."""
        return float(sum(np.linalg.norm(np.diff(s.poses[:, :2], axis=0), axis=1).sum() for s in self.segments))

    @property
    def gear_shifts(self) -> int:
        """Number of gear changes."""
        return max(len(self.segments) - 1, 0)

    def to_dict(self) -> dict:
        return {"segments": [{"gear": int(s.gear), "poses": _r(s.poses)} for s in self.segments]}


@dataclass
class Candidate:
    """A multimodal alternative with its score."""

    score: float
    path: Path


@dataclass
class Plan:
    """One planner's answer for one scene."""

    scene_id: str
    ok: bool
    time_ms: float = 0.0
    path: Path | None = None
    candidates: list[Candidate] = field(default_factory=list)
    error: str | None = None
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d: dict = {"scene_id": self.scene_id, "ok": bool(self.ok), "time_ms": round(float(self.time_ms), 3)}
        if self.path is not None:
            d["path"] = self.path.to_dict()
        if self.candidates:
            d["candidates"] = [{"score": round(float(c.score), 6), **c.path.to_dict()} for c in self.candidates]
        if self.error is not None:
            d["error"] = self.error
        d.update(self.extra)
        return d


@dataclass
class PlanFile:
    """A plan file: one planner's plans for a scene file."""

    planner: str
    plans: list[Plan]
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"version": 1, "planner": self.planner, "plans": [p.to_dict() for p in self.plans], **self.extra}
