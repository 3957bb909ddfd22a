"""The training criterion (DETR-style: its own module with a ``weight_dict``).

Stage 1 (teacher forcing, paper Eq. 7): every GT segment is decoded in parallel from its GT
start; winner-takes-all on the anchor-matched query of the GT gear: smooth-L1 on the winner's
waypoints (its predicted chunk integrated from the GT start with the differentiable RK2) and
on its chunk, CE on the per-gear scores, BCE on validity (targets: :mod:`multipark.model.targets`),
plus the OCC/PSD heatmap losses. Each term is averaged over the supervised segments of the
batch (the paper's sum over segments, normalised so that the scale does not depend on path
length).

Stage 2 (argmax finetuning, paper Eq. 8): the imitation terms weighted by ``imitation_weight``
(the teacher-forcing terms above, decoded from the GT starts of the same batch: on-policy
states have no GT to imitate) plus the outcome terms over the on-policy rollouts
(:meth:`MultiPark.rollout`, gradients through the RK2 integration of every segment): the
target-centric endpoint loss of each rollout's final pose and the EC-ESDF collision loss
summed over its waypoints. A rollout is a *modality*: it starts from one first-segment query
and continues greedily; the *winner* is the rollout whose first segment is the GT-matched
query in the GT first gear. ``outcome_modalities`` picks which rollouts the outcome loss sees.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from multipark.geometry.integrate import integrate_chunk_torch
from multipark.model.config import ModelConfig
from multipark.model.ec_esdf import EgoESDF
from multipark.model.loss_config import LossConfig
from multipark.model.outcome import collision_loss, endpoint_loss
from multipark.model.pose_ops import angle_diff
from multipark.model.targets import SegmentTargets

IMITATION_KEYS = ("loss_wpt", "loss_cur", "loss_prob", "loss_val")
HEATMAP_KEYS = ("loss_occ", "loss_psd")
DEPTH_KEYS = ("loss_depth",)  # the camera mode's depth lift (loss.w_depth > 0)
OUTCOME_KEYS = ("loss_endpoint", "loss_collision")


def _masked_mean(x: Tensor, mask: Tensor) -> Tensor:
    mask = mask.to(x.dtype)
    return (x * mask).sum() / mask.sum().clamp(min=1.0)


def depth_loss(logits: Tensor, labels: Tensor) -> Tensor:
    """Mean cross-entropy of depth logits ``(B, C, N + 1, h, w)`` against labels ``(B, C, h, w)``
    (:meth:`multipark.camera.depth.DepthBins.labels`: −1 outside the field of view, no loss; 0 when all are)."""
    ce = F.cross_entropy(logits.flatten(0, 1).float(), labels.flatten(0, 1).long(), ignore_index=-1, reduction="sum")
    return ce / (labels >= 0).sum().clamp(min=1)


def soft_dice_loss(logits: Tensor, target: Tensor, smooth: float = 1.0) -> Tensor:
    """Mean over the batch of ``1 - (2 Σ p t + s) / (Σ p + Σ t + s)``, ``p = σ(logits)``: 0 for a confident,
    exact prediction, near 1 for one disjoint from the target (``smooth`` keeps an empty target and an
    empty prediction at 0). ``logits``, ``target``: ``(B, H, W)``."""
    p = torch.sigmoid(logits.float()).flatten(1)
    t = target.float().flatten(1)
    return (1.0 - (2.0 * (p * t).sum(1) + smooth) / (p.sum(1) + t.sum(1) + smooth)).mean()


def sigmoid_focal_loss(logits: Tensor, target: Tensor, alpha: float, gamma: float,
                       weight: Tensor | None = None) -> Tensor:
    """Mean sigmoid focal loss (Lin et al. 2017) over all elements (each times ``weight`` where given)."""
    p = torch.sigmoid(logits)
    ce = F.binary_cross_entropy_with_logits(logits, target, reduction="none")
    p_t = p * target + (1 - p) * (1 - target)
    a_t = alpha * target + (1 - alpha) * (1 - target)
    loss = a_t * ce * (1 - p_t) ** gamma
    return (loss if weight is None else loss * weight).mean()


def kind_weights(kinds: Tensor, weight: float) -> Tensor:
    """Per-cell OCC loss weights from kind codes ``(B, H, W)`` (:mod:`multipark.dataset.obstacle_kinds`):
    ``weight`` on the cells of obstacles other than parked cars, 1 elsewhere."""
    from multipark.dataset.obstacle_kinds import CAR, FREE

    other = (kinds != FREE) & (kinds != CAR)
    return 1.0 + (weight - 1.0) * other.float()


def grown_outline(outline, margin: float) -> np.ndarray:
    """The ``(N, 2)`` polygon ``outline`` grown outward by ``margin`` [m] (mitred corners: a rectangle stays one)."""
    from shapely.geometry import Polygon
    from shapely.geometry.polygon import orient

    grown = orient(Polygon(np.asarray(outline, dtype=float)).buffer(float(margin), join_style=2))  # 2: mitre; CCW
    return np.asarray(grown.exterior.coords, dtype=float)[:-1]


class MultiParkCriterion(nn.Module):
    """Losses of both stages; ``weights(stage)`` gives the weight of each returned term."""

    def __init__(self, loss: LossConfig, model: ModelConfig, outline) -> None:
        """
        Args:
            loss: loss settings.
            model: the model config (chunk ranges, N_p).
            outline: ``(N, 2)`` vehicle body outline for the EC-ESDF (``Vehicle.body_outline()``).
        """
        super().__init__()
        self.cfg = loss
        self.model_cfg = model
        self.esdf = EgoESDF(outline, mode=loss.esdf_mode, resolution=loss.esdf_resolution)
        # the outcome loss's collision term may keep a margin (loss.collision_margin): the EC-ESDF of the grown
        # body; validation's collision figures keep the body's own (self.esdf), so stage 1 does not read it
        self.outcome_esdf = self.esdf if not loss.collision_margin else EgoESDF(
            grown_outline(outline, loss.collision_margin), mode=loss.esdf_mode, resolution=loss.esdf_resolution)
        self.weight_dict = {"loss_wpt": loss.w_waypoint, "loss_cur": loss.w_curvature, "loss_prob": loss.w_score,
                            "loss_val": loss.w_validity, "loss_occ": loss.w_occ, "loss_psd": loss.w_psd, "loss_depth": loss.w_depth,
                            "loss_endpoint": loss.outcome_weight * loss.w_endpoint,
                            "loss_collision": loss.outcome_weight * loss.w_collision}

    def weights(self, stage: int) -> dict[str, float]:
        """Effective weight of each loss term in ``stage`` (1 or 2)."""
        w = dict(self.weight_dict)
        if stage == 2:
            for k in IMITATION_KEYS:
                w[k] *= self.cfg.imitation_weight
        return w

    def use_imitation(self, stage: int) -> bool:
        return stage == 1 or self.cfg.imitation_weight > 0.0

    def use_outcome(self, stage: int) -> bool:
        return stage == 2 and self.cfg.outcome_modalities != "none" and (
            self.cfg.w_endpoint > 0.0 or self.cfg.w_collision > 0.0) and self.cfg.outcome_weight > 0.0

    # ------------------------------------------------------------------ terms
    def heatmap_losses(self, outputs: dict[str, Tensor], batch: dict[str, Tensor]) -> dict[str, Tensor]:
        cfg = self.cfg
        out = {}
        for key, name in (("occ", "loss_occ"), ("psd", "loss_psd")):
            logits, target = outputs[f"{key}_logits"], batch[f"{key}_gt"].to(outputs[f"{key}_logits"].dtype)
            weight = None
            if key == "occ" and cfg.occ_kind_weight != 1.0:
                if "occ_kinds" not in batch:
                    raise ValueError("loss.occ_kind_weight needs the batch's occ_kinds (the obstacle kind of each OCC "
                                     "cell, multipark.dataset.labelled.LabelledShardDataset(obstacle_kinds=True))")
                weight = kind_weights(batch["occ_kinds"], cfg.occ_kind_weight).to(logits.dtype)
            if cfg.heatmap_loss == "focal":
                out[name] = sigmoid_focal_loss(logits, target, cfg.focal_alpha, cfg.focal_gamma, weight)
            else:
                out[name] = F.binary_cross_entropy_with_logits(logits, target, weight=weight)
            if cfg.w_dice > 0.0:
                out[name] = out[name] + cfg.w_dice * soft_dice_loss(logits, target)
        if cfg.w_depth > 0.0 and "depth_logits" in outputs:
            if "depth_labels" not in batch:
                raise ValueError("loss.w_depth > 0 needs the batch's depth_labels (the rendered depths of the feature "
                                 "rays, multipark.dataset.labelled.LabelledShardDataset(depth=...))")
            out["loss_depth"] = depth_loss(outputs["depth_logits"], batch["depth_labels"])
        return out

    def imitation_losses(self, outputs: dict[str, Tensor], batch: dict[str, Tensor],
                         targets: SegmentTargets) -> dict[str, Tensor]:
        """Teacher-forcing terms (paper Eq. 7) on the winner queries."""
        mc, beta = self.model_cfg, self.cfg.smooth_l1_beta
        b, s = targets.real.shape
        bi = torch.arange(b, device=targets.row.device)[:, None].expand(b, s)
        si = torch.arange(s, device=targets.row.device)[None, :].expand(b, s)
        real = targets.real
        # winner's chunk and waypoints (integrated from the GT start)
        ds = outputs["ds"][bi, si, targets.row, targets.cls]  # (B, S)
        kappa = outputs["kappa"][bi, si, targets.row, targets.cls]  # (B, S, N_p)
        wp = integrate_chunk_torch(targets.starts, ds, kappa, targets.gear)
        gt_wp = batch["gt_waypoints"].to(wp.dtype)
        err = torch.cat([wp[..., :2] - gt_wp[..., :2], angle_diff(wp[..., 2:], gt_wp[..., 2:])], dim=-1)
        l_wpt = F.smooth_l1_loss(err, torch.zeros_like(err), beta=beta, reduction="none").mean((-1, -2))
        l_kappa = F.smooth_l1_loss(kappa / mc.kappa_max, batch["gt_kappa"].to(kappa.dtype) / mc.kappa_max,
                                   beta=beta, reduction="none").sum(-1)
        l_ds = F.smooth_l1_loss(ds / mc.ds_max, batch["gt_ds"].to(ds.dtype) / mc.ds_max, beta=beta, reduction="none")
        l_cur = (l_kappa + l_ds) / (mc.n_pieces + 1)
        # scores: the GT row at real contexts, both rows (target: pad) at the pad slot
        logits = outputs["score_logits"]  # (B, S, 2, N_q)
        ce = F.cross_entropy(logits.flatten(0, 2), targets.cls.unsqueeze(-1).expand(b, s, 2).flatten(),
                             reduction="none").view(b, s, 2)
        row_mask = F.one_hot(targets.row, 2).bool() & real[..., None]
        ce_mask = row_mask | targets.pad_slot[..., None]
        # validity: the winner of a real context -> 1; all queries of the pad slot -> 0
        vlog = outputs["valid_logits"]
        v_pos = F.binary_cross_entropy_with_logits(vlog[bi, si, targets.row, targets.cls], torch.ones_like(ds),
                                                   reduction="none")
        v_neg = F.binary_cross_entropy_with_logits(vlog, torch.zeros_like(vlog), reduction="none").mean((-1, -2))
        n_val = (real.sum() + targets.pad_slot.sum()).clamp(min=1).to(vlog.dtype)
        l_val = ((v_pos * real).sum() + (v_neg * targets.pad_slot).sum()) / n_val
        return {"loss_wpt": _masked_mean(l_wpt, real), "loss_cur": _masked_mean(l_cur, real),
                "loss_prob": _masked_mean(ce, ce_mask), "loss_val": l_val}

    def outcome_losses(self, rollout: dict[str, Tensor], batch: dict[str, Tensor],
                       targets: SegmentTargets) -> dict[str, Tensor]:
        """Endpoint and collision terms over the selected rollouts (paper Eq. 8)."""
        winner = (rollout["branch_row"] == targets.row[:, :1]) & (rollout["branch_query"] == targets.cls[:, :1])
        select = {"all": torch.ones_like(winner), "winner": winner, "non_winner": ~winner}[self.cfg.outcome_modalities]
        out = {}
        if self.cfg.w_endpoint > 0.0:
            end = endpoint_loss(rollout["final_pose"], batch["target_pose"].to(rollout["final_pose"].dtype),
                                self.cfg.endpoint_heading_weight, self.cfg.endpoint_delta)
            out["loss_endpoint"] = _masked_mean(end, select)
        if self.cfg.w_collision > 0.0:
            col = collision_loss(self.outcome_esdf, rollout["waypoints"], rollout["segment_mask"],
                                 batch["obstacle_points"].to(rollout["waypoints"].dtype), batch["obstacle_mask"],
                                 self.cfg.collision_per_pose)
            out["loss_collision"] = _masked_mean(col, select)
        return out

    def forward(self, outputs: dict[str, Tensor], batch: dict[str, Tensor], targets: SegmentTargets,
                stage: int = 1) -> dict[str, Tensor]:
        """Unweighted loss terms; total = ``Σ weights(stage)[k] · losses[k]``.

        Args:
            outputs: :meth:`MultiPark.forward` output (with ``rollout`` in stage 2).
            batch: the batch (data contract).
            targets: :func:`~multipark.model.targets.build_targets` of the batch.
            stage: 1 (teacher forcing) or 2 (argmax finetuning).
        """
        if stage not in (1, 2):
            raise ValueError(f"stage must be 1 or 2, got {stage}")
        losses = self.heatmap_losses(outputs, batch)
        if self.use_imitation(stage):
            losses.update(self.imitation_losses(outputs, batch, targets))
        if self.use_outcome(stage):
            if "rollout" not in outputs:
                raise ValueError("stage 2 with an outcome loss needs outputs['rollout'] "
                                 "(call the model with rollout_top_k > 0)")
            losses.update(self.outcome_losses(outputs["rollout"], batch, targets))
        return losses

    def total(self, losses: dict[str, Tensor], stage: int) -> Tensor:
        """Weighted sum of the loss terms."""
        w = self.weights(stage)
        return sum(w[k] * v for k, v in losses.items())
