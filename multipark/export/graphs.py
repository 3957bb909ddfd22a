"""The graphs that are exported: torch modules that wrap a trained network for ONNX.

Each wrapper computes what the network computes, split where inference wants it split:

- :class:`EncoderGraph`: rasters (camera mode: and images) -> the scene tokens, their key
  positions, the OCC / PSD logits and, per decoder layer, the cross-attention keys and values
  of the scene tokens. Those do not change between segments, so a plan computes them once.
- :class:`DecoderStepGraph`: one segment step of :class:`~multipark.model.decoder.SegmentDecoder`
  for ``(B, S)`` chain starts against the cached keys and values, with each query's chunk
  integrated to waypoints (RK2, in the gear of its row) and its log-softmax score.
- :class:`TokenStepGraph` (ParkingE2E): next-token logits of a token prefix against the scene
  tokens (the whole decoder on the prefix, as the baseline's greedy decoding does);
  :class:`StreamStepGraph` (TransParking): the same for its two lockstep streams.
- OnlyReg runs :class:`DecoderStepGraph` with its fixed scores (0, padding ``NEVER``) as a constant.

Operators replaced for ONNX / ONNX Runtime (the torch modules themselves are not touched):

- ``F.scaled_dot_product_attention``: written out as ``MatMul`` / ``Softmax`` / ``MatMul``
  (same scale ``1/sqrt(d_head)``), the cross-attention with its keys and values cached;
- camera mode's IPM (:class:`~multipark.model.camera_ipm.IPMSampler`), a sparse CSR matrix
  product in a custom autograd function that ONNX cannot express: :class:`GatherIPM`, the same
  fixed linear map as ``K`` gathers of fixed feature cells with fixed weights (the CSR rows padded
  to their longest, padding weight 0) summed per BEV cell;
- camera mode's depth lift (:class:`~multipark.model.camera_lift.DepthLift`), the same sparse product:
  :class:`ScatterLift`, a scatter-add of its points into their fixed BEV cells;
- ``torch.logspace`` (the sinusoids' wavelengths), which the exporter lacks: computed while
  exporting, outside the trace, so it enters the graphs as the constant it is
  (:func:`constant_logspace`);
- ``torch.autocast`` (``encoder_bf16``): not exported; the encoder graph runs in float32 (ONNX
  Runtime's CPU provider has no bfloat16 convolutions).
"""

from __future__ import annotations

import contextlib
import copy
import math

import numpy as np
import torch
from torch import Tensor, nn

from multipark.model.attention import Attention
from multipark.model.decoder_layer import DecoderLayer
from multipark.model.pose_ops import poses_to_frame
from multipark.model.queries import N_GEARS


@contextlib.contextmanager
def constant_logspace():
    """While exporting: ``torch.logspace`` evaluated outside the trace (its arguments are constants)."""
    original = torch.logspace

    def logspace(*args, **kwargs):
        state = torch._C._get_tracing_state()
        torch._C._set_tracing_state(None)
        try:
            return original(*args, **kwargs)
        finally:
            torch._C._set_tracing_state(state)

    torch.logspace = logspace
    try:
        yield
    finally:
        torch.logspace = original


class GatherIPM(nn.Module):
    """:class:`~multipark.model.camera_ipm.IPMSampler` as gathers: ``y[:, r] = Σ_k w[r, k] · x[:, idx[r, k]]``.

    Built from the sampler's CSR buffers, so it is the same matrix: ``idx`` / ``w`` ``(K, H·W)``,
    ``K`` the most non-zeros of a row, padded with index 0 and weight 0.
    """

    def __init__(self, sampler: nn.Module) -> None:
        super().__init__()
        crow = sampler.m_crow.cpu().numpy()
        col = sampler.m_col.cpu().numpy()
        val = sampler.m_val.cpu().numpy()
        rows = len(crow) - 1
        counts = np.diff(crow)
        k = max(int(counts.max()) if rows else 1, 1)
        idx = np.zeros((k, rows), dtype=np.int64)
        w = np.zeros((k, rows), dtype=np.float32)
        for slot in range(k):
            has = counts > slot
            pos = crow[:-1][has] + slot
            idx[slot, has] = col[pos]
            w[slot, has] = val[pos]
        self.register_buffer("idx", torch.from_numpy(idx))
        self.register_buffer("w", torch.from_numpy(w))
        self.cameras = sampler.cameras
        self.feature_shape = tuple(sampler.feature_shape)
        self.bev_shape = tuple(sampler.bev_shape)
        self.planes = sampler.planes

    def forward(self, features: Tensor) -> Tensor:
        """``(B, C, F, h, w)`` camera features -> ``(B, F · Z, H_bev, W_bev)`` (``Z`` planes, as the sampler)."""
        x = features.permute(0, 2, 1, 3, 4).flatten(2)  # (B, F, C·h·w), no batch size in the graph's shapes
        y = x[..., self.idx[0]] * self.w[0]
        for slot in range(1, self.idx.shape[0]):
            y = y + x[..., self.idx[slot]] * self.w[slot]
        return y.unflatten(2, (self.planes,) + self.bev_shape).flatten(1, 2)


class ScatterLift(nn.Module):
    """:class:`~multipark.model.camera_lift.DepthLift` with its sparse sum as a scatter-add (``ScatterElements``,
    reduction ``add``) and reshapes that keep the batch axis dynamic: the same points, probabilities and cells."""

    def __init__(self, lift: nn.Module) -> None:
        super().__init__()
        self.head = lift.head
        self.bins = lift.bins.count
        self.context = lift.context
        self.n_cameras = lift.n_cameras
        self.bev_shape = tuple(lift.bev_shape)
        self.register_buffer("source", lift.source.clone())
        self.register_buffer("source_cell", lift.source_cell.clone())
        self.register_buffer("cell", lift.col_t.clone())  # point k's BEV cell: the one entry of row k of the transpose

    def forward(self, features: Tensor) -> Tensor:
        """``(B, C, F, h, w)`` -> ``(B, L, H_bev, W_bev)`` (the lift's ``features``; its depth logits are not exported)."""
        c, n = self.n_cameras, self.bins
        h, w = features.shape[-2:]
        y = self.head(features.flatten(0, 1))  # (B·C, N + 1 + L, h, w)
        prob = y[:, :n + 1].softmax(dim=1)[:, :n]  # (B·C, N, h, w)
        prob = prob.reshape((-1, c) + tuple(prob.shape[1:])).permute(0, 1, 3, 4, 2).flatten(1)  # (B, C·h·w·N)
        ctx = y[:, n + 1:].reshape(-1, c, self.context, h, w).permute(0, 2, 1, 3, 4).flatten(2)  # (B, L, C·h·w)
        points = ctx.index_select(2, self.source_cell) * prob.index_select(1, self.source).unsqueeze(1)  # (B, L, K)
        cells = self.bev_shape[0] * self.bev_shape[1]
        index = self.cell.view(1, 1, -1).expand_as(points)
        out = torch.zeros_like(points[..., :1]).expand(-1, -1, cells).contiguous().scatter_add(2, index, points)
        return out.unflatten(2, self.bev_shape)


class CameraGraph(nn.Module):
    """:class:`~multipark.model.camera_encoder.CameraBEV` with :class:`GatherIPM` and reshapes that keep
    the batch axis dynamic (the torch module unflattens by the traced batch size, a constant in a graph)."""

    def __init__(self, camera: nn.Module) -> None:
        super().__init__()
        self.camera_names = camera.camera_names
        self.image_shape = camera.image_shape
        self.backbone = camera.backbone
        self.ipm = GatherIPM(camera.ipm)
        self.normalise = camera.normalise
        self.planes = camera.planes  # the merge of several IPM planes, or None
        self.lift = ScatterLift(camera.lift) if camera.lift is not None else None  # the depth lift, or None
        self.lift_out = camera.lift_out if camera.lift is not None else None
        self.pixel_ipm = GatherIPM(camera.pixel_ipm) if camera.pixel_ipm is not None else None
        self.pixel_net = camera.pixel_net

    def forward(self, images: Tensor) -> dict[str, Tensor]:
        """``(B, C, 3, H, W)`` float images in ``[0, 1]`` -> ``features`` ``(B, F, H_bev, W_bev)``."""
        c = len(self.camera_names)
        x = self.normalise(images)
        feats = self.backbone(x.flatten(0, 1))  # (B * C, F, h, w)
        feats = feats.reshape((-1, c) + tuple(feats.shape[1:]))  # (B, C, F, h, w)
        bev = self.ipm(feats)
        bev = bev if self.planes is None else self.planes(bev)
        if self.pixel_ipm is not None:
            bev = bev + self.pixel_net(self.pixel_ipm(x))
        if self.lift is not None:
            bev = bev + self.lift_out(self.lift(feats))
        return {"features": bev}


def _attend(q: Tensor, k: Tensor, v: Tensor) -> Tensor:
    """``softmax(q kᵀ / sqrt(d)) v`` on ``(..., L, d)`` heads (what ``scaled_dot_product_attention`` computes)."""
    scale = 1.0 / math.sqrt(q.shape[-1])
    return torch.softmax(torch.matmul(q * scale, k.transpose(-1, -2)), dim=-1).matmul(v)


def _heads(x: Tensor, n_heads: int) -> Tensor:
    """``(N, L, D)`` -> ``(N, H, L, D / H)`` (by the static ``D`` only: no traced batch size in the graph)."""
    return x.unflatten(-1, (n_heads, x.shape[-1] // n_heads)).transpose(1, 2)


def _self_attention(attn: Attention, x: Tensor) -> Tensor:
    y = _attend(_heads(attn.q(x), attn.n_heads), _heads(attn.k(x), attn.n_heads), _heads(attn.v(x), attn.n_heads))
    return attn.out(y.transpose(1, 2).flatten(2))


class EncoderGraph(nn.Module):
    """Scene encoding plus the cross-attention keys / values of every decoder layer.

    Inputs: ``bev`` ``(B, 3, H, W)`` float32, ``target_pose`` ``(B, 3)``; camera mode also ``images``
    ``(B, C, 3, H_img, W_img)`` float32 in ``[0, 1]`` (uint8 images divided by 255).

    Outputs: ``memory`` / ``memory_pos`` ``(B, T, D)``, ``occ_logits`` / ``psd_logits`` ``(B, H, W)``;
    with ``cross_kv``: ``cross_k`` / ``cross_v`` ``(B, N_dec, heads, T, D / heads)``.
    """

    def __init__(self, model: nn.Module, cross_kv: bool = True) -> None:
        super().__init__()
        model = copy.deepcopy(model).float().eval()
        self.camera_mode = model.config.camera_mode
        encoder = model.encoder
        encoder.bev_encoder.bf16 = False  # float32 graph (module docstring)
        if self.camera_mode:
            encoder.camera = CameraGraph(encoder.camera)
        self.encoder = encoder
        self.layers = model.decoder.layers if cross_kv else None

    def _outputs(self, scene: dict[str, Tensor]) -> tuple[Tensor, ...]:
        memory, pos = scene["memory"], scene["memory_pos"]
        out = (memory, pos, scene["occ_logits"], scene["psd_logits"])
        if self.layers is None:
            return out
        keys = memory + pos
        ks, vs = [], []
        for layer in self.layers:
            h = layer.cross_attn.n_heads
            ks.append(_heads(layer.cross_attn.k(keys), h))
            vs.append(_heads(layer.cross_attn.v(memory), h))
        return out + (torch.stack(ks, dim=1), torch.stack(vs, dim=1))

    def forward(self, bev: Tensor, target_pose: Tensor, images: Tensor | None = None) -> tuple[Tensor, ...]:
        return self._outputs(self.encoder(bev, target_pose, images))


class DecoderStepGraph(nn.Module):
    """One segment step of the MultiPark decoder for a batch of chains, keys / values cached.

    Inputs: ``starts`` ``(B, S, 3)`` chain start poses (ego frame), ``target_pose`` ``(B, 3)``,
    ``cross_k`` / ``cross_v`` from :class:`EncoderGraph`.

    Outputs (gear row 0 forward, 1 backward): ``logp`` (log-softmax of the scores over a row's
    ``N_q`` queries), ``score_logits``, ``valid_logits``, ``ds`` ``(B, S, 2, N_q)``, ``kappa``
    ``(B, S, 2, N_q, N_p)`` and ``waypoints`` ``(B, S, 2, N_q, N_p + 1, 3)`` (each chunk integrated
    from its start with RK2 in its row's gear, as the rollout integrates it).
    """

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        model = copy.deepcopy(model).float().eval()
        self.config = model.config
        self.decoder = model.decoder

    def _layer(self, layer: DecoderLayer, x: Tensor, query_pos: Tensor, k: Tensor, v: Tensor) -> Tensor:
        b, s, q, d = x.shape
        flat = x.reshape(b * s, q, d)
        x = (flat + _self_attention(layer.self_attn, layer.norm1(flat))).reshape(b, s, q, d)
        h = (layer.norm2(x) + query_pos.unsqueeze(2)).reshape(b, s * q, d)
        attn = layer.cross_attn
        y = _attend(_heads(attn.q(h), attn.n_heads), k, v)
        x = x + attn.out(y.transpose(1, 2).flatten(2)).reshape(b, s, q, d)
        return x + layer.ffn(layer.norm3(x))

    def forward(self, starts: Tensor, target_pose: Tensor, cross_k: Tensor, cross_v: Tensor) -> tuple[Tensor, ...]:
        dec, cfg = self.decoder, self.config
        b, s = starts.shape[0], starts.shape[1]
        nq = cfg.n_queries
        q0 = dec.queries()
        x = q0.reshape(1, 1, N_GEARS * nq, cfg.d_model).expand(b, s, N_GEARS * nq, cfg.d_model)
        query_pos = dec.start_embed(poses_to_frame(target_pose[:, None, :], starts))
        for i, layer in enumerate(dec.layers):
            x = self._layer(layer, x, query_pos, cross_k[:, i], cross_v[:, i])
        x = dec.norm(x).reshape(b, s, N_GEARS, nq, cfg.d_model)
        ds, kappa = dec.chunk_head(x)
        valid = dec.valid_head(x)
        if self.config.kind == "onlyreg":  # FixedScores: logit 0 for every query, NEVER for padding
            from multipark.model.baselines.only_reg import NEVER

            fixed = torch.zeros(nq)
            fixed[cfg.pad_index] = NEVER
            score = torch.zeros_like(valid) + fixed
        else:
            score = dec.score_head(x)
        logp = torch.log_softmax(score, dim=-1)
        gear = torch.tensor([1.0, -1.0]).reshape(1, 1, N_GEARS, 1)
        return logp, score, valid, ds, kappa, _integrate(starts, ds, kappa, gear)


def _integrate(starts: Tensor, ds: Tensor, kappa: Tensor, gear: Tensor) -> Tensor:
    """RK2 waypoints ``(B, S, 2, N_q, N_p + 1, 3)`` of every query's chunk from its context's start
    (:func:`~multipark.geometry.integrate.integrate_chunk_torch`, written with broadcasts that trace)."""
    h = (gear * ds).unsqueeze(-1)  # (B, S, 2, N_q, 1)
    dpsi = h * kappa
    start = starts[:, :, None, None, :]
    zero = torch.zeros_like(dpsi[..., :1])
    psi = start[..., 2:3] + torch.cat([zero, torch.cumsum(dpsi, dim=-1)], dim=-1)
    mid = psi[..., :-1] + 0.5 * dpsi
    x = start[..., 0:1] + torch.cat([zero, torch.cumsum(h * torch.cos(mid), dim=-1)], dim=-1)
    y = start[..., 1:2] + torch.cat([zero, torch.cumsum(h * torch.sin(mid), dim=-1)], dim=-1)
    return torch.stack([x, y, psi], dim=-1)


class TokenStepGraph(nn.Module):
    """ParkingE2E: ``(B, T)`` token prefix and the scene tokens -> ``(B, V)`` logits of the next token.

    The full causal decoder on the prefix (no key / value cache), as the baseline decodes.
    Inputs: ``tokens`` ``(B, T)`` int64, ``memory`` / ``memory_pos`` ``(B, N, D)`` from :class:`EncoderGraph`.
    """

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = copy.deepcopy(model).float().eval()

    def forward(self, tokens: Tensor, memory: Tensor, memory_pos: Tensor) -> Tensor:
        m = self.model
        t = tokens.shape[1]
        x = m.token_embed(tokens) + m.pos_embed(torch.arange(t))
        i = torch.arange(t)
        causal = torch.where(i[None, :] > i[:, None], torch.tensor(float("-inf")), torch.tensor(0.0))
        x = _transformer_decoder(m.decoder, x, memory + memory_pos, causal)
        return m.head(m.norm(x[:, -1]))


class StreamStepGraph(nn.Module):
    """TransParking: ``(B, T)`` prefixes of the x and y streams and the scene tokens -> ``(B, V)`` logits of
    each stream's next token (the full decoder on both prefixes with the interactive mask, as the
    baseline decodes). Inputs: ``x_tokens`` / ``y_tokens`` int64, ``memory`` / ``memory_pos``."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = copy.deepcopy(model).float().eval()

    def forward(self, x_tokens: Tensor, y_tokens: Tensor, memory: Tensor, memory_pos: Tensor) -> tuple[Tensor, Tensor]:
        m = self.model
        t = x_tokens.shape[1]
        pos = m.pos_embed(torch.arange(t))
        h = torch.cat([m.token_embed(x_tokens) + pos + m.stream_embed.weight[0],
                       m.token_embed(y_tokens) + pos + m.stream_embed.weight[1]], dim=1)
        step = torch.cat([torch.arange(t), torch.arange(t)])
        mask = torch.where(step[None, :] <= step[:, None], torch.tensor(0.0), torch.tensor(float("-inf")))
        h = m.norm(_transformer_decoder(m.decoder, h, memory + memory_pos, mask))
        return m.head_x(h[:, t - 1]), m.head_y(h[:, -1])


def _transformer_decoder(decoder: nn.TransformerDecoder, x: Tensor, memory: Tensor, mask: Tensor) -> Tensor:
    """``nn.TransformerDecoder`` of pre-norm layers (``norm_first=True``), eval mode, written out."""
    for layer in decoder.layers:
        h = layer.norm1(x)
        x = x + _mha(layer.self_attn, h, h, h, mask)
        x = x + _mha(layer.multihead_attn, layer.norm2(x), memory, memory, None)
        x = x + layer.linear2(layer.activation(layer.linear1(layer.norm3(x))))
    return decoder.norm(x) if decoder.norm is not None else x


def _mha(attn: nn.MultiheadAttention, q: Tensor, k: Tensor, v: Tensor, mask: Tensor | None) -> Tensor:
    """``nn.MultiheadAttention`` (batch first, packed in-projection) written out."""
    d, h = attn.embed_dim, attn.num_heads
    wq, wk, wv = attn.in_proj_weight.chunk(3)
    bq, bk, bv = attn.in_proj_bias.chunk(3)
    qh = _heads(q @ wq.t() + bq, h)
    kh = _heads(k @ wk.t() + bk, h)
    vh = _heads(v @ wv.t() + bv, h)
    scores = torch.matmul(qh * (1.0 / math.sqrt(d // h)), kh.transpose(-1, -2))
    if mask is not None:
        scores = scores + mask
    y = torch.softmax(scores, dim=-1).matmul(vh)
    return attn.out_proj(y.transpose(1, 2).flatten(2))
