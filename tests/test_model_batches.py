"""A tiny synthetic-batch builder from hand-made arcs (shared by the model and training tests) and its checks."""

from __future__ import annotations

import math

import numpy as np
import torch

from multipark.geometry import integrate_chunk
from multipark.model import ModelConfig, build_anchors, build_targets
from multipark.training import SyntheticParkingDataset, collate

REVERSE_INTO_SLOT = [(-1, 4.0, 0.22)]  # one reverse arc
FORWARD_THEN_BACKWARD = [(1, 3.0, 0.0), (-1, 4.5, -0.2)]  # straight forward, then reverse arc


def tiny_config(**kw) -> ModelConfig:
    """A model small enough for fast tests: 32 x 32 BEV at 0.5 m, D = 16."""
    base = dict(bev_height=32, bev_width=32, bev_resolution=0.5, bev_x_max=8.0, bev_y_max=8.0, d_model=16, n_heads=2,
                n_dec_layers=2, ffn_dim=32, encoder_channels=(8, 16, 16), dropout=0.0, n_segments=4, n_pieces=8)
    base.update(kw)
    return ModelConfig(**base)


def arc_sample(cfg: ModelConfig, segments: list[tuple[int, float, float]], obstacle_points=None) -> dict:
    """One sample of the batch contract from ``(gear, length [m], constant κ)`` segments."""
    ns, npc = cfg.n_segments, cfg.n_pieces
    gear = torch.zeros(ns, dtype=torch.long)
    ds = torch.zeros(ns)
    kappa = torch.zeros(ns, npc)
    start = torch.zeros(ns, 3)
    way = torch.zeros(ns, npc + 1, 3)
    pose = np.zeros(3)
    for j, (g, length, k) in enumerate(segments):
        w = integrate_chunk(pose, length / npc, np.full(npc, k), g)
        gear[j], ds[j], kappa[j] = g, length / npc, k
        start[j], way[j] = torch.tensor(pose), torch.tensor(w)
        pose = w[-1]
    h, w_ = cfg.bev_height, cfg.bev_width
    pts = torch.zeros(16, 2)
    mask = torch.zeros(16, dtype=torch.bool)
    if obstacle_points is not None:
        p = torch.as_tensor(obstacle_points, dtype=torch.float32)
        pts[: len(p)], mask[: len(p)] = p, True
    occ = torch.zeros(h, w_)
    zero = torch.zeros(h, w_)
    return {"bev": torch.stack([occ, zero, zero]), "occ_gt": occ, "psd_gt": zero.clone(),
            "target_pose": torch.tensor(pose, dtype=torch.float32), "gt_gear": gear, "gt_ds": ds, "gt_kappa": kappa,
            "gt_start": start, "gt_waypoints": way, "obstacle_points": pts, "obstacle_mask": mask}


def arc_batch(cfg: ModelConfig, paths=(REVERSE_INTO_SLOT, FORWARD_THEN_BACKWARD)) -> dict:
    return collate([arc_sample(cfg, p) for p in paths])


def synthetic_batch(cfg: ModelConfig, n: int = 4, seed: int = 0) -> dict:
    ds = SyntheticParkingDataset(n, cfg, seed=seed, n_points=64)
    return collate([ds[i] for i in range(n)])


def test_arc_batch_follows_the_contract():
    cfg = tiny_config()
    b = arc_batch(cfg)
    assert b["bev"].shape == (2, 3, 32, 32) and b["bev"].dtype == torch.float32
    assert b["gt_gear"].dtype == torch.int64 and b["gt_gear"].tolist()[1] == [1, -1, 0, 0]
    assert b["gt_waypoints"].shape == (2, 4, 9, 3)
    # segments join and the first start is the origin
    assert torch.allclose(b["gt_waypoints"][1, 0, -1], b["gt_start"][1, 1])
    assert torch.equal(b["gt_start"][:, 0], torch.zeros(2, 3))


def test_synthetic_dataset_follows_the_contract():
    cfg = tiny_config()
    b = synthetic_batch(cfg, 6)
    for key, shape in {"bev": (6, 3, 32, 32), "occ_gt": (6, 32, 32), "target_pose": (6, 3), "gt_ds": (6, 4),
                       "gt_kappa": (6, 4, 8), "obstacle_points": (6, 64, 2), "obstacle_mask": (6, 64)}.items():
        assert b[key].shape == shape, key
    g = b["gt_gear"]
    real = g != 0
    # padding only after the last segment, gears alternate
    assert torch.all(real[:, :-1] | ~real[:, 1:])
    both = real[:, 1:] & real[:, :-1]
    assert torch.all((g[:, 1:] * g[:, :-1])[both] == -1)
    # the target is the end of the path
    n = real.sum(1)
    assert torch.allclose(b["gt_waypoints"][torch.arange(6), n - 1, -1], b["target_pose"], atol=1e-5)
    assert b["bev"][:, 2].sum() > 0  # the target slot is drawn


def test_anchor_matching_classes():
    cfg = tiny_config(n_pieces=16)
    anchors = build_anchors(cfg)
    ds = torch.tensor([1.0 / 16, 5.0 / 16, 9.0 / 16, 9.0 / 16, 5.0 / 16])
    turn = torch.tensor([0.0, math.pi / 2, -math.pi / 2, math.pi / 4, -0.05])  # steering-signed heading change
    kappa = (turn / (ds * 16)).unsqueeze(-1).expand(5, 16)
    cls = anchors.match(ds, kappa)
    # class = lon * 5 + lat, lat 0 = sharp left ... 4 = sharp right
    assert cls.tolist() == [0 * 5 + 2, 1 * 5 + 0, 2 * 5 + 4, 2 * 5 + 1, 1 * 5 + 2]
    assert anchors.describe(int(cls[1])) == "middle, sharp left"
    assert anchors.describe(cfg.pad_index) == "pad"


def test_targets_mark_real_segments_and_the_pad_slot():
    cfg = tiny_config()
    b = arc_batch(cfg)
    t = build_targets(b, build_anchors(cfg))
    assert t.real.tolist() == [[True, False, False, False], [True, True, False, False]]
    assert t.pad_slot.tolist() == [[False, True, False, False], [False, False, True, False]]
    assert torch.allclose(t.starts[0, 1], b["target_pose"][0])  # the pad slot starts at the end pose
    assert t.row.tolist()[1][:2] == [0, 1] and t.cls[0, 1].item() == cfg.pad_index
    assert t.first_include.tolist() == [[-1, t.cls[0, 0].item()], [t.cls[1, 0].item(), -1]]
    # the stop jitter moves the pad-slot start only
    tj = build_targets(b, build_anchors(cfg), stop_jitter=(0.2, 0.05), generator=torch.Generator().manual_seed(0))
    assert torch.equal(tj.starts[t.real], t.starts[t.real])
    assert not torch.allclose(tj.starts[0, 1], t.starts[0, 1])


def test_trimmed_segments_give_the_same_losses():
    """Cutting the segment axis after the last needed context changes no loss term."""
    from multipark.model.build import build_anchors, build_criterion, build_model
    from multipark.model.loss_config import LossConfig
    from multipark.training.step import SEGMENT_KEYS, compute_losses, trim_segments

    cfg = tiny_config(dropout=0.0, n_segments=6)
    torch.manual_seed(0)
    model = build_model(cfg).eval()
    batch = synthetic_batch(cfg, 4)
    n = (batch["gt_gear"] != 0).sum(1)
    assert int(n.max()) + 1 < batch["gt_gear"].shape[1], "the batch must leave contexts to cut"
    trimmed = trim_segments(batch)
    assert all(trimmed[k].shape[1] == int(n.max()) + 1 for k in SEGMENT_KEYS)
    crit, anchors = build_criterion(LossConfig(rollout_top_k=2), cfg), build_anchors(cfg)
    for stage in (1, 2):
        _, full = _losses_untrimmed(model, crit, anchors, batch, stage)
        _, cut = compute_losses(model, crit, anchors, batch, stage)
        assert full.keys() == cut.keys()
        for k in full:
            assert torch.allclose(full[k], cut[k], atol=1e-6), (stage, k)


def _losses_untrimmed(model, crit, anchors, batch, stage):
    """compute_losses without the trim (the reference)."""
    from multipark.model.targets import build_targets

    targets = build_targets(batch, anchors)
    top_k = min(crit.cfg.rollout_top_k, anchors.pad_index) if crit.use_outcome(stage) else 0
    out = model(batch["bev"], batch["target_pose"], targets.starts, rollout_top_k=top_k,
                rollout_include=targets.first_include if top_k else None)
    losses = crit(out, batch, targets, stage)
    return crit.total(losses, stage), losses


def test_bf16_encoder_returns_float32_close_to_float32():
    import dataclasses

    from multipark.model.build import build_model

    cfg = tiny_config()
    torch.manual_seed(0)
    fp32 = build_model(cfg).eval()
    bf16 = build_model(dataclasses.replace(cfg, encoder_bf16=True)).eval()
    bf16.load_state_dict(fp32.state_dict())
    b = synthetic_batch(cfg, 2)
    a, c = fp32.encode(b["bev"], b["target_pose"]), bf16.encode(b["bev"], b["target_pose"])
    for k in ("memory", "occ_logits", "psd_logits"):
        assert c[k].dtype == torch.float32
        assert torch.allclose(a[k], c[k], atol=0.1, rtol=0.05), k
