"""ParkingMLP's loss: winner-takes-all waypoint regression, CE on the winner, outcome terms.

- ``loss_wpt``: smooth-L1 on the waypoints (x, y, yaw) of the *winner*, the path with the
  smallest mean position error to the GT path (GT segments concatenated and subsampled to
  ``path_points`` points, :func:`~multipark.model.baselines.waypoint_path.gt_path`);
- ``loss_prob``: CE of the path scores on the winner;
- in stage 2 (as MultiPark's argmax finetuning, same switches), the target-centric endpoint
  loss of each path's last waypoint and the EC-ESDF collision loss over its waypoints, over
  the paths picked by ``outcome_modalities`` (``all``: all ``K``);
- the heatmap terms.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from multipark.model.baselines.path_criterion import PathCriterion
from multipark.model.baselines.waypoint_path import gt_path
from multipark.model.criterion import _masked_mean
from multipark.model.outcome import collision_loss, endpoint_loss
from multipark.model.pose_ops import angle_diff


class ParkingMLPCriterion(PathCriterion):
    """WTA regression + score CE (+ outcome terms in stage 2) and heatmap terms."""

    def path_losses(self, outputs: dict[str, Tensor], batch: dict[str, Tensor], stage: int) -> dict[str, Tensor]:
        poses, logits = outputs["path_poses"], outputs["path_logits"]  # (B, K, P, 3), (B, K)
        gt = gt_path(batch, self.model_cfg.path_points)[:, None, 1:].to(poses.dtype)  # (B, 1, P, 3)
        dist = torch.linalg.norm(poses[..., :2] - gt[..., :2], dim=-1).mean(-1)  # (B, K)
        winner = dist.detach().argmin(-1)
        err = torch.cat([poses[..., :2] - gt[..., :2], angle_diff(poses[..., 2:], gt[..., 2:])], dim=-1)
        l_wpt = F.smooth_l1_loss(err, torch.zeros_like(err), beta=self.cfg.smooth_l1_beta, reduction="none")
        l_wpt = l_wpt.mean((-1, -2)).gather(1, winner[:, None])
        losses = {"loss_wpt": l_wpt.mean(), "loss_prob": F.cross_entropy(logits, winner)}
        if self.use_outcome(stage):
            is_winner = F.one_hot(winner, poses.shape[1]).bool()
            select = {"all": torch.ones_like(is_winner), "winner": is_winner,
                      "non_winner": ~is_winner}[self.cfg.outcome_modalities]
            if self.cfg.w_endpoint > 0.0:
                end = endpoint_loss(poses[:, :, -1], batch["target_pose"].to(poses.dtype),
                                    self.cfg.endpoint_heading_weight, self.cfg.endpoint_delta)
                losses["loss_endpoint"] = _masked_mean(end, select)
            if self.cfg.w_collision > 0.0:
                mask = torch.ones(poses.shape[:2] + (1,), dtype=torch.bool, device=poses.device)
                col = collision_loss(self.outcome_esdf, poses.unsqueeze(2), mask,
                                     batch["obstacle_points"].to(poses.dtype), batch["obstacle_mask"],
                                     self.cfg.collision_per_pose)
                losses["loss_collision"] = _masked_mean(col, select)
        return losses
