"""TransParking (Du et al. 2025) on the MultiPark scene encoder: dual x / y token streams.

The path is two token streams over the bins of :mod:`.coord_tokens`, ``[BOS, x_1, …, x_P, EOS]``
and ``[BOS, y_1, …, y_P, EOS]``, decoded in lockstep: step ``i`` predicts ``x_{i+1}`` and
``y_{i+1}`` together. Both streams run through one transformer decoder whose *interactive
self-attention* lets a token of either stream attend to the tokens of both streams up to its
own step (causal across streams), followed by cross-attention to the scene tokens; one
classifier per stream. Training is teacher-forced
(:class:`~multipark.model.baselines.trans_parking_criterion.TransParkingCriterion`: CE on both
streams); inference greedy, step by step, the whole decoder re-run on the prefix. The x stream
decides the end (``EOS``); the y stream takes a bin. Points -> gear segments by the adapter of
:mod:`.waypoint_path` (``K = 1``, ``top_k`` is not used). The scene encoder reads the rasters, or in
camera mode (``ModelConfig.input_mode``) the ``images`` and the target channel.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from multipark.model.baselines.coord_tokens import CoordTokenizer
from multipark.model.baselines.waypoint_path import chunk_output, points_to_chunks
from multipark.model.config import ModelConfig
from multipark.model.scene_encoder import SceneEncoder, perception_outputs


def interactive_mask(t: int, device: torch.device) -> Tensor:
    """``(2T, 2T)`` additive mask over ``[x_0 … x_{T-1}, y_0 … y_{T-1}]``: step ``j`` seen from steps ``i >= j``."""
    step = torch.arange(t, device=device).repeat(2)
    return torch.where(step[None, :] <= step[:, None], 0.0, float("-inf"))


class TransParking(nn.Module):
    """Scene encoder + dual-stream token decoder (see the module docstring)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.tokenizer = CoordTokenizer(config)
        self.max_len = config.path_points + 2
        d = config.d_model
        self.encoder = SceneEncoder(config)
        self.token_embed = nn.Embedding(self.tokenizer.vocab, d)
        self.pos_embed = nn.Embedding(self.max_len, d)
        self.stream_embed = nn.Embedding(2, d)
        layer = nn.TransformerDecoderLayer(d, config.n_heads, config.ffn_dim, config.dropout, batch_first=True,
                                           norm_first=True)
        self.decoder = nn.TransformerDecoder(layer, config.n_dec_layers)
        self.norm = nn.LayerNorm(d)
        self.head_x = nn.Linear(d, self.tokenizer.vocab)
        self.head_y = nn.Linear(d, self.tokenizer.vocab)

    def encode(self, bev: Tensor, target_pose: Tensor, images: Tensor | None = None) -> dict[str, Tensor]:
        """``(B, 3, H, W)`` rasters and ``(B, 3)`` target pose (camera mode: and ``(B, C, 3, H_img, W_img)``
        images) -> scene dict (see :class:`SceneEncoder`)."""
        return self.encoder(bev, target_pose, images)

    def stream_logits(self, scene: dict[str, Tensor], x_tokens: Tensor, y_tokens: Tensor) -> tuple[Tensor, Tensor]:
        """``(B, T)`` prefixes of both streams -> next-token logits ``(B, T, V)`` of each."""
        t = x_tokens.shape[1]
        pos = self.pos_embed(torch.arange(t, device=x_tokens.device))
        h = torch.cat([self.token_embed(x_tokens) + pos + self.stream_embed.weight[0],
                       self.token_embed(y_tokens) + pos + self.stream_embed.weight[1]], dim=1)
        h = self.norm(self.decoder(h, scene["memory"] + scene["memory_pos"],
                                   tgt_mask=interactive_mask(t, x_tokens.device)))
        return self.head_x(h[:, :t]), self.head_y(h[:, t:])

    def forward(self, bev: Tensor, target_pose: Tensor, x_tokens: Tensor, y_tokens: Tensor,
                images: Tensor | None = None) -> dict[str, Tensor]:
        """Teacher-forced logits.

        Args:
            bev: ``(B, 3, H, W)`` (camera mode: only the target channel is read); target_pose: ``(B, 3)``.
            x_tokens, y_tokens: ``(B, T)`` input streams (the GT streams without their last token).
            images: camera mode only: ``(B, C, 3, H_img, W_img)`` camera images.

        Returns:
            ``x_logits`` / ``y_logits`` ``(B, T, V)``, ``occ_logits`` / ``psd_logits`` ``(B, H, W)``.
        """
        scene = self.encode(bev, target_pose, images)
        x_logits, y_logits = self.stream_logits(scene, x_tokens, y_tokens)
        return {"x_logits": x_logits, "y_logits": y_logits, **perception_outputs(scene)}

    @torch.no_grad()
    def generate(self, bev: Tensor, target_pose: Tensor, top_k: int = 1, images: Tensor | None = None,
                 scene: dict[str, Tensor] | None = None) -> dict[str, Tensor]:
        """Greedy lockstep decoding, one path per scene: the :meth:`MultiPark.generate` keys (``K = 1``).

        Args:
            bev: ``(B, 3, H, W)`` (camera mode: only the target channel is read); target_pose: ``(B, 3)``.
            top_k: not used.
            images: camera mode only: ``(B, C, 3, H_img, W_img)`` camera images.
            scene: the :meth:`encode` output of these inputs, when the caller has it already.
        """
        tok, cfg = self.tokenizer, self.config
        scene = self.encode(bev, target_pose, images) if scene is None else scene
        b = bev.shape[0]
        xs = torch.full((b, 1), tok.bos, dtype=torch.long, device=bev.device)
        ys = xs.clone()
        done = torch.zeros(b, dtype=torch.bool, device=bev.device)
        log_score = bev.new_zeros(b)
        allow_x = bev.new_full((tok.vocab,), float("-inf"))
        allow_x[: tok.n_bins] = 0.0
        allow_y = allow_x.clone()
        allow_x[tok.eos] = 0.0
        for _ in range(1, self.max_len):
            lx, ly = self.stream_logits(scene, xs, ys)
            px, py = F.log_softmax(lx[:, -1] + allow_x, -1), F.log_softmax(ly[:, -1] + allow_y, -1)
            nx, ny = px.argmax(-1), py.argmax(-1)
            end = nx == tok.eos
            step_logp = px.gather(-1, nx[:, None])[:, 0] + torch.where(end, 0.0, py.gather(-1, ny[:, None])[:, 0])
            log_score = log_score + torch.where(done, 0.0, step_logp)
            nx = torch.where(done, tok.pad, nx)
            ny = torch.where(done | end, tok.pad, ny)
            xs, ys = torch.cat([xs, nx[:, None]], 1), torch.cat([ys, ny[:, None]], 1)
            done = done | end
            if bool(done.all()):
                break
        chunks = []
        for x_row, y_row in zip(xs[:, 1:], ys[:, 1:]):
            stop = (x_row == tok.eos) | (x_row == tok.pad)
            n = int(stop.nonzero()[0, 0]) if bool(stop.any()) else x_row.numel()
            pts = torch.stack([tok.to_metres(x_row[:n], 0), tok.to_metres(y_row[:n], 1)], dim=-1)
            chunks.append([points_to_chunks(pts.cpu().double().numpy(), cfg.n_segments, cfg.n_pieces, cfg.kappa_max)])
        out = chunk_output(chunks, cfg, bev)
        out["log_score"] = log_score[:, None]
        out["score"] = torch.ones_like(out["log_score"])
        return out
