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

    def split(self, x: Tensor) -> Tensor:
        """``(B, L, D)`` -> ``(B, heads, L, D / heads)``."""
        b, n, d = x.shape
        return x.view(b, n, self.n_heads, d // self.n_heads).transpose(1, 2)

    def project_kv(self, key: Tensor, value: Tensor) -> tuple[Tensor, Tensor]:
        """Keys and values split into heads, ``(B, heads, Lk, D / heads)`` each: computed once, they
        serve every query that attends to the same inputs (:meth:`attend`)."""
        return self.split(self.k(key)), self.split(self.v(value))

    def attend(self, query: Tensor, k: Tensor, v: Tensor) -> Tensor:
        """``(B, Lq, D)`` queries against projected ``k`` / ``v`` (:meth:`project_kv`) -> ``(B, Lq, D)``."""
        b, lq, d = query.shape
        y = F.scaled_dot_product_attention(self.split(self.q(query)), k, v,
                                           dropout_p=self.dropout if self.training else 0.0)
        return self.out(y.transpose(1, 2).reshape(b, lq, d))

    def forward(self, query: Tensor, key: Tensor, value: Tensor) -> Tensor:
        """``(B, Lq, D)``, ``(B, Lk, D)``, ``(B, Lk, D)`` -> ``(B, Lq, D)``."""
        return self.attend(query, *self.project_kv(key, value))
