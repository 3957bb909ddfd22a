"""Gradients reach every trainable parameter in both stages (through the RK2 integration in stage 2)."""

from __future__ import annotations

import torch

from multipark.model import LossConfig, build_anchors, build_criterion, build_model, build_targets
from tests.test_model_batches import synthetic_batch, tiny_config


def _grads(loss_cfg: LossConfig, stage: int, keys=None):
    torch.manual_seed(0)
    cfg = tiny_config()
    model = build_model(cfg)
    model.decoder.valid_head.mlp[-1].bias.data.fill_(5.0)  # rollouts go on for a few segments
    crit = build_criterion(loss_cfg, cfg)
    b = synthetic_batch(cfg, 4)
    t = build_targets(b, build_anchors(cfg), stop_jitter=(0.1, 0.02))
    top_k = loss_cfg.rollout_top_k if stage == 2 else 0
    out = model(b["bev"], b["target_pose"], t.starts, rollout_top_k=top_k,
                rollout_include=t.first_include if top_k else None)
    losses = crit(out, b, t, stage)
    if keys is not None:
        losses = {k: losses[k] for k in keys}
    assert all(torch.isfinite(v) for v in losses.values())
    crit.total(losses, stage).backward()
    return {n: p.grad for n, p in model.named_parameters()}


def _missing(grads):
    return sorted(n for n, g in grads.items() if g is None or not torch.any(g != 0))


def test_stage1_gradients_reach_every_parameter():
    assert _missing(_grads(LossConfig(), 1)) == []


def test_stage2_gradients_reach_every_parameter():
    assert _missing(_grads(LossConfig(rollout_top_k=2, outcome_weight=1.0), 2)) == []


def test_stage2_without_imitation_leaves_only_the_choice_heads_untrained():
    """w/o imitation, the score and validity heads only steer argmax choices, which carry no gradient."""
    missing = _missing(_grads(LossConfig(rollout_top_k=2, imitation_weight=0.0, outcome_weight=1.0), 2))
    assert missing and all(n.startswith(("decoder.score_head.", "decoder.valid_head.")) for n in missing)
    assert {n.split(".")[1] for n in missing} == {"score_head", "valid_head"}


def test_outcome_loss_alone_trains_encoder_and_chunk_head_through_the_integration():
    grads = _grads(LossConfig(rollout_top_k=2, outcome_weight=1.0), 2, keys=("loss_endpoint",))
    missing = _missing(grads)
    # the endpoint loss reaches the chunk head, decoder layers, start embedding and the BEV encoder ...
    for prefix in ("decoder.chunk_head.", "decoder.layers.", "decoder.start_embed.", "encoder.bev_encoder.stages.",
                   "encoder.target_embed."):
        assert not any(n.startswith(prefix) for n in missing), prefix
    # ... but not the heatmap heads nor the choice heads
    assert any(n.startswith("encoder.bev_encoder.occ_head.") for n in missing)
    assert any(n.startswith("decoder.score_head.") for n in missing)
