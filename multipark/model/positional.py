"""Sinusoidal encodings of metric positions and poses.

Scene tokens get a fixed 2-D sinusoidal encoding of their cell centre, queries a learned
embedding (an MLP over the same sinusoids plus heading harmonics) of the segment start pose.
Both positions are expressed in the *target slot frame* (paper Eq. 6: ``PE(s^t_{j-1})``), so
query-key similarity compares like with like and is invariant to where the ego starts.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

N_HEADING_HARMONICS = 4  # cos/sin of k·ψ for k = 1..4 in pose embeddings


def sine_embed(x: Tensor, dim: int, min_period: float, max_period: float) -> Tensor:
    """Sinusoids of a scalar coordinate.

    Args:
        x: ``(...)`` coordinate [m].
        dim: even output size; ``dim / 2`` wavelengths geometric in ``[min_period, max_period]``.

    Returns:
        ``(..., dim)``: ``[sin(2πx/P_k)..., cos(2πx/P_k)...]``.
    """
    n = dim // 2
    periods = torch.logspace(math.log10(min_period), math.log10(max_period), n, device=x.device, dtype=x.dtype)
    phase = x.unsqueeze(-1) * (2.0 * math.pi / periods)
    return torch.cat([torch.sin(phase), torch.cos(phase)], dim=-1)


def sine_embed_xy(xy: Tensor, dim: int, min_period: float, max_period: float) -> Tensor:
    """2-D sinusoidal position encoding: ``dim / 2`` features for x, then ``dim / 2`` for y.

    Args:
        xy: ``(..., 2)`` positions [m].

    Returns:
        ``(..., dim)``.
    """
    half = dim // 2
    return torch.cat([sine_embed(xy[..., 0], half, min_period, max_period),
                      sine_embed(xy[..., 1], half, min_period, max_period)], dim=-1)


def heading_harmonics(yaw: Tensor) -> Tensor:
    """``(...)`` yaw to ``(..., 2 * N_HEADING_HARMONICS)`` cos/sin harmonics."""
    k = torch.arange(1, N_HEADING_HARMONICS + 1, device=yaw.device, dtype=yaw.dtype)
    a = yaw.unsqueeze(-1) * k
    return torch.cat([torch.cos(a), torch.sin(a)], dim=-1)


class PoseEmbedding(nn.Module):
    """Learned embedding of SE(2) poses: MLP over position sinusoids and heading harmonics."""

    def __init__(self, d_model: int, min_period: float, max_period: float) -> None:
        super().__init__()
        self.d_model = d_model
        self.min_period = min_period
        self.max_period = max_period
        self.mlp = nn.Sequential(nn.Linear(d_model + 2 * N_HEADING_HARMONICS, d_model), nn.ReLU(),
                                 nn.Linear(d_model, d_model))

    def forward(self, pose: Tensor) -> Tensor:
        """``(..., 3)`` poses -> ``(..., D)`` embeddings."""
        feats = torch.cat([sine_embed_xy(pose[..., :2], self.d_model, self.min_period, self.max_period),
                           heading_harmonics(pose[..., 2])], dim=-1)
        return self.mlp(feats)
