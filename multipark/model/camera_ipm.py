"""Camera features onto the BEV grid: inverse perspective mapping with precomputed sampling grids.

:func:`multipark.camera.ipm.build_ipm` gives, for every cell centre of the BEV grid taken on the
ground, its pixel ``(u, v)`` in every camera and whether the camera sees it. The sampler turns
those pixels into ``grid_sample`` coordinates of a feature map whose cell ``(i, j)`` is centred on
pixel ``(stride · j, stride · i)`` (:mod:`multipark.model.camera_backbone`), samples each camera's
features bilinearly at every cell, and merges the cameras per cell with fixed weights:

- ``mean``: the mean over the cameras that see the cell (overlaps of two cameras average);
- ``best``: only the camera that sees the cell nearest its optical axis (``IPMGrid.weights``).

A cell no camera sees (under the car, far corners) gets zeros. The mapping assumes a flat floor;
what stands above it (cars, pillars) lands smeared away from the camera, which the BEV encoder
learns to read. Given grids of several heights (:func:`multipark.camera.ipm.build_ipm`'s
``height``: the cell centres lifted to planes above the floor, as multi-plane lifting does), the
sampler samples the features once per plane and stacks them: ``(B, F · Z, H, W)``, plane-major per
feature, so a car's side, seen at 0.5 m and 1 m, lands in the cell it stands on in some plane.

The sampling and the merge are one fixed linear map from the cameras' feature cells to the BEV
cells, with at most 4 taps per camera and BEV cell: :func:`bilinear_matrix` builds it once as a
sparse ``(H·W, C·h·w)`` matrix, and :class:`IPMSampler` applies it with a sparse-dense product
(and its transpose for the gradient). This gives what per-camera ``grid_sample`` calls
(``align_corners=True``, ``padding_mode="border"``) followed by the weighted sum give
(:func:`grid_sample_reference`, to float rounding) in about a quarter of the time of a forward
and backward pass on one CPU thread. The matrix is kept as plain index and value buffers (not
saved in checkpoints: rebuilt from the rig and the BEV extent; they move with the module between
devices).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp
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


def bilinear_matrix(ipm: IPMGrid, stride: int, feature_shape: tuple[int, int], merge: str = "mean") -> sp.csr_matrix:
    """The sampling and merge as a sparse ``(H·W, C·h·w)`` float32 matrix (rows: BEV cells, row-major;
    columns: camera ``k``'s feature cell ``(i, j)`` at ``k·h·w + i·w + j``).

    Each camera that sees a BEV cell contributes its 4 bilinear taps of the cell's pixel, scaled by
    the camera's merge weight; pixels beyond the feature map's outer cell centres read the border
    cells, as ``grid_sample(..., padding_mode="border", align_corners=True)`` does.
    """
    h, w = feature_shape
    grid = feature_grid(ipm, stride, feature_shape).astype(np.float64)  # (C, H, W, 2) in [-1, 1]
    weight = merge_weights(ipm, merge).astype(np.float64)  # (C, H, W)
    c, hb, wb = weight.shape
    gx = np.clip((grid[..., 0] + 1.0) / 2.0 * (w - 1), 0.0, w - 1)
    gy = np.clip((grid[..., 1] + 1.0) / 2.0 * (h - 1), 0.0, h - 1)
    x0 = np.minimum(np.floor(gx), w - 2)
    y0 = np.minimum(np.floor(gy), h - 2)
    fx, fy = gx - x0, gy - y0
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    cell = np.broadcast_to(np.arange(hb * wb).reshape(hb, wb), (c, hb, wb))
    camera = np.arange(c).reshape(c, 1, 1) * (h * w)
    rows, cols, vals = [], [], []
    for dy, dx, tap in ((0, 0, (1 - fy) * (1 - fx)), (0, 1, (1 - fy) * fx), (1, 0, fy * (1 - fx)), (1, 1, fy * fx)):
        v = tap * weight
        keep = v != 0.0
        rows.append(cell[keep])
        cols.append((camera + (y0 + dy) * w + (x0 + dx))[keep])
        vals.append(v[keep])
    matrix = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                           shape=(hb * wb, c * h * w))
    return matrix.tocsr().astype(np.float32)  # duplicates (none expected) are summed


def grid_sample_reference(features: Tensor, ipm: IPMGrid, stride: int, merge: str = "mean") -> Tensor:
    """The definition :class:`IPMSampler` computes: ``(B, C, F, h, w)`` -> ``(B, F, H, W)`` by one
    ``grid_sample`` per camera and the weighted sum (slower; for tests and for reading)."""
    b, c, f, h, w = features.shape
    grid = torch.from_numpy(feature_grid(ipm, stride, (h, w))).to(features)
    weight = torch.from_numpy(merge_weights(ipm, merge)).to(features)
    hb, wb = grid.shape[1:3]
    out = features.new_zeros(b, f, hb, wb)
    for k in range(c):
        sampled = F.grid_sample(features[:, k], grid[k].unsqueeze(0).expand(b, hb, wb, 2), mode="bilinear",
                                padding_mode="border", align_corners=True)
        out = out + sampled * weight[k]
    return out


def _csr_buffers(matrix: sp.csr_matrix) -> tuple[Tensor, Tensor, Tensor]:
    """``(crow_indices, col_indices, values)`` int64 / int64 / float32 tensors of a CSR matrix."""
    return (torch.from_numpy(matrix.indptr.astype(np.int64)), torch.from_numpy(matrix.indices.astype(np.int64)),
            torch.from_numpy(matrix.data.astype(np.float32)))


def csr_tensor(crow: Tensor, col: Tensor, val: Tensor, shape: tuple[int, int]) -> Tensor:
    """A sparse CSR tensor of ``shape`` viewing the buffers (their invariants hold by construction, unchecked)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Sparse CSR tensor support is in beta")
        return torch.sparse_csr_tensor(crow, col, val, shape, check_invariants=False)


class _SparseRows(torch.autograd.Function):
    """``Y = (M · Xᵀ)ᵀ`` for a fixed sparse ``M`` ``(n, m)`` and dense ``X`` ``(r, m)``; ``dX = (Mᵀ · dYᵀ)ᵀ``."""

    @staticmethod
    def forward(ctx, x: Tensor, matrix: Tensor, matrix_t: Tensor) -> Tensor:  # noqa: D102
        ctx.matrix_t = matrix_t
        return (matrix @ x.t()).t().contiguous()

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor, None, None]:  # noqa: D102
        return (ctx.matrix_t @ grad.t()).t(), None, None


class IPMSampler(nn.Module):
    """Per-camera feature maps -> one BEV feature map (see the module docstring).

    Args:
        ipm: the rig's IPM grid on the model's BEV extent, or one grid per sampling height (the same rig
            and extent).
        stride: image pixels per feature cell.
        feature_shape: ``(h, w)`` of every camera's feature map.
        merge: ``"mean"`` or ``"best"``.
    """

    def __init__(self, ipm: IPMGrid | Sequence[IPMGrid], stride: int, feature_shape: tuple[int, int],
                 merge: str = "mean") -> None:
        super().__init__()
        grids = [ipm] if isinstance(ipm, IPMGrid) else list(ipm)
        if not grids or len({(g.names, tuple(g.shape)) for g in grids}) != 1:
            raise ValueError("the IPM grids of the planes must be one or more of the same rig and BEV extent")
        self.feature_shape = tuple(feature_shape)
        self.cameras = len(grids[0].names)
        self.bev_shape = tuple(grids[0].shape)
        self.planes = len(grids)
        # (C, H_bev, W_bev) merge weights of the first plane, for reading (the matrix holds them all)
        self.register_buffer("weight", torch.from_numpy(merge_weights(grids[0], merge)), persistent=False)
        matrix = sp.vstack([bilinear_matrix(g, stride, feature_shape, merge) for g in grids]).tocsr()
        for name, m in (("m", matrix), ("mt", matrix.T.tocsr())):
            crow, col, val = _csr_buffers(m)
            self.register_buffer(f"{name}_crow", crow, persistent=False)
            self.register_buffer(f"{name}_col", col, persistent=False)
            self.register_buffer(f"{name}_val", val, persistent=False)

    @property
    def num_cameras(self) -> int:
        return self.cameras

    def _matrices(self) -> tuple[Tensor, Tensor]:
        """The sampling matrix and its transpose as sparse CSR tensors (views of the buffers)."""
        cells = self.planes * self.bev_shape[0] * self.bev_shape[1]
        taps = self.cameras * self.feature_shape[0] * self.feature_shape[1]
        return (csr_tensor(self.m_crow, self.m_col, self.m_val, (cells, taps)),
                csr_tensor(self.mt_crow, self.mt_col, self.mt_val, (taps, cells)))

    def forward(self, features: Tensor) -> Tensor:
        """``(B, C, F, h, w)`` camera features -> ``(B, F · Z, H_bev, W_bev)`` BEV features (``Z`` planes; feature
        ``f`` of plane ``z`` at channel ``f · Z + z``)."""
        b, c, f, h, w = features.shape
        if c != self.num_cameras or (h, w) != self.feature_shape:
            raise ValueError(f"expected features of {self.num_cameras} cameras at {self.feature_shape}, "
                             f"got {c} at {(h, w)}")
        x = features.permute(0, 2, 1, 3, 4).reshape(b * f, c * h * w).to(self.m_val.dtype)
        y = _SparseRows.apply(x, *self._matrices())  # (B * F, H_bev * W_bev)
        return y.view(b, f * self.planes, *self.bev_shape)
