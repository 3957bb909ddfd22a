"""SE(2) helpers on torch tensors ``[x, y, yaw]`` (broadcast over leading axes, differentiable)."""

from __future__ import annotations

import math

import torch
from torch import Tensor


def wrap(a: Tensor) -> Tensor:
    """Angles wrapped to ``[-pi, pi)``."""
    return torch.remainder(a + math.pi, 2.0 * math.pi) - math.pi


def angle_diff(a: Tensor, b: Tensor) -> Tensor:
    """Smooth wrapped difference ``a - b`` in ``(-pi, pi]`` (via atan2, so gradients exist everywhere)."""
    d = a - b
    return torch.atan2(torch.sin(d), torch.cos(d))


def points_to_frame(frame: Tensor, points: Tensor) -> Tensor:
    """Points of the parent frame expressed in ``frame``.

    Args:
        frame: ``(..., 3)`` poses.
        points: ``(..., 2)`` points (broadcast against ``frame[..., :2]``).

    Returns:
        ``(..., 2)``.
    """
    c, s = torch.cos(frame[..., 2]), torch.sin(frame[..., 2])
    dx = points[..., 0] - frame[..., 0]
    dy = points[..., 1] - frame[..., 1]
    return torch.stack([c * dx + s * dy, -s * dx + c * dy], dim=-1)


def poses_to_frame(frame: Tensor, poses: Tensor) -> Tensor:
    """Poses of the parent frame expressed in ``frame`` (``inverse(frame) ∘ poses``); yaw not wrapped.

    Args:
        frame: ``(..., 3)``.
        poses: ``(..., 3)``.
    """
    xy = points_to_frame(frame, poses[..., :2])
    return torch.cat([xy, (poses[..., 2] - frame[..., 2]).unsqueeze(-1)], dim=-1)
