"""TransFuser's loss: L1 on the waypoints of the GT path (``loss_wpt``) plus the heatmap terms."""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor

from multipark.model.baselines.path_criterion import PathCriterion
from multipark.model.baselines.waypoint_path import gt_path


class TransFuserCriterion(PathCriterion):
    """L1 waypoint and heatmap terms."""

    def path_losses(self, outputs: dict[str, Tensor], batch: dict[str, Tensor], stage: int) -> dict[str, Tensor]:
        pts = outputs["path_points"]
        gt = gt_path(batch, self.model_cfg.path_points)[:, 1:, :2].to(pts.dtype)
        return {"loss_wpt": F.l1_loss(pts, gt)}
