"""One decoder layer (paper Eq. 5-6): query self-attention, query-to-scene cross-attention, FFN.

Pre-norm residual blocks. Queries come as ``(B, S, Q, D)``: ``B`` scenes, ``S`` decoding
contexts per scene (segment starts decoded in parallel: the GT starts under teacher forcing,
the chains' current starts in a rollout), ``Q = 2 * N_q`` queries. Self-attention mixes the
``Q`` queries of one context only; cross-attention is per query, so the ``S * Q`` queries of a
scene attend to its tokens in one call and the key/value projections are computed once per
scene rather than once per context.
"""

from __future__ import annotations

from torch import Tensor, nn

from multipark.model.attention import Attention


class DecoderLayer(nn.Module):
    """Self-attention over a context's queries, cross-attention to scene tokens, feed-forward."""

    def __init__(self, d_model: int, n_heads: int, ffn_dim: int, dropout: float, attn_dropout: float = 0.0) -> None:
        super().__init__()
        self.self_attn = Attention(d_model, n_heads, attn_dropout)
        self.cross_attn = Attention(d_model, n_heads, attn_dropout)
        self.ffn = nn.Sequential(nn.Linear(d_model, ffn_dim), nn.ReLU(), nn.Dropout(dropout),
                                 nn.Linear(ffn_dim, d_model))
        self.norm1 = nn.LayerNorm(d_model)
        self.norm2 = nn.LayerNorm(d_model)
        self.norm3 = nn.LayerNorm(d_model)
        self.drop = nn.Dropout(dropout)

    def cross_kv(self, memory: Tensor, memory_pos: Tensor) -> tuple[Tensor, Tensor]:
        """This layer's cross-attention keys and values of the scene tokens, ``(B, heads, T, D / heads)`` each."""
        return self.cross_attn.project_kv(memory + memory_pos, memory)

    def forward(self, query: Tensor, query_pos: Tensor, memory: Tensor, memory_pos: Tensor,
                kv: tuple[Tensor, Tensor] | None = None) -> Tensor:
        """Update the queries.

        Args:
            query: ``(B, S, Q, D)`` content queries.
            query_pos: ``(B, S, D)`` positional query ``PE(s_{j-1})`` of each context's start.
            memory: ``(B, T, D)`` scene tokens (values).
            memory_pos: ``(B, T, D)`` token position encodings (added to the keys).
            kv: this layer's :meth:`cross_kv` of ``memory`` when the caller has it (several decodes of
                one scene), else computed here.

        Returns:
            ``(B, S, Q, D)``.
        """
        b, s, q, d = query.shape
        x = query.reshape(b * s, q, d)
        h = self.norm1(x)
        x = x + self.drop(self.self_attn(h, h, h))
        x = x.reshape(b, s, q, d)
        h = (self.norm2(x) + query_pos.unsqueeze(2)).reshape(b, s * q, d)
        k, v = self.cross_kv(memory, memory_pos) if kv is None else kv
        x = x + self.drop(self.cross_attn.attend(h, k, v)).reshape(b, s, q, d)
        return x + self.drop(self.ffn(self.norm3(x)))
