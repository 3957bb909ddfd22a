"""ParkingE2E (Li et al. 2024) on the MultiPark scene encoder: the path as coordinate tokens.

A causal transformer decoder (self-attention over the tokens so far, cross-attention to the
scene tokens, whose key positions are added to them) predicts the next token of
``[BOS, x_1, y_1, …, x_P, y_P, EOS]`` (:mod:`.coord_tokens`). Training is teacher-forced
(:class:`~multipark.model.baselines.parking_e2e_criterion.ParkingE2ECriterion`: CE on the
tokens of the GT path). Inference is greedy and token by token as the authors do: the whole
decoder is re-run on the full prefix for every token (no key/value cache). Decoding follows the
sequence grammar: an x position may also take ``EOS``, a y position only a bin. The points are
turned into gear segments by the adapter of :mod:`.waypoint_path` (gears from the motion
direction). One path per scene (``K = 1``), whatever ``top_k``. The scene encoder reads the rasters,
or in camera mode (``ModelConfig.input_mode``) the ``images`` and the target channel.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from multipark.model.baselines.coord_tokens import CoordTokenizer
from multipark.model.baselines.waypoint_path import chunk_output, points_to_chunks
from multipark.model.config import ModelConfig
from multipark.model.scene_encoder import SceneEncoder, perception_outputs


class ParkingE2E(nn.Module):
    """Scene encoder + causal coordinate-token decoder (see the module docstring)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.tokenizer = CoordTokenizer(config)
        self.max_len = 2 * config.path_points + 2
        d = config.d_model
        self.encoder = SceneEncoder(config)
        self.token_embed = nn.Embedding(self.tokenizer.vocab, d)
        self.pos_embed = nn.Embedding(self.max_len, d)
        layer = nn.TransformerDecoderLayer(d, config.n_heads, config.ffn_dim, config.dropout, batch_first=True,
                                           norm_first=True)
        self.decoder = nn.TransformerDecoder(layer, config.n_dec_layers)
        self.norm = nn.LayerNorm(d)
        self.head = nn.Linear(d, self.tokenizer.vocab)

    def encode(self, bev: Tensor, target_pose: Tensor, images: Tensor | None = None) -> dict[str, Tensor]:
        """``(B, 3, H, W)`` rasters and ``(B, 3)`` target pose (camera mode: and ``(B, C, 3, H_img, W_img)``
        images) -> scene dict (see :class:`SceneEncoder`)."""
        return self.encoder(bev, target_pose, images)

    def token_logits(self, scene: dict[str, Tensor], tokens: Tensor) -> Tensor:
        """``(B, T)`` token prefix -> ``(B, T, V)`` next-token logits (causal)."""
        t = tokens.shape[1]
        x = self.token_embed(tokens) + self.pos_embed(torch.arange(t, device=tokens.device))
        causal = torch.triu(torch.full((t, t), float("-inf"), device=tokens.device), diagonal=1)
        memory = scene["memory"] + scene["memory_pos"]
        x = self.decoder(x, memory, tgt_mask=causal)
        return self.head(self.norm(x))

    def forward(self, bev: Tensor, target_pose: Tensor, tokens: Tensor,
                images: Tensor | None = None) -> dict[str, Tensor]:
        """Teacher-forced next-token logits.

        Args:
            bev: ``(B, 3, H, W)`` (camera mode: only the target channel is read); target_pose: ``(B, 3)``.
            tokens: ``(B, T)`` input tokens (the GT sequence without its last token).
            images: camera mode only: ``(B, C, 3, H_img, W_img)`` camera images.

        Returns:
            ``token_logits`` ``(B, T, V)``, ``occ_logits`` / ``psd_logits`` ``(B, H, W)``.
        """
        scene = self.encode(bev, target_pose, images)
        return {"token_logits": self.token_logits(scene, tokens), **perception_outputs(scene)}

    def grammar_mask(self, position: int, like: Tensor) -> Tensor:
        """``(V,)`` additive mask of the tokens allowed at sequence ``position`` (1 = the first x)."""
        tok = self.tokenizer
        mask = like.new_full((tok.vocab,), float("-inf"))
        mask[: tok.n_bins] = 0.0
        if position % 2 == 1:  # an x position: the path may end here
            mask[tok.eos] = 0.0
        return mask

    @torch.no_grad()
    def generate(self, bev: Tensor, target_pose: Tensor, top_k: int = 1, images: Tensor | None = None,
                 scene: dict[str, Tensor] | None = None) -> dict[str, Tensor]:
        """Greedy token-by-token decoding, one path per scene (``K = 1``; ``top_k`` is not used).

        Args:
            bev: ``(B, 3, H, W)`` (camera mode: only the target channel is read); target_pose: ``(B, 3)``.
            images: camera mode only: ``(B, C, 3, H_img, W_img)`` camera images.
            scene: the :meth:`encode` output of these inputs, when the caller has it already.

        Returns:
            The :meth:`MultiPark.generate` keys: ``gear`` ``(B, 1, N_s)``, ``ds``, ``kappa``,
            ``waypoints``, ``segment_mask``, ``num_segments``, ``final_pose``, ``log_score``
            ``(B, 1)`` (the tokens' summed log-probability) and ``score`` ``(B, 1)`` (ones).
        """
        tok = self.tokenizer
        scene = self.encode(bev, target_pose, images) if scene is None else scene
        b = bev.shape[0]
        seq = torch.full((b, 1), tok.bos, dtype=torch.long, device=bev.device)
        done = torch.zeros(b, dtype=torch.bool, device=bev.device)
        log_score = bev.new_zeros(b)
        for position in range(1, self.max_len):
            logits = self.token_logits(scene, seq)[:, -1]  # the full decoder, re-run on the prefix
            logp = F.log_softmax(logits + self.grammar_mask(position, logits), dim=-1)
            nxt = logp.argmax(-1)
            log_score = log_score + torch.where(done, torch.zeros_like(log_score), logp.gather(-1, nxt[:, None])[:, 0])
            nxt = torch.where(done, torch.full_like(nxt, tok.pad), nxt)
            seq = torch.cat([seq, nxt[:, None]], dim=1)
            done = done | (nxt == tok.eos)
            if bool(done.all()):
                break
        cfg = self.config
        chunks = [[points_to_chunks(p.cpu().double().numpy(), cfg.n_segments, cfg.n_pieces, cfg.kappa_max)]
                  for p in tok.decode(seq)]
        out = chunk_output(chunks, cfg, bev)
        out["log_score"] = log_score[:, None]
        out["score"] = torch.ones_like(out["log_score"])
        return out
