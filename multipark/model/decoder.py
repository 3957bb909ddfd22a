"""Segment decoder: semi-anchor queries x N_dec layers -> chunks, scores and validity per query."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from multipark.model.config import ModelConfig
from multipark.model.decoder_layer import DecoderLayer
from multipark.model.heads import ChunkHead, ScalarHead
from multipark.model.pose_ops import poses_to_frame
from multipark.model.positional import PoseEmbedding
from multipark.model.queries import N_GEARS, SemiAnchorQueries


class SegmentDecoder(nn.Module):
    """Predict the next segment, for both gears and all queries, from each given start pose."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.queries = SemiAnchorQueries(config)
        self.start_embed = PoseEmbedding(config.d_model, config.pe_min_period, config.pe_max_period)
        self.layers = nn.ModuleList(DecoderLayer(config.d_model, config.n_heads, config.ffn_dim, config.dropout,
                                                 config.attn_dropout)
                                    for _ in range(config.n_dec_layers))
        self.norm = nn.LayerNorm(config.d_model)
        self.chunk_head = ChunkHead(config)
        self.score_head = ScalarHead(config.d_model)
        self.valid_head = ScalarHead(config.d_model)

    def with_cross_kv(self, scene: dict[str, Tensor]) -> dict[str, Tensor]:
        """The scene dict plus every layer's cross-attention keys and values of its tokens,
        ``cross_k`` / ``cross_v`` ``(B, N_dec, heads, T, D / heads)``: for a scene decoded several
        times (the rollout's segments, the beam's steps) they are projected once. Selecting scenes
        of the dict along its batch axis keeps them consistent."""
        kv = [layer.cross_kv(scene["memory"], scene["memory_pos"]) for layer in self.layers]
        return {**scene, "cross_k": torch.stack([k for k, _ in kv], 1), "cross_v": torch.stack([v for _, v in kv], 1)}

    def forward(self, scene: dict[str, Tensor], starts: Tensor) -> dict[str, Tensor]:
        """Decode.

        Args:
            scene: :class:`~multipark.model.scene_encoder.SceneEncoder` output (with :meth:`with_cross_kv`'s
                keys and values, if present, used instead of projecting the tokens again).
            starts: ``(B, S, 3)`` segment start poses in the ego frame.

        Returns:
            ``ds`` ``(B, S, 2, N_q)``, ``kappa`` ``(B, S, 2, N_q, N_p)``, ``score_logits`` and
            ``valid_logits`` ``(B, S, 2, N_q)``; gear row 0 is forward, 1 backward; scores are
            logits of a softmax over the ``N_q`` queries of each gear.
        """
        b, s, _ = starts.shape
        nq = self.config.n_queries
        q0 = self.queries()  # (2, N_q, D)
        x = q0.reshape(1, 1, N_GEARS * nq, -1).expand(b, s, -1, -1)
        start_t = poses_to_frame(scene["target_pose"][:, None, :], starts)  # s_{j-1} in the target slot frame
        query_pos = self.start_embed(start_t)  # (B, S, D)
        cached = "cross_k" in scene
        for i, layer in enumerate(self.layers):
            kv = (scene["cross_k"][:, i], scene["cross_v"][:, i]) if cached else None
            x = layer(x, query_pos, scene["memory"], scene["memory_pos"], kv)
        x = self.norm(x).reshape(b, s, N_GEARS, nq, -1)
        ds, kappa = self.chunk_head(x)
        return {"ds": ds, "kappa": kappa, "score_logits": self.score_head(x), "valid_logits": self.valid_head(x)}
