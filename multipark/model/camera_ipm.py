"""Camera features onto the BEV grid: inverse perspective mapping with precomputed sampling grids.

:func:`multipark.camera.ipm.build_ipm` gives, for every cell centre of the BEV grid taken on the
ground, its pixel ``(u, v)`` in every camera and whether the camera sees it. The sampler turns
those pixels into ``grid_sample`` coordinates of a feature map whose cell ``(i, j)`` is centred on
pixel ``(stride · j, stride · i)`` (:mod:`multipark.model.camera_backbone`), samples each camera's
features bilinearly at every cell, and merges the cameras per cell with fixed weights:

- ``mean``: the mean over the cameras that see the cell (overlaps of two cameras average);
- ``best``: only the camera that sees the cell nearest its optical axis (``IPMGrid.weights``).

A cell no camera sees (under the car, far corners) gets zeros. The grids and weights are
buffers (not saved in checkpoints: they are rebuilt from the rig and the BEV extent, and move
with the module between devices). The mapping assumes a flat floor; what stands above it
(cars, pillars) lands smeared away from the camera, which the BEV encoder learns to read.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from multipark.camera.ipm import IPMGrid

MERGES = ("mean", "best")


def merge_weights(ipm: IPMGrid, merge: str) -> np.ndarray:
    """``(C, H, W)`` float32 weights of each camera per BEV cell, summing to 1 where a camera sees it, else 0."""
    if merge == "best":
        return ipm.weights.astype(np.float32)
    if merge == "mean":
        seen = ipm.valid.astype(np.float32)
        return seen / np.maximum(seen.sum(axis=0, keepdims=True), 1.0)
    raise ValueError(f"camera_merge must be one of {MERGES}, got {merge!r}")


def feature_grid(ipm: IPMGrid, stride: int, feature_shape: tuple[int, int]) -> np.ndarray:
    """``(C, H, W, 2)`` float32 ``grid_sample`` coordinates (``align_corners=True``) of every BEV cell in a
    feature map of ``feature_shape`` ``(h, w)`` whose cell ``(i, j)`` is centred on pixel ``(stride·j, stride·i)``.

    Cells a camera does not see get ``(0, 0)`` (their merge weight is 0).
    """
    h, w = feature_shape
    if h < 2 or w < 2:
        raise ValueError(f"feature maps of {h}x{w} cells are too small to sample (at least 2x2)")
    scale = np.array([2.0 / (stride * (w - 1)), 2.0 / (stride * (h - 1))])
    g = ipm.pixels.astype(np.float64) * scale - 1.0
    return np.where(ipm.valid[..., None], g, 0.0).astype(np.float32)


class IPMSampler(nn.Module):
    """Per-camera feature maps -> one BEV feature map (see the module docstring).

    Args:
        ipm: the rig's IPM grid on the model's BEV extent.
        stride: image pixels per feature cell.
        feature_shape: ``(h, w)`` of every camera's feature map.
        merge: ``"mean"`` or ``"best"``.
    """

    def __init__(self, ipm: IPMGrid, stride: int, feature_shape: tuple[int, int], merge: str = "mean") -> None:
        super().__init__()
        self.feature_shape = tuple(feature_shape)
        self.register_buffer("grid", torch.from_numpy(feature_grid(ipm, stride, feature_shape)), persistent=False)
        self.register_buffer("weight", torch.from_numpy(merge_weights(ipm, merge)), persistent=False)

    @property
    def num_cameras(self) -> int:
        return self.grid.shape[0]

    def forward(self, features: Tensor) -> Tensor:
        """``(B, C, F, h, w)`` camera features -> ``(B, F, H_bev, W_bev)`` BEV features."""
        b, c, f, h, w = features.shape
        if c != self.num_cameras or (h, w) != self.feature_shape:
            raise ValueError(f"expected features of {self.num_cameras} cameras at {self.feature_shape}, "
                             f"got {c} at {(h, w)}")
        hb, wb = self.grid.shape[1:3]
        out = features.new_zeros(b, f, hb, wb)
        for k in range(c):
            grid = self.grid[k].unsqueeze(0).expand(b, hb, wb, 2)
            sampled = F.grid_sample(features[:, k], grid, mode="bilinear", padding_mode="border", align_corners=True)
            out = out + sampled * self.weight[k].to(sampled.dtype)
        return out
