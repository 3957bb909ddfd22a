"""Image backbones of the camera mode, trained from scratch: images -> features at 1/4 of the image.

Three choices (``ModelConfig.camera_backbone``), all ending in the same two-level neck:

- ``mbconv`` (default): EfficientNet's building block (Tan & Le 2019, the paper's backbone family)
  at CPU scale: a stride-2 stem, then per level an inverted-residual block (1x1 expansion,
  depthwise 3x3 at stride 2, squeeze-and-excitation, 1x1 projection) and one at stride 1.
  GroupNorm instead of BatchNorm, as in the BEV encoder (a sample's features do not depend on
  its batch).
- ``resnet``: the BEV encoder's own stride-2 residual stages (:class:`ConvStage`) on the image
  (widths above 8 must be multiples of 8, for its GroupNorm).
- ``efficientnet_b0``: torchvision's EfficientNet-B0 built with ``weights=None`` (no weights are
  downloaded), its first three stages (24 channels at 1/4, 40 at 1/8). Needs torchvision.

The neck merges the deepest level (1/8, upsampled) into the 1/4 level, so each output cell sees
the 1/8 level's wider context at the finer grid. Feature cell ``(i, j)`` is centred on image
pixel ``(u, v) = (4j, 4i)`` (strided 3x3 convolutions with padding 1 keep the first pixel centre),
which :class:`multipark.model.camera_ipm.IPMSampler` uses to sample it.
"""

from __future__ import annotations

import math

import torch.nn.functional as F
from torch import Tensor, nn

from multipark.model.bev_encoder import ConvStage
from multipark.model.config import ModelConfig

BACKBONES = ("mbconv", "resnet", "efficientnet_b0")
STRIDE = 4  # of the backbone's output relative to the image


def _norm(channels: int) -> nn.GroupNorm:
    """GroupNorm with up to 8 groups (as many as divide ``channels``)."""
    return nn.GroupNorm(math.gcd(8, channels), channels)


class SqueezeExcite(nn.Module):
    """Channel gates from the global mean: ``x · σ(W2 · SiLU(W1 · mean(x)))``."""

    def __init__(self, channels: int, reduced: int) -> None:
        super().__init__()
        self.reduce = nn.Conv2d(channels, reduced, 1)
        self.expand = nn.Conv2d(reduced, channels, 1)

    def forward(self, x: Tensor) -> Tensor:
        """``(B, C, H, W)`` -> ``(B, C, H, W)``."""
        g = self.expand(F.silu(self.reduce(x.mean((2, 3), keepdim=True))))
        return x * g.sigmoid()


class MBConv(nn.Module):
    """Inverted residual block: 1x1 expand -> depthwise 3x3 (stride) -> SE -> 1x1 project (+ identity)."""

    def __init__(self, c_in: int, c_out: int, stride: int, expand: int = 4) -> None:
        super().__init__()
        mid = c_in * expand
        self.expand = nn.Sequential(nn.Conv2d(c_in, mid, 1, bias=False), _norm(mid), nn.SiLU())
        self.depthwise = nn.Sequential(nn.Conv2d(mid, mid, 3, stride=stride, padding=1, groups=mid, bias=False),
                                       _norm(mid), nn.SiLU())
        self.se = SqueezeExcite(mid, max(1, c_in // 4))
        self.project = nn.Sequential(nn.Conv2d(mid, c_out, 1, bias=False), _norm(c_out))
        self.residual = stride == 1 and c_in == c_out

    def forward(self, x: Tensor) -> Tensor:
        """``(B, C_in, H, W)`` -> ``(B, C_out, ceil(H / stride), ceil(W / stride))``."""
        y = self.project(self.se(self.depthwise(self.expand(x))))
        return x + y if self.residual else y


class Neck(nn.Module):
    """The 1/8 level upsampled onto the 1/4 level: ``conv3x3(lat(x4) + up(lat(x8)))``."""

    def __init__(self, c4: int, c8: int, c_out: int) -> None:
        super().__init__()
        self.lat4 = nn.Conv2d(c4, c_out, 1)
        self.lat8 = nn.Conv2d(c8, c_out, 1)
        self.out = nn.Sequential(nn.Conv2d(c_out, c_out, 3, padding=1, bias=False), _norm(c_out), nn.SiLU())

    def forward(self, x4: Tensor, x8: Tensor) -> Tensor:
        """``(B, c4, h, w)`` and ``(B, c8, ceil(h/2), ceil(w/2))`` -> ``(B, c_out, h, w)``."""
        up = F.interpolate(self.lat8(x8), size=x4.shape[-2:], mode="nearest")
        return self.out(self.lat4(x4) + up)


class ImageBackbone(nn.Module):
    """Camera images -> features at 1/4 of the image (see the module docstring).

    ``config.camera_channels`` ``(c2, c4, c8)`` are the widths at 1/2, 1/4 and 1/8 (``mbconv``,
    ``resnet``); the output has ``config.camera_features`` channels.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        kind = config.camera_backbone
        c2, c4, c8 = config.camera_channels
        if kind == "mbconv":
            self.stem = nn.Sequential(nn.Conv2d(3, c2, 3, stride=2, padding=1, bias=False), _norm(c2), nn.SiLU())
            self.level4 = nn.Sequential(MBConv(c2, c4, 2), MBConv(c4, c4, 1))
            self.level8 = nn.Sequential(MBConv(c4, c8, 2), MBConv(c8, c8, 1))
        elif kind == "resnet":
            self.stem = nn.Sequential(nn.Conv2d(3, c2, 3, stride=2, padding=1, bias=False), _norm(c2), nn.ReLU())
            self.level4 = ConvStage(c2, c4)
            self.level8 = ConvStage(c4, c8)
        elif kind == "efficientnet_b0":
            try:
                from torchvision.models import efficientnet_b0
            except ImportError:
                raise ValueError("camera_backbone 'efficientnet_b0' needs torchvision; use 'mbconv' or 'resnet', "
                                 "or install a torchvision that matches the installed torch") from None
            features = efficientnet_b0(weights=None).features
            self.stem = nn.Sequential(features[0], features[1])  # 16 channels at 1/2
            self.level4 = features[2]  # 24 at 1/4
            self.level8 = features[3]  # 40 at 1/8
            c4, c8 = 24, 40
        else:
            raise ValueError(f"camera_backbone must be one of {BACKBONES}, got {kind!r}")
        self.neck = Neck(c4, c8, config.camera_features)

    def forward(self, images: Tensor) -> Tensor:
        """``(N, 3, H, W)`` normalised images -> ``(N, F, ceil(H / 4), ceil(W / 4))`` features."""
        x4 = self.level4(self.stem(images))
        return self.neck(x4, self.level8(x4))
