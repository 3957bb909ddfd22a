"""The learned planner: scene → BEV features from its start → model rollout → plan in the world frame."""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np
import torch

from multipark.bev.raster import BEVExtentWarning
from multipark.data.features import bev_config_of, build_features
from multipark.geometry.se2 import compose
from multipark.plan import Candidate, Path as PlanPath, Plan, Segment
from multipark.scenes.model import Scene

DEFAULT_CHECKPOINT = Path(__file__).resolve().parent.parent / "assets" / "multipark_default.pt"


def _to_world(start: np.ndarray, cand: Candidate) -> Candidate:
    segs = [Segment(s.gear, compose(start, s.poses)) for s in cand.path.segments]
    if segs:
        segs[0].poses[0] = start  # exact start pose
    return Candidate(score=cand.score, path=PlanPath(segs))


class LearnedPlanner:
    """MultiPark (or a baseline of multipark.model.baselines: whatever the checkpoint holds) from a checkpoint.

    Args:
        checkpoint: a training checkpoint or an exported weights file; ``None`` = the shipped default.
        top_k: first-segment branches per gear (``2·top_k`` candidates per scene).
        device: torch device.
    """

    def __init__(self, checkpoint: str | Path | None = None, top_k: int = 2, device: str = "cpu"):
        from multipark.training.checkpoint import load_model

        path = Path(checkpoint) if checkpoint is not None else DEFAULT_CHECKPOINT
        self.model, self.config = load_model(path, device=device)
        self.name = self.config.model.method
        self.checkpoint = path
        self.top_k = top_k
        self.device = torch.device(device)
        self.bev = bev_config_of(self.config.model)

    def _features(self, scene: Scene) -> dict[str, torch.Tensor]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BEVExtentWarning)
            f = build_features(scene, None, self.bev, max_points=1)
        return {k: torch.from_numpy(f[k]).unsqueeze(0).to(self.device) for k in ("bev", "target_pose")}

    @torch.no_grad()
    def network(self, scenes: list[Scene]) -> dict[str, torch.Tensor]:
        """The raw :meth:`MultiPark.generate` output for a batch of scenes."""
        feats = [self._features(s) for s in scenes]
        bev = torch.cat([f["bev"] for f in feats])
        target = torch.cat([f["target_pose"] for f in feats])
        return self.model.generate(bev, target, top_k=self.top_k)

    def plan_batch(self, scenes: list[Scene]) -> list[Plan]:
        """Plans for ``scenes`` in one batched rollout; ``time_ms`` is the batch time per scene."""
        from multipark.model.paths import rollout_paths

        t0 = time.perf_counter()
        out = self.network(scenes)
        plans = []
        for b, scene in enumerate(scenes):
            cands = [_to_world(np.asarray(scene.start, dtype=float), c) for c in rollout_paths(out, b)]
            cands = [c for c in cands if c.path.segments]
            if not cands:
                plans.append(Plan(scene_id=scene.id, ok=False, error="the model predicted no segment"))
                continue
            plans.append(Plan(scene_id=scene.id, ok=True, path=cands[0].path, candidates=cands[1:]))
        dt = (time.perf_counter() - t0) * 1000.0 / max(len(scenes), 1)
        for p in plans:
            p.time_ms = dt
        return plans

    def plan(self, scene: Scene) -> Plan:
        """One scene (batch 1); ``time_ms`` covers rasterising, the network and path conversion."""
        return self.plan_batch([scene])[0]
