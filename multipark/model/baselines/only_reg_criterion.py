"""OnlyReg's loss: MultiPark's imitation terms without the score CE, validity as the gear/stop head.

Waypoint and chunk terms as in :class:`MultiParkCriterion` (the single query of the GT gear
is the winner); no ``loss_prob``. Validity (``loss_val``) of each gear's regression query:
at a real GT context 1 in the GT gear and 0 in the other (so at the start it chooses the first
gear), at the pad slot after the last segment 0 in both. Stage 2 adds MultiPark's outcome
terms over both gears' rollouts.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from multipark.model.criterion import MultiParkCriterion
from multipark.model.targets import SegmentTargets


class OnlyRegCriterion(MultiParkCriterion):
    """:class:`MultiParkCriterion` without the score term, with per-gear validity targets."""

    def imitation_losses(self, outputs: dict[str, Tensor], batch: dict[str, Tensor],
                         targets: SegmentTargets) -> dict[str, Tensor]:
        losses = super().imitation_losses(outputs, batch, targets)
        del losses["loss_prob"]
        v = outputs["valid_logits"][..., 0]  # (B, S, 2): the regression query of each gear
        gt_row = F.one_hot(targets.row, 2).to(v.dtype)
        bce = F.binary_cross_entropy_with_logits(v, gt_row, reduction="none").mean(-1)  # (B, S)
        bce_pad = F.binary_cross_entropy_with_logits(v, torch.zeros_like(v), reduction="none").mean(-1)
        real, pad = targets.real.to(v.dtype), targets.pad_slot.to(v.dtype)
        losses["loss_val"] = ((bce * real).sum() + (bce_pad * pad).sum()) / (real.sum() + pad.sum()).clamp(min=1.0)
        return losses
