"""A method selects only on inputs it was shown: without OCC input (GoalStatus, "w/o OCC") no OCC raster.

The learned planner's safety selection and beam test candidates against an occupancy raster. A
network trained with ``model.use_occ: false`` never sees the OCC raster, so its selection must
not read it either: it tests the network's own OCC head (:class:`~multipark.planner.learned.LearnedPlanner`).
The tests spy on every :class:`~multipark.planner.selection.CandidateSelector` the planner builds
and plan one scene with its true OCC raster, a full one and an empty one.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from multipark.model.build import build_model
from multipark.planner import learned
from multipark.planner.learned import LearnedPlanner
from multipark.planner.selection import OCC_THRESHOLD, SelectionConfig
from multipark.training.config import TrainConfig
from tests.helpers import simple_scene
from tests.test_model_batches import tiny_config


def _checkpoint(path, **model) -> str:
    torch.manual_seed(0)
    cfg = tiny_config(**model)
    torch.save({"format": 1, "model": build_model(cfg).state_dict(), "config": TrainConfig(model=cfg).to_dict(),
                "step": 0}, path)
    return str(path)


def _plan_with_occ_variants(planner: LearnedPlanner, monkeypatch) -> tuple[list[np.ndarray], dict, dict]:
    """Plan :func:`simple_scene` with its true, a full and an empty OCC channel; every occupancy a selector was
    built on, the plans, and the features of each variant."""
    seen: list[np.ndarray] = []
    real = learned.CandidateSelector

    def spy(occ, *args, **kwargs):
        seen.append(np.array(occ, copy=True))
        return real(occ, *args, **kwargs)

    monkeypatch.setattr(learned, "CandidateSelector", spy)
    scene = simple_scene()
    feats = planner.features(scene)
    plans, variants = {}, {}
    for name, fill in (("true", None), ("full", 1.0), ("empty", 0.0)):
        f = {k: v.clone() for k, v in feats.items()}
        if fill is not None:
            f["bev"][:, 0] = fill
        monkeypatch.setattr(planner, "features", lambda s, f=f: f)
        plans[name], variants[name] = planner.plan(scene), f
    return seen, plans, variants


@pytest.mark.parametrize("decoding", ["beam", "rollout"])
def test_a_method_without_occ_input_never_selects_on_the_occ_raster(tmp_path, monkeypatch, decoding):
    planner = LearnedPlanner(_checkpoint(tmp_path / "goalstatus.pt", use_occ=False), decoding=decoding, top_k=4,
                             selection_config=SelectionConfig(refuse_unsafe=False))  # untrained: keep its paths
    assert planner.name == "goalstatus" and planner.occ_source == "head"
    seen, plans, feats = _plan_with_occ_variants(planner, monkeypatch)
    assert len(seen) == 3, "one selector per plan"  # (rollout: the untrained model offers several candidates)
    for occ in seen[1:]:  # the same occupancy whatever the OCC raster holds (a full one included) ...
        assert np.array_equal(occ, seen[0])
    with torch.no_grad():  # ... which is the network's own OCC head
        scene = planner.model.encode(feats["true"]["bev"], feats["true"]["target_pose"])
    head = (torch.sigmoid(scene["occ_logits"][0]) >= OCC_THRESHOLD).float().numpy()
    assert np.array_equal(seen[0], head)
    assert not np.array_equal(seen[0], feats["true"]["bev"][0, 0].numpy())
    assert all(p.ok for p in plans.values()), [p.error for p in plans.values()]  # a full raster refuses nothing
    for p in (plans["full"], plans["empty"]):
        assert len(p.candidates) == len(plans["true"].candidates)
        assert all(np.array_equal(a.poses, b.poses) for a, b in zip(p.path.segments, plans["true"].path.segments))


def test_a_method_with_occ_input_selects_on_the_raster_it_reads(tmp_path, monkeypatch):
    planner = LearnedPlanner(_checkpoint(tmp_path / "multipark.pt"), decoding="beam", top_k=4)
    assert planner.occ_source == "input"
    seen, plans, feats = _plan_with_occ_variants(planner, monkeypatch)
    assert [len(seen), plans["full"].ok] == [2, False]  # a full raster: the start overlaps it, nothing planned
    assert np.array_equal(seen[0], feats["true"]["bev"][0, 0].numpy()) and not seen[1].any()


def test_max_candidates_keeps_the_selected_path_first(tmp_path):
    ckpt = _checkpoint(tmp_path / "multipark.pt")
    scene = simple_scene()
    full = LearnedPlanner(ckpt, decoding="beam", top_k=4).plan(scene)
    one = LearnedPlanner(ckpt, decoding="beam", top_k=4, max_candidates=1).plan(scene)
    assert full.ok and one.ok and len(full.candidates) >= 1 and one.candidates == []
    assert all(np.array_equal(a.poses, b.poses) for a, b in zip(one.path.segments, full.path.segments))
    with pytest.raises(ValueError, match="max_candidates"):
        LearnedPlanner(ckpt, max_candidates=0)
