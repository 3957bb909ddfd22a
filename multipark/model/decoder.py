"""Segment decoder: semi-anchor queries x N_dec layers -> chunks, scores and validity per query."""

from __future__ import annotations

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

    def forward(self, scene: dict[str, Tensor], starts: Tensor) -> dict[str, Tensor]:
        """Decode.

        Args:
            scene: :class:`~multipark.model.scene_encoder.SceneEncoder` output.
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
        for layer in self.layers:
            x = layer(x, query_pos, scene["memory"], scene["memory_pos"])
        x = self.norm(x).reshape(b, s, N_GEARS, nq, -1)
        ds, kappa = self.chunk_head(x)
        return {"ds": ds, "kappa": kappa, "score_logits": self.score_head(x), "valid_logits": self.valid_head(x)}
