"""Outcome-oriented losses of argmax finetuning (paper Eq. 8): target-centric endpoint and EC-ESDF collision."""

from __future__ import annotations

import torch
from torch import Tensor

from multipark.model.ec_esdf import EgoESDF
from multipark.model.pose_ops import poses_to_frame


def endpoint_loss(final_pose: Tensor, target_pose: Tensor, heading_weight: float) -> Tensor:
    """``‖p_t‖²``: the path's end pose in the target slot frame, with a heading term.

    Args:
        final_pose: ``(B, K, 3)`` end poses (ego frame).
        target_pose: ``(B, 3)``.

    Returns:
        ``(B, K)``: ``x_t² + y_t² + heading_weight · 2 (1 - cos ψ_t)``.
    """
    p = poses_to_frame(target_pose[:, None, :], final_pose)
    return p[..., 0] ** 2 + p[..., 1] ** 2 + heading_weight * 2.0 * (1.0 - torch.cos(p[..., 2]))


def collision_loss(esdf: EgoESDF, waypoints: Tensor, segment_mask: Tensor, points: Tensor,
                   point_mask: Tensor) -> Tensor:
    """``Σ d_i²`` over obstacle points and the waypoints of each path's driven segments.

    Args:
        waypoints: ``(B, K, N_s, N_p + 1, 3)``.
        segment_mask: ``(B, K, N_s)`` bool: segments that are part of the path.
        points: ``(B, M, 2)`` obstacle points; ``point_mask`` ``(B, M)`` bool.

    Returns:
        ``(B, K)``.
    """
    b, k = waypoints.shape[:2]
    poses = waypoints.reshape(b, k, -1, 3)
    mask = segment_mask.unsqueeze(-1).expand(waypoints.shape[:-1]).reshape(b, k, -1)
    d = esdf.at_poses(poses, points, point_mask)  # (B, K, P, M)
    return ((d ** 2).sum(-1) * mask.to(d.dtype)).sum(-1)
