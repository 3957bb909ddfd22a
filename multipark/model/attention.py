"""Multi-head attention on ``F.scaled_dot_product_attention`` (fused kernels on CPU and GPU)."""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn


class Attention(nn.Module):
    """Multi-head attention with separate query / key / value inputs, batch first."""

    def __init__(self, d_model: int, n_heads: int, dropout: float = 0.0) -> None:
        super().__init__()
        self.n_heads = n_heads
        self.dropout = dropout
        self.q = nn.Linear(d_model, d_model)
        self.k = nn.Linear(d_model, d_model)
        self.v = nn.Linear(d_model, d_model)
        self.out = nn.Linear(d_model, d_model)

    def forward(self, query: Tensor, key: Tensor, value: Tensor) -> Tensor:
        """``(B, Lq, D)``, ``(B, Lk, D)``, ``(B, Lk, D)`` -> ``(B, Lq, D)``."""
        b, lq, d = query.shape
        h = self.n_heads

        def split(x: Tensor) -> Tensor:
            return x.view(b, x.shape[1], h, d // h).transpose(1, 2)

        y = F.scaled_dot_product_attention(split(self.q(query)), split(self.k(key)), split(self.v(value)),
                                           dropout_p=self.dropout if self.training else 0.0)
        return self.out(y.transpose(1, 2).reshape(b, lq, d))
