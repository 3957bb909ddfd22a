"""CNN BEV encoder with supervised OCC and PSD heatmap heads.

The encoder is a stack of stride-2 residual stages (``ModelConfig.encoder_channels``; three
stages give features at 1/8 of the raster, 25 x 20 cells for the default 200 x 160 BEV).
GroupNorm instead of BatchNorm keeps a sample's features independent of its batch (identical
outputs in train/eval, under data-parallel training and for batch size 1 on board).

Heatmap heads read the *deepest* features, the ones that become scene tokens: each cell
predicts its ``stride x stride`` block of full-resolution logits (a 1x1 convolution to
``stride²`` channels and a pixel shuffle). So the supervised OCC/PSD heatmaps force the very
tokens the decoder attends to to encode free space and slot markings; when camera features
after IPM replace the rasters, the same heads keep the perception explainable (paper
§Unified BEV Representation).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from multipark.model.config import ModelConfig


def _norm(channels: int) -> nn.GroupNorm:
    return nn.GroupNorm(min(8, channels), channels)


class ConvStage(nn.Module):
    """Stride-2 residual stage: ``conv3x3/2 -> GN -> ReLU -> conv3x3 -> GN`` plus a strided 1x1 shortcut."""

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride=2, padding=1, bias=False)
        self.norm1 = _norm(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, padding=1, bias=False)
        self.norm2 = _norm(c_out)
        self.shortcut = nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride=2, bias=False), _norm(c_out))

    def forward(self, x: Tensor) -> Tensor:
        """``(B, C_in, H, W)`` -> ``(B, C_out, ceil(H/2), ceil(W/2))``."""
        y = F.relu(self.norm1(self.conv1(x)))
        y = self.norm2(self.conv2(y))
        return F.relu(y + self.shortcut(x))


class HeatmapHead(nn.Module):
    """Full-resolution logits from strided features: conv3x3 -> ReLU -> conv1x1 to stride² -> pixel shuffle."""

    def __init__(self, channels: int, stride: int) -> None:
        super().__init__()
        self.stride = stride
        self.conv = nn.Conv2d(channels, channels, 3, padding=1)
        self.out = nn.Conv2d(channels, stride * stride, 1)

    def forward(self, feats: Tensor, height: int, width: int) -> Tensor:
        """``(B, C, h, w)`` -> ``(B, height, width)`` logits."""
        y = self.out(F.relu(self.conv(feats)))
        return F.pixel_shuffle(y, self.stride)[:, 0, :height, :width]


class SkipHead(nn.Module):
    """Full-resolution logits from the encoder's input: conv3x3 -> ReLU -> conv1x1, added to a head's logits.

    The last convolution starts at zero, so a network warm-started from one without skips starts with its
    heads' logits unchanged."""

    def __init__(self, channels: int, hidden: int = 8) -> None:
        super().__init__()
        self.conv = nn.Conv2d(channels, hidden, 3, padding=1)
        self.out = nn.Conv2d(hidden, 1, 1)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, x: Tensor) -> Tensor:
        """``(B, C, H, W)`` -> ``(B, H, W)`` logits."""
        return self.out(F.relu(self.conv(x)))[:, 0]


class HeadDecoder(nn.Module):
    """A U-Net decoder for the heatmap heads: the deepest features upsampled by 2 per encoder stage, each time
    joined with that stage's input (the last: the encoder's own input, at full resolution), to OCC and PSD
    logits added to the heads'.

    Each step: bilinear upsampling, concatenation with the skip, ``conv3x3 -> GN -> ReLU``; each block as
    wide as its skip (the full-resolution one a quarter of the input's width, rounded up to a multiple of 8),
    never under ``min_width``.
    The final 1x1 convolution starts at zero, so a network warm-started from one without it starts with
    its heads' logits unchanged.
    """

    def __init__(self, chans: tuple[int, ...], min_width: int = 8) -> None:
        """``chans``: the encoder's widths, input first (``(C_in, C_1, ..., C_deepest)``)."""
        super().__init__()
        blocks, c_prev = [], chans[-1]
        for n, c_skip in enumerate(reversed(chans[:-1])):
            last = n == len(chans) - 2  # the encoder's input: full resolution, the narrowest block
            width = max(min_width, -(-(c_skip // 4) // 8) * 8 if last else c_skip)  # GroupNorm: 8 groups
            blocks.append(nn.Sequential(nn.Conv2d(c_prev + c_skip, width, 3, padding=1, bias=False), _norm(width),
                                        nn.ReLU()))
            c_prev = width
        self.blocks = nn.ModuleList(blocks)
        self.out = nn.Conv2d(c_prev, 2, 1)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, levels: list[Tensor]) -> tuple[Tensor, Tensor]:
        """``levels``: the encoder's input ``(B, C_in, H, W)`` and every stage's output, shallowest first ->
        OCC and PSD logits ``(B, H, W)`` each."""
        x = levels[-1]
        for block, skip in zip(self.blocks, reversed(levels[:-1])):
            x = F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)
            x = x[..., :skip.shape[-2], :skip.shape[-1]]  # a stage of odd size rounds up: crop to the skip
            x = block(torch.cat([x, skip], dim=1))
        y = self.out(x)
        return y[:, 0], y[:, 1]


class BEVEncoder(nn.Module):
    """BEV rasters (or camera features on the BEV grid) -> strided features and OCC / PSD heatmap logits.

    ``in_channels`` overrides ``config.in_channels`` (the camera mode's features plus the target channel).
    In camera mode with ``camera_head_skip``, each heatmap head also reads the input at full resolution
    (:class:`SkipHead`): the deepest features alone, 1/8 of the grid, blur the thin slot lines and the
    obstacles' edges that the camera features hold per cell. In raster mode the input is the rasters the
    heads are asked to clean up, so no skip. With ``camera_head_decoder`` (camera mode too), a U-Net decoder
    (:class:`HeadDecoder`) refines both heads' logits from every stage's features back to full resolution.
    """

    def __init__(self, config: ModelConfig, in_channels: int | None = None) -> None:
        super().__init__()
        chans = (config.in_channels if in_channels is None else in_channels,) + config.encoder_channels
        self.stages = nn.ModuleList(ConvStage(a, b) for a, b in zip(chans[:-1], chans[1:]))
        self.occ_head = HeatmapHead(chans[-1], config.stride)
        self.psd_head = HeatmapHead(chans[-1], config.stride)
        skip = config.camera_mode and config.camera_head_skip
        self.occ_skip = SkipHead(chans[0]) if skip else None
        self.psd_skip = SkipHead(chans[0]) if skip else None
        self.head_decoder = HeadDecoder(chans) if config.camera_mode and config.camera_head_decoder else None
        self.bf16 = config.encoder_bf16

    def forward(self, bev: Tensor) -> dict[str, Tensor]:
        """Encode rasters.

        Args:
            bev: ``(B, C_in, H, W)`` rasters or BEV features.

        Returns:
            ``features`` ``(B, C, h, w)``, ``occ_logits`` and ``psd_logits`` ``(B, H, W)``.
        """
        h, w = bev.shape[-2:]
        with torch.autocast(device_type=bev.device.type, dtype=torch.bfloat16, enabled=self.bf16):
            x, levels = bev, [bev]
            for stage in self.stages:
                x = stage(x)
                levels.append(x)
            out = {"features": x, "occ_logits": self.occ_head(x, h, w), "psd_logits": self.psd_head(x, h, w)}
            if self.occ_skip is not None:
                out["occ_logits"] = out["occ_logits"] + self.occ_skip(bev)
                out["psd_logits"] = out["psd_logits"] + self.psd_skip(bev)
            if self.head_decoder is not None:
                occ, psd = self.head_decoder(levels)
                out["occ_logits"] = out["occ_logits"] + occ
                out["psd_logits"] = out["psd_logits"] + psd
        return {k: v.float() for k, v in out.items()}  # the decoder and the losses stay in float32
