"""Ego-centric ESDF (EC-ESDF, Geng et al. 2023) of the vehicle footprint, for the collision loss.

``d(u) = -dist(u, ∂F)`` for a body-frame point ``u`` inside the footprint ``F`` and 0 outside,
so ``d`` is continuous and ``Σ d_i²`` over obstacle points moved into each waypoint's body frame
is a differentiable collision cost (paper §Argmax Finetuning). The gradient of ``d²`` pushes
each point towards the nearest footprint edge, i.e. the waypoint away from the point.

Two evaluations: ``"grid"`` (the paper's: a precomputed map over the footprint's bounding box
plus a margin, queried by bilinear interpolation with ``F.grid_sample``; works for any outline
polygon) and ``"analytic"`` (exact, for the rectangular outline of :class:`~multipark.vehicle.Vehicle`).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from multipark.model.pose_ops import points_to_frame


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points ``(N, 2)`` to the segment ``a-b``."""
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def _inside(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon test, ``(N,)`` bool."""
    inside = np.zeros(len(p), dtype=bool)
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        crosses = (a[1] > p[:, 1]) != (b[1] > p[:, 1])
        x_cross = a[0] + (p[:, 1] - a[1]) * (b[0] - a[0]) / np.where(b[1] != a[1], b[1] - a[1], 1e-12)
        inside ^= crosses & (p[:, 0] < x_cross)
    return inside


def ec_esdf_grid(outline: np.ndarray, resolution: float,
                 margin: float) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """EC-ESDF values at cell centres over the outline's bounding box grown by ``margin``.

    Args:
        outline: ``(N, 2)`` body-frame polygon.

    Returns:
        ``(values, (u0, u1, v0, v1))``: ``(H_g, W_g)`` values with rows along body v (y) from
        ``v0`` to ``v1`` and columns along body u (x) from ``u0`` to ``u1`` (centres of the first
        and last cells).
    """
    outline = np.asarray(outline, dtype=float)
    lo, hi = outline.min(0) - margin, outline.max(0) + margin
    nu = int(np.ceil((hi[0] - lo[0]) / resolution)) + 1
    nv = int(np.ceil((hi[1] - lo[1]) / resolution)) + 1
    u = lo[0] + resolution * np.arange(nu)
    v = lo[1] + resolution * np.arange(nv)
    pts = np.stack(np.meshgrid(u, v, indexing="xy"), axis=-1).reshape(-1, 2)  # row = v, col = u
    dist = np.min([_segment_distance(pts, a, b) for a, b in zip(outline, np.roll(outline, -1, axis=0))], axis=0)
    values = np.where(_inside(pts, outline), -dist, 0.0).reshape(nv, nu)
    return values, (float(u[0]), float(u[-1]), float(v[0]), float(v[-1]))


class EgoESDF(nn.Module):
    """EC-ESDF of a vehicle outline, queried at body-frame points (see the module docstring)."""

    def __init__(self, outline: np.ndarray, mode: str = "grid", resolution: float = 0.05, margin: float = 0.2) -> None:
        super().__init__()
        if mode not in ("grid", "analytic"):
            raise ValueError(f"EC-ESDF mode must be 'grid' or 'analytic', got {mode!r}")
        outline = np.asarray(outline, dtype=float)
        self.mode = mode
        values, (u0, u1, v0, v1) = ec_esdf_grid(outline, resolution, margin)
        self.register_buffer("grid", torch.as_tensor(values, dtype=torch.float32)[None, None], persistent=False)
        self.bounds = (u0, u1, v0, v1)
        lo, hi = outline.min(0), outline.max(0)
        self.box = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))  # rear, front, right, left

    def forward(self, body_points: Tensor) -> Tensor:
        """EC-ESDF ``(...)`` (<= 0) at body-frame points ``(..., 2)``."""
        if self.mode == "analytic":
            r, f, lo, hi = self.box
            u, v = body_points[..., 0], body_points[..., 1]
            sd = torch.maximum(torch.maximum(r - u, u - f), torch.maximum(lo - v, v - hi))
            return sd.clamp(max=0.0)
        u0, u1, v0, v1 = self.bounds
        gu = 2.0 * (body_points[..., 0] - u0) / (u1 - u0) - 1.0
        gv = 2.0 * (body_points[..., 1] - v0) / (v1 - v0) - 1.0
        grid = torch.stack([gu, gv], dim=-1).reshape(1, -1, 1, 2).to(self.grid.dtype)
        out = F.grid_sample(self.grid, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
        return out.reshape(body_points.shape[:-1]).to(body_points.dtype)

    @property
    def support(self) -> tuple[float, float, float, float]:
        """``(u0, u1, v0, v1)``: the body-frame box outside which the EC-ESDF and its gradient are 0.

        The grid's box (bilinear interpolation reads zeros beyond it: ``padding_mode="zeros"``,
        and its outermost cells lie ``margin`` outside the outline, where values are 0), or the
        outline's box in analytic mode.
        """
        return self.box if self.mode == "analytic" else self.bounds

    def pair_sum_sq(self, poses: Tensor, points: Tensor, point_mask: Tensor, pose_weight: Tensor) -> Tensor:
        """``Σ_i w_p · d(p, i)²`` per leading index: the same value and gradient as
        ``(self.at_poses(poses, points, point_mask) ** 2).sum(-1) * pose_weight`` summed over poses,
        evaluated only on the pose-point pairs inside :attr:`support`.

        Nearly all pairs lie outside the footprint, where ``d`` and its gradient are exactly 0:
        a pass without autograd finds the pairs inside the support box, and only those are
        transformed and looked up with autograd (stage 2 otherwise spends most of its time on
        ``B x K x P x M`` dense tensors: 8 x 6 x 204 x 512 per batch of 8).

        Args:
            poses: ``(B, K, P, 3)`` rear-axle poses.
            points: ``(B, M, 2)``; ``point_mask`` ``(B, M)`` bool.
            pose_weight: ``(B, K, P)`` weight of each pose (0 for poses not driven).

        Returns:
            ``(B, K)``.
        """
        b, k, n_p, _ = poses.shape
        u0, u1, v0, v1 = self.support
        reach = max(abs(u0), abs(u1)) ** 2 + max(abs(v0), abs(v1)) ** 2  # support box within this radius²
        with torch.no_grad():
            xy, driven = poses.detach()[..., :2], pose_weight != 0
            big = torch.finfo(xy.dtype).max
            lo = torch.where(driven.unsqueeze(-1), xy, big).amin(2) - reach ** 0.5  # (B, K, 2) chain boxes
            hi = torch.where(driven.unsqueeze(-1), xy, -big).amax(2) + reach ** 0.5
            pts = points.detach().unsqueeze(1)  # (B, 1, M, 2)
            near = (((pts >= lo.unsqueeze(2)) & (pts <= hi.unsqueeze(2))).all(-1)
                    & point_mask.unsqueeze(1))  # (B, K, M): points near a chain
            cb, ck, cm = near.nonzero(as_tuple=True)  # candidate (scene, chain, point) triples
            body = points_to_frame(poses.detach()[cb, ck], pts[cb, 0, cm].unsqueeze(1))  # (C, P, 2)
            active = ((body[..., 0] > u0) & (body[..., 0] < u1) & (body[..., 1] > v0) & (body[..., 1] < v1)
                      & driven[cb, ck])
            ic, ip = active.nonzero(as_tuple=True)
            ib, ik, im = cb[ic], ck[ic], cm[ic]
        pair_poses = poses[ib, ik, ip]  # (A, 3), with autograd
        d = self(points_to_frame(pair_poses, points[ib, im]))  # (A,)
        w = pose_weight[ib, ik, ip]
        out = poses.new_zeros(b * k) + 0.0 * poses[..., 0].sum()  # in the graph even with no active pair
        return out.index_add(0, ib * k + ik, w * d ** 2).view(b, k)

    def at_poses(self, poses: Tensor, points: Tensor, point_mask: Tensor | None = None) -> Tensor:
        """EC-ESDF of ego-frame obstacle points seen from each pose's body frame.

        Args:
            poses: ``(B, ..., 3)`` rear-axle poses.
            points: ``(B, M, 2)`` obstacle points.
            point_mask: ``(B, M)`` bool, False for padding points (their value is 0).

        Returns:
            ``(B, ..., M)`` values <= 0.
        """
        extra = poses.dim() - 2
        pts = points.view(points.shape[0], *([1] * extra), points.shape[1], 2)
        d = self(points_to_frame(poses.unsqueeze(-2), pts))
        if point_mask is not None:
            d = d * point_mask.view(point_mask.shape[0], *([1] * extra), -1).to(d.dtype)
        return d
