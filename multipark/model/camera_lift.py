"""A depth lift for the camera mode: each feature cell's features placed along its ray where it sees a surface.

The IPM (:mod:`multipark.model.camera_ipm`) samples a camera's features at every BEV cell whose point on
a fixed plane the camera sees, so a pillar seen at 6 m is spread over every cell its rays cross on each
plane. This lift (Lift-Splat-Shoot, Philion & Fidler 2020, with the explicit depth labels of BEVDepth,
Li et al. 2023) predicts instead, per feature cell of each camera, a distribution over distances along
its ray (:class:`multipark.camera.depth.DepthBins`: uniform bins and a *beyond* class) and ``L``
context channels, and adds ``probability(bin) · context`` to the BEV cell of every bin's centre point.

The geometry is fixed by the rig and the BEV extent: for every camera ``c``, feature cell ``(i, j)`` and
bin ``n`` the point ``origin + centre_n · direction`` either lands in a BEV cell (kept when it lies
between ``z_min`` and ``z_max`` above the floor) or not. :func:`splat_geometry` lists the kept
``(source cell, bin, BEV cell)`` triples once; the splat is then one gather and one fixed sparse sum per
batch (:class:`~multipark.model.camera_ipm._SparseRows`' product).

Shapes: backbone features ``(B, C, F, h, w)`` in, ``features`` ``(B, L, H, W)`` and ``depth_logits``
``(B, C, N + 1, h, w)`` out (``N`` bins, the last class *beyond*).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import torch
from torch import Tensor, nn

from multipark.bev.config import BEVConfig
from multipark.bev.grid import Grid
from multipark.camera.depth import DepthBins, feature_rays, feature_shape
from multipark.camera.rig import Rig
from multipark.model.camera_ipm import _csr_buffers, _SparseRows, csr_tensor

Z_RANGE = (-0.25, 2.5)  # [m] heights of the bin points kept: the floor up to above a van's roof


def splat_geometry(rig: Rig, bev: BEVConfig, stride: int, bins: DepthBins,
                   z_range: tuple[float, float] = Z_RANGE) -> tuple[np.ndarray, np.ndarray]:
    """Where each (camera feature cell, bin) lands on the BEV grid.

    Returns:
        ``(source, cell)``: ``(K,)`` int64 indices into the flattened ``(C, h, w, N)`` probabilities (camera,
        feature row, feature column, bin; row-major) and ``(K,)`` int64 row-major BEV cells, for the ``K``
        kept points (in the field of view, within ``z_range`` and the BEV extent).
    """
    origins, directions, seen = feature_rays(rig, stride)
    t = bins.centres()  # (N,)
    pts = origins[..., None, :] + t[:, None] * directions[..., None, :]  # (C, h, w, N, 3)
    keep = seen[..., None] & (pts[..., 2] >= z_range[0]) & (pts[..., 2] <= z_range[1])
    grid = Grid.ego(bev, (0.0, 0.0, 0.0))
    ij, inside = grid.cell_of(pts[..., :2].reshape(-1, 2), local=True)
    keep = keep.reshape(-1) & inside
    cell = ij[:, 0] * grid.shape[1] + ij[:, 1]
    source = np.flatnonzero(keep)
    return source.astype(np.int64), cell[keep].astype(np.int64)


class DepthLift(nn.Module):
    """Backbone features of every camera -> depth-placed BEV context features (module docstring).

    Args:
        rig: the camera rig (cameras of one image size).
        bev: the model's BEV extent.
        stride: the backbone's output stride (feature cell ``(i, j)`` on pixel ``(stride·j, stride·i)``: the
            feature maps it reads are ``ceil(H / stride)`` x ``ceil(W / stride)`` cells of the rig's images).
        in_features: ``F``, the backbone's channels.
        context: ``L``, the channels placed on the BEV grid.
        bins: the depth bins.
    """

    def __init__(self, rig: Rig, bev: BEVConfig, stride: int, in_features: int, context: int, bins: DepthBins) -> None:
        super().__init__()
        self.bins = bins
        self.context = context
        self.n_cameras = len(rig.cameras)
        self.feature_shape = feature_shape(*rig.cameras[0].shape, stride)
        self.bev_shape = tuple(bev.shape)
        self.head = nn.Sequential(nn.Conv2d(in_features, in_features, 3, padding=1, bias=False),
                                  nn.GroupNorm(8 if in_features % 8 == 0 else 1, in_features), nn.SiLU(),
                                  nn.Conv2d(in_features, bins.classes + context, 1))
        source, cell = splat_geometry(rig, bev, stride, bins)
        matrix = sp.coo_matrix((np.ones(len(cell), dtype=np.float32), (cell, np.arange(len(cell)))),
                               shape=(self.bev_shape[0] * self.bev_shape[1], len(cell))).tocsr()
        crow, col, val = _csr_buffers(matrix)
        crow_t, col_t, val_t = _csr_buffers(matrix.T.tocsr())
        self.register_buffer("source", torch.from_numpy(source), persistent=False)
        self.register_buffer("source_cell", torch.from_numpy(source // bins.count), persistent=False)
        for name, t in (("crow", crow), ("col", col), ("val", val), ("crow_t", crow_t), ("col_t", col_t),
                        ("val_t", val_t)):
            self.register_buffer(name, t, persistent=False)

    @property
    def points(self) -> int:
        """``K``: the (feature cell, bin) points that land on the BEV grid."""
        return int(self.source.numel())

    def _matrices(self) -> tuple[Tensor, Tensor]:
        """The splat (BEV cells x points) and its transpose as sparse CSR tensors (views of the buffers)."""
        k, cells = self.points, self.bev_shape[0] * self.bev_shape[1]
        return (csr_tensor(self.crow, self.col, self.val, (cells, k)),
                csr_tensor(self.crow_t, self.col_t, self.val_t, (k, cells)))

    def forward(self, features: Tensor) -> dict[str, Tensor]:
        """``(B, C, F, h, w)`` -> ``features`` ``(B, L, H, W)``, ``depth_logits`` ``(B, C, N + 1, h, w)``."""
        b, c, f, h, w = features.shape
        if c != self.n_cameras or (h, w) != self.feature_shape:
            raise ValueError(f"expected features (B, {self.n_cameras}, F, {self.feature_shape[0]}, "
                             f"{self.feature_shape[1]}), got {tuple(features.shape)}")
        y = self.head(features.flatten(0, 1)).float()  # (B·C, N + 1 + L, h, w)
        n = self.bins.count
        logits = y[:, :n + 1].unflatten(0, (b, c))  # (B, C, N + 1, h, w)
        prob = logits.softmax(dim=2)[:, :, :n]  # beyond-range mass is dropped
        context = y[:, n + 1:].unflatten(0, (b, c))  # (B, C, L, h, w)
        prob_flat = prob.permute(0, 1, 3, 4, 2).reshape(b, -1)  # (B, C·h·w·N), as splat_geometry indexes it
        ctx_flat = context.permute(0, 2, 1, 3, 4).reshape(b, self.context, -1)  # (B, L, C·h·w)
        points = ctx_flat.index_select(2, self.source_cell) * prob_flat.index_select(1, self.source)[:, None]  # (B, L, K)
        m, mt = self._matrices()
        out = _SparseRows.apply(points.reshape(b * self.context, -1), m, mt)  # (B·L, H·W)
        return {"features": out.view(b, self.context, *self.bev_shape), "depth_logits": logits}
