"""Outcome-oriented losses of argmax finetuning (paper Eq. 8): target-centric endpoint and EC-ESDF collision.

Scale (our choice; the paper gives the terms, not their normalisation): the paper's endpoint
term is ``‖p_t‖²`` and its collision term ``Σ d_i²`` over all waypoints. Taken literally, a
rollout that ends 8 m off the target and a long path grazing a wall give losses of 10²–10³,
whose gradients, after clipping the total gradient norm, leave nothing of the imitation terms:
in our runs imitation then degraded and the chains stopped stopping. So by default the endpoint
term is a Huber loss of the pose error (squared within ``delta`` metres, linear beyond:
bounded gradients for far misses, ``‖p_t‖²/2`` near the target) and the collision term is
averaged over the path's driven waypoints instead of summed (``Σ_points d²`` per pose).
``delta=None`` and ``per_pose=False`` give the literal forms.
"""

from __future__ import annotations

import torch
from torch import Tensor

from multipark.model.ec_esdf import EgoESDF
from multipark.model.pose_ops import poses_to_frame


def endpoint_loss(final_pose: Tensor, target_pose: Tensor, heading_weight: float,
                  delta: float | None = None) -> Tensor:
    """``‖p_t‖²``: the path's end pose in the target slot frame, with a heading term.

    Args:
        final_pose: ``(B, K, 3)`` end poses (ego frame).
        target_pose: ``(B, 3)``.
        delta: ``None``: the squared error ``e²`` itself; else the Huber loss of ``e`` with this
            transition [m]: ``e²/2`` for ``e ≤ delta``, ``delta·(e - delta/2)`` beyond.

    Returns:
        ``(B, K)`` with ``e² = x_t² + y_t² + heading_weight · 2 (1 - cos ψ_t)``.
    """
    p = poses_to_frame(target_pose[:, None, :], final_pose)
    sq = p[..., 0] ** 2 + p[..., 1] ** 2 + heading_weight * 2.0 * (1.0 - torch.cos(p[..., 2]))
    if delta is None:
        return sq
    e = torch.sqrt(sq + 1e-12)
    return torch.where(e <= delta, 0.5 * sq, delta * (e - 0.5 * delta))


def collision_loss(esdf: EgoESDF, waypoints: Tensor, segment_mask: Tensor, points: Tensor,
                   point_mask: Tensor, per_pose: bool = False) -> Tensor:
    """``Σ d_i²`` over obstacle points and the waypoints of each path's driven segments.

    Args:
        waypoints: ``(B, K, N_s, N_p + 1, 3)``.
        segment_mask: ``(B, K, N_s)`` bool: segments that are part of the path.
        points: ``(B, M, 2)`` obstacle points; ``point_mask`` ``(B, M)`` bool.
        per_pose: divide by the number of driven waypoints (the mean over the path's poses).

    Returns:
        ``(B, K)``.
    """
    b, k = waypoints.shape[:2]
    poses = waypoints.reshape(b, k, -1, 3)
    mask = segment_mask.unsqueeze(-1).expand(waypoints.shape[:-1]).reshape(b, k, -1).to(poses.dtype)
    total = esdf.pair_sum_sq(poses, points, point_mask, mask)  # = ((at_poses(...)**2).sum(-1) * mask).sum(-1)
    return total / mask.sum(-1).clamp(min=1.0) if per_pose else total
