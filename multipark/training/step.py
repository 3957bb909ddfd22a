"""One optimisation step, shared by single-process and data-parallel training."""

from __future__ import annotations

import torch
from torch import nn

from multipark.model.anchors import AnchorSet
from multipark.model.criterion import MultiParkCriterion
from multipark.model.targets import build_targets

SEGMENT_KEYS = ("gt_gear", "gt_ds", "gt_kappa", "gt_start", "gt_waypoints")  # batch fields with a segment axis


def trim_segments(batch: dict) -> dict:
    """The batch with its segment axis cut after the last context any sample needs.

    Teacher forcing decodes a context per GT segment plus the one after the last (the pad slot,
    :mod:`multipark.model.targets`); later contexts are neither decoded usefully nor supervised.
    Cutting them (to ``max(segments) + 1`` over the batch, at most ``N_s``) leaves every loss
    term exactly as it was and skips their decoding: most paths have two or three segments of
    the ``N_s`` the data allows.
    """
    gear = batch["gt_gear"]
    keep = min(gear.shape[1], int((gear != 0).sum(1).max()) + 1)
    if keep == gear.shape[1]:
        return batch
    return {k: (v[:, :keep] if k in SEGMENT_KEYS else v) for k, v in batch.items()}


def image_inputs(batch: dict) -> dict:
    """The model's camera input of a batch: ``{"images": (B, C, 3, H, W)}`` when the batch has images
    (a camera-mode dataset, ``ShardDataset(images=True)``), else nothing."""
    return {"images": batch["images"]} if "images" in batch else {}


def compute_losses(model: nn.Module, criterion: MultiParkCriterion, anchors: AnchorSet, batch: dict,
                   stage: int, jitter: bool = False) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Forward pass and losses of a batch.

    ``jitter`` adds the criterion's stop jitter to the pad-slot starts (training, not validation).

    The stage-2 rollouts branch on ``loss.rollout_top_k`` first-segment queries per gear, the
    GT winner always among them (so the "winner" outcome modality exists).

    A baseline's criterion (:class:`~multipark.model.baselines.path_criterion.PathCriterion`)
    names the model's inputs itself and needs no segment targets.

    A batch with ``images`` (camera mode) hands them to the model (:func:`image_inputs`), a baseline's too.

    Args:
        model: :class:`MultiPark` (or a baseline) or its DistributedDataParallel wrapper.

    Returns:
        ``(total, terms)``: the weighted total and the unweighted terms.
    """
    if hasattr(criterion, "model_inputs"):  # a baseline (multipark.model.baselines): no segment targets
        outputs = model(batch["bev"], batch["target_pose"], **criterion.model_inputs(batch), **image_inputs(batch))
        losses = criterion(outputs, batch, stage=stage)
        return criterion.total(losses, stage), losses
    cfg = criterion.cfg
    batch = trim_segments(batch)
    targets = build_targets(batch, anchors, (cfg.stop_jitter_pos, cfg.stop_jitter_yaw) if jitter else (0.0, 0.0))
    top_k = min(cfg.rollout_top_k, anchors.pad_index) if criterion.use_outcome(stage) else 0
    outputs = model(batch["bev"], batch["target_pose"], targets.starts, rollout_top_k=top_k,
                    rollout_include=targets.first_include if top_k else None, **image_inputs(batch))
    losses = criterion(outputs, batch, targets, stage)
    return criterion.total(losses, stage), losses


def train_step(model: nn.Module, criterion: MultiParkCriterion, anchors: AnchorSet, optimizer: torch.optim.Optimizer,
               batch: dict, stage: int, grad_clip: float = 0.0) -> dict[str, float]:
    """Forward, backward, clip, optimizer step. Returns the loss terms and ``loss`` (the total) as floats."""
    total, losses = compute_losses(model, criterion, anchors, batch, stage, jitter=True)
    optimizer.zero_grad(set_to_none=True)
    total.backward()
    out = {k: float(v.detach()) for k, v in losses.items()}
    if grad_clip > 0.0:
        out["grad_norm"] = float(torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip))
    optimizer.step()
    out["loss"] = float(total.detach())
    return out
