"""Prediction heads on decoded queries: curvature chunk, score, validity.

The chunk head ends in a sigmoid renormalised to the configured ranges (paper §Query-Based
Multimodal Decoding): ``Δs = ds_min + (ds_max - ds_min)·σ(a)`` and ``κ = κ_max·(2σ(b) - 1)``,
so every predicted segment is drivable (``|κ| ≤ 1/R_min``) by construction.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from multipark.model.config import ModelConfig


def mlp(d_in: int, d_hidden: int, d_out: int) -> nn.Sequential:
    """Two-layer perceptron."""
    return nn.Sequential(nn.Linear(d_in, d_hidden), nn.ReLU(), nn.Linear(d_hidden, d_out))


class ChunkHead(nn.Module):
    """Query features -> curvature chunk ``{Δs, κ_1..κ_Np}``."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.ds_min, self.ds_max, self.kappa_max = config.ds_min, config.ds_max, config.kappa_max
        self.mlp = mlp(config.d_model, config.d_model, config.n_pieces + 1)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """``(..., D)`` -> ``ds`` ``(...)`` and ``kappa`` ``(..., N_p)``."""
        y = torch.sigmoid(self.mlp(x))
        ds = self.ds_min + (self.ds_max - self.ds_min) * y[..., 0]
        kappa = self.kappa_max * (2.0 * y[..., 1:] - 1.0)
        return ds, kappa


class ScalarHead(nn.Module):
    """Query features -> one logit per query (scores before the per-gear softmax; validity)."""

    def __init__(self, d_model: int) -> None:
        super().__init__()
        self.mlp = mlp(d_model, d_model, 1)

    def forward(self, x: Tensor) -> Tensor:
        """``(..., D)`` -> ``(...)`` logits."""
        return self.mlp(x).squeeze(-1)
