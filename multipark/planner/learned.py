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
from multipark.planner.selection import SELECTIONS, CandidateSelector, SelectionConfig
from multipark.scenes.model import Scene

DEFAULT_CHECKPOINT = Path(__file__).resolve().parent.parent / "assets" / "multipark_default.pt"


def _to_world(start: np.ndarray, cand: Candidate) -> Candidate:
    segs = [Segment(s.gear, compose(start, s.poses)) for s in cand.path.segments]
    if segs:
        segs[0].poses[0] = start  # exact start pose
    return Candidate(score=cand.score, path=PlanPath(segs))


class LearnedPlanner:
    """MultiPark (or a baseline of multipark.model.baselines: whatever the checkpoint holds) from a checkpoint.

    The plan's ``path`` is the candidate chosen by ``selection``:

    - ``"safety"`` (default; the paper's onboard step): candidates ranked by
      :class:`~multipark.planner.selection.CandidateSelector` on the OCC raster the network saw —
      collision-free first, then those that end at the target, then the model's score;
    - ``"score"``: the network's own order (its highest-scoring chain), nothing checked.

    The other candidates follow in the same order.

    Args:
        checkpoint: a training checkpoint or an exported weights file; ``None`` = the shipped default.
        top_k: first-segment branches per gear (``2·top_k`` candidates per scene).
        device: torch device.
        selection: ``"safety"`` or ``"score"``.
        selection_config: thresholds of the safety ranking.
    """

    def __init__(self, checkpoint: str | Path | None = None, top_k: int = 4, device: str = "cpu",
                 selection: str = "safety", selection_config: SelectionConfig = SelectionConfig()):
        from multipark.training.checkpoint import load_model

        if selection not in SELECTIONS:
            raise ValueError(f"selection must be one of {SELECTIONS}, got {selection!r}")
        path = Path(checkpoint) if checkpoint is not None else DEFAULT_CHECKPOINT
        self.model, self.config = load_model(path, device=device)
        self.name = self.config.model.method
        self.checkpoint = path
        self.top_k = top_k
        self.device = torch.device(device)
        self.bev = bev_config_of(self.config.model)
        self.selection = selection
        self.selection_config = selection_config

    def features(self, scene: Scene) -> dict[str, torch.Tensor]:
        """The network inputs of one scene from its start: ``bev`` ``(1, 3, H, W)``, ``target_pose`` ``(1, 3)``."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BEVExtentWarning)
            f = build_features(scene, None, self.bev, max_points=1)
        return {k: torch.from_numpy(f[k]).unsqueeze(0).to(self.device) for k in ("bev", "target_pose")}

    @torch.no_grad()
    def network(self, scenes: list[Scene], feats: list[dict[str, torch.Tensor]] | None = None) -> dict[str, torch.Tensor]:
        """The raw :meth:`MultiPark.generate` output for a batch of scenes (``feats``: their features, if built)."""
        feats = [self.features(s) for s in scenes] if feats is None else feats
        bev = torch.cat([f["bev"] for f in feats])
        target = torch.cat([f["target_pose"] for f in feats])
        return self.model.generate(bev, target, top_k=self.top_k)

    def _order(self, cands: list[Candidate], feats: dict[str, torch.Tensor]) -> list[Candidate]:
        """``cands`` (ego frame) in the order of ``self.selection``."""
        if self.selection == "score" or len(cands) < 2:
            return cands
        occ = feats["bev"][0, 0].cpu().numpy()
        selector = CandidateSelector(occ, self.bev, self.config.get_vehicle(), self.selection_config)
        order, _ = selector.rank(cands, feats["target_pose"][0].cpu().numpy())
        return [cands[i] for i in order]

    def plan_batch(self, scenes: list[Scene]) -> list[Plan]:
        """Plans for ``scenes`` in one batched rollout; ``time_ms`` is the batch time per scene."""
        from multipark.model.paths import rollout_paths

        t0 = time.perf_counter()
        feats = [self.features(s) for s in scenes]
        out = self.network(scenes, feats)
        plans = []
        for b, scene in enumerate(scenes):
            cands = self._order([c for c in rollout_paths(out, b) if c.path.segments], feats[b])
            cands = [_to_world(np.asarray(scene.start, dtype=float), c) for c in cands]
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
