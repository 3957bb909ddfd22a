"""Turn one scene and its expert plan into training samples.

A sample is a start pose in a scene plus the expert solution(s) from there:

- ``full``: the scene's own start with every distinct expert solution (the multimodal GT);
- ``shift``: a start at a gear shift point of one solution, with that solution's remainder —
  the scene re-seen from part-way through a maneuver (the paper's temporal extrapolation);
- ``along``: a start at a random point along a solution's first segment, with the remainder.

Alternative target slots of a lot come from the scene generator, which gives each lot
several targets. A sample is kept only when its target slot lies inside the BEV extent of its
start and the solution has at most ``max_segments`` gear segments.
"""

from __future__ import annotations

import numpy as np

from multipark.bev.config import BEVConfig
from multipark.data.chunks import segment_to_chunk
from multipark.geometry.se2 import to_frame
from multipark.plan import Path, Plan, Segment
from multipark.scenes.model import Scene


def solutions_of(plan: Plan) -> list[Path]:
    """The plan's selected path followed by its candidates."""
    if not plan.ok or plan.path is None:
        return []
    return [plan.path] + [c.path for c in plan.candidates]


def _segment_record(seg: Segment, pieces: int) -> dict:
    ds, kappa, _ = segment_to_chunk(seg.poses, seg.gear, pieces)
    return {"gear": int(seg.gear), "poses": np.round(seg.poses, 5).tolist(), "ds": round(float(ds), 6),
            "kappa": np.round(kappa, 6).tolist()}


def _path_record(segments: list[Segment], pieces: int) -> list[dict]:
    return [_segment_record(s, pieces) for s in segments]


def _arc_lengths(poses: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1))])


def _target_visible(scene: Scene, start: np.ndarray, bev: BEVConfig) -> bool:
    return bool(np.all(bev.contains(to_frame(start, scene.target.corners))))


def expand_samples(scene_index: int, scene: Scene, plan: Plan, rng: np.random.Generator, *, shift_starts: bool,
                   along_starts: int, max_segments: int, pieces: int, bev: BEVConfig = BEVConfig()) -> list[dict]:
    """Samples (JSON-ready dicts) for one solved scene.

    Args:
        scene_index: the scene's index within its shard.
        scene: the scene.
        plan: the expert's plan for it (``ok`` true).
        rng: random source for the ``along`` starts.
        shift_starts, along_starts, max_segments, pieces: see :class:`DatasetConfig`.

    Returns:
        A list of ``{"scene": int, "kind": str, "start": [x, y, yaw], "solutions": [[segment, ...], ...]}``
        with each segment ``{"gear", "poses", "ds", "kappa"}`` in the world frame.
    """
    sols = [p for p in solutions_of(plan) if len(p.segments) <= max_segments]
    if not sols:
        return []
    out = [{"scene": scene_index, "kind": "full", "start": np.round(scene.start, 5).tolist(),
            "solutions": [_path_record(p.segments, pieces) for p in sols]}]
    for p in sols:
        if shift_starts:
            for j in range(1, len(p.segments)):
                start = p.segments[j].poses[0]
                if _target_visible(scene, start, bev):
                    out.append({"scene": scene_index, "kind": "shift", "start": np.round(start, 5).tolist(),
                                "solutions": [_path_record(p.segments[j:], pieces)]})
        first = p.segments[0].poses
        s = _arc_lengths(first)
        if s[-1] < 1.5:
            continue
        for _ in range(along_starts):
            i = int(np.searchsorted(s, rng.uniform(0.5, s[-1] - 0.75)))
            if i <= 0 or i >= len(first) - 2:
                continue
            start = first[i]
            if not _target_visible(scene, start, bev):
                continue
            rest = [Segment(p.segments[0].gear, first[i:])] + p.segments[1:]
            out.append({"scene": scene_index, "kind": "along", "start": np.round(start, 5).tolist(),
                        "solutions": [_path_record(rest, pieces)]})
    return out
