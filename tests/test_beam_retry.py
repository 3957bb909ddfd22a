"""The beam's retry: a wider second search for the scenes the first leaves unsettled."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest
import torch

from multipark.bev.raster import BEVExtentWarning
from multipark.planner.beam import BeamConfig, BeamDecoder, _scene_rows
from multipark.planner.learned import LearnedPlanner
from multipark.planner.selection import CandidateSelector
from multipark.planner.start_check import start_overlaps
from multipark.scenes.generator import generate_scenes


@pytest.fixture(scope="module")
def planner():
    return LearnedPlanner(None)


@pytest.fixture(scope="module")
def batch(planner):
    """Network inputs of 8 tight generated scenes (extreme, mixed slot types) the planner accepts."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BEVExtentWarning)
        feats = [planner.features(s) for s in generate_scenes("extreme", "mixed", 12, seed=11)]
    feats = [f for f in feats if not start_overlaps(f["bev"][0, 0].numpy(), planner.bev, planner.vehicle)][:8]
    assert len(feats) == 8
    return torch.cat([f["bev"] for f in feats]), torch.cat([f["target_pose"] for f in feats])


def _selectors(planner, bev):
    return [CandidateSelector(b[0].numpy(), planner.bev, planner.vehicle) for b in bev]


def _selection_key(cand, selector: CandidateSelector, target: np.ndarray) -> tuple:
    """``(not safe, not at the target, not clear, miss)`` of one candidate, tested afresh."""
    r = selector.report(cand, target)
    return not r.safe, not r.reaches, not r.clear, selector.miss(cand.path.final_pose(), target)


def _settled(key) -> bool:
    return key[:4] == (False, False, False, 0.0)


def test_a_retry_only_improves_the_selection_and_leaves_settled_scenes_alone(planner, batch):
    bev, target = batch
    base = BeamConfig(width=8, branch=3, max_segments=8, retry_width=None)
    wide = replace(base, retry_width=24, retry_branch=5, retry_segments=12)
    scene = planner.model.encode(bev, target)
    sels = _selectors(planner, bev)
    first = BeamDecoder(planner.model, base).decode(bev, target, sels, scene=scene)
    again = BeamDecoder(planner.model, wide).decode(bev, target, sels, scene=scene)
    widened = 0
    for i, (a, b) in enumerate(zip(first, again)):
        ka, kb = (_selection_key(c[0], sels[i], target[i].double().numpy()) for c in (a, b))
        assert kb <= ka or kb[:4] == ka[:4]  # never a worse selection
        if _settled(ka):  # the first search settled it: the same candidates
            assert [c.score for c in a] == [c.score for c in b]
        elif kb[:4] < ka[:4]:
            widened += 1
    assert widened >= 1  # a tight scene the first search left unsettled is settled (or bettered) by the retry


def test_scene_rows_selects_scenes_of_an_encoding(planner, batch):
    bev, target = batch
    scene = planner.model.encode(bev, target)
    rows = [5, 1]
    sub = _scene_rows(scene, rows, bev.shape[0])
    alone = planner.model.encode(bev[rows], target[rows])
    starts = torch.zeros(2, 1, 3)
    a, b = planner.model.decode(sub, starts), planner.model.decode(alone, starts)
    for k in ("ds", "kappa", "score_logits", "valid_logits"):
        assert torch.allclose(a[k], b[k], atol=1e-5), k


def test_a_retry_config_is_checked():
    with pytest.raises(ValueError, match="retry_width"):
        BeamConfig(retry_width=0)
    assert BeamConfig(retry_width=None).retry() is None
    wide = BeamConfig(width=8, retry_width=40, retry_branch=5, retry_segments=14).retry()
    assert (wide.width, wide.branch, wide.max_segments, wide.retry_width) == (40, 5, 14, None)
    assert np.isfinite(wide.unsafe_penalty)
