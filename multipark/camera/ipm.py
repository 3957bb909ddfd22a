"""Inverse perspective mapping: where each ground cell of the BEV grid lies in each camera's image.

For every cell centre of the BEV raster (:class:`multipark.bev.BEVConfig`, ego frame, layout
``"bev"``: row ``i`` along x from ``x_max`` down, column ``j`` along y from ``y_max`` down), taken
on the ground (z = 0), :func:`build_ipm` projects the point into every camera of the rig
(:func:`multipark.camera.projection.project`). The result, :class:`IPMGrid`, is fixed by the rig
and the BEV extent alone, so it is computed once:

- ``pixels[c, i, j]``: the pixel ``(u, v)`` of cell ``(i, j)`` in camera ``c``;
- ``valid[c, i, j]``: whether camera ``c`` sees that ground point;
- ``weights[c, i, j]``: the share of camera ``c`` in the stitched image: all of it to the camera that
  sees the cell closest to its optical axis (angle over half the field of view), none elsewhere;
- :meth:`IPMGrid.sampling_grid`: ``pixels`` normalised to ``[-1, 1]`` per camera, ready for
  ``torch.nn.functional.grid_sample(features (C, F, H_c, W_c), torch.from_numpy(grid))``, with
  cells a camera does not see placed outside ``[-1, 1]`` (``padding_mode="zeros"`` reads zeros there).

:func:`stitch` samples the cameras' images there: a bird's-eye RGB image on the BEV grid. The
mapping assumes a flat floor: what stands above it (cars, pillars) is smeared away from the camera.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from multipark.bev.config import BEVConfig
from multipark.bev.grid import Grid
from multipark.camera.projection import project, vehicle_to_camera
from multipark.camera.rig import Rig

OUTSIDE = -2.0  # sampling-grid value of a cell that a camera does not see (outside [-1, 1])


@dataclass(frozen=True)
class IPMGrid:
    """The rig's view of the BEV grid's ground cells (see the module docstring)."""

    names: tuple[str, ...]  # camera names, rig order
    image_shapes: tuple[tuple[int, int], ...]  # each camera's (height, width)
    pixels: np.ndarray  # (C, H, W, 2) float32 pixel (u, v) of each cell centre
    valid: np.ndarray  # (C, H, W) bool
    weights: np.ndarray  # (C, H, W) float32, summing to 1 over the cameras where any sees the cell, else 0

    @property
    def shape(self) -> tuple[int, int]:
        """The BEV grid's ``(H, W)``."""
        return self.valid.shape[1:]

    @property
    def covered(self) -> np.ndarray:
        """``(H, W)`` bool: the cells some camera sees."""
        return self.valid.any(axis=0)

    def sampling_grid(self, align_corners: bool = False) -> np.ndarray:
        """``(C, H, W, 2)`` float32 ``(x, y)`` in ``[-1, 1]`` for ``torch.nn.functional.grid_sample``.

        ``x`` runs along an image's width, ``y`` along its height, as ``grid_sample`` reads them;
        with ``align_corners=False`` (its default) −1 and 1 are the outer edges of the outer
        pixels, with ``True`` their centres. A cell the camera does not see is ``(OUTSIDE, OUTSIDE)``.
        """
        out = np.empty(self.pixels.shape, dtype=np.float32)
        for c, (h, w) in enumerate(self.image_shapes):
            size = np.array([w, h], dtype=np.float64)
            p = self.pixels[c].astype(np.float64)
            g = 2.0 * p / (size - 1.0) - 1.0 if align_corners else (2.0 * p + 1.0) / size - 1.0
            out[c] = np.where(self.valid[c][..., None], g, OUTSIDE)
        return out


def build_ipm(rig: Rig, config: BEVConfig = BEVConfig(), height: float = 0.0) -> IPMGrid:
    """The IPM grid of ``rig`` on the BEV raster of ``config`` (ego frame), its cell centres taken at ``height``
    above the floor [m] (0: the ground, as the module docstring says)."""
    grid = Grid.ego(config, (0.0, 0.0, 0.0))
    xy = grid.local_centres()  # (H, W, 2)
    h, w = xy.shape[:2]
    pts = np.concatenate([xy.reshape(-1, 2), np.full((h * w, 1), float(height))], axis=1)
    pixels, valid, score = [], [], []
    for cam in rig.cameras:
        uv, seen = project(cam, pts)
        pc = vehicle_to_camera(cam, pts)
        angle = np.arctan2(np.hypot(pc[:, 0], pc[:, 1]), pc[:, 2]) / cam.half_fov
        pixels.append(uv.reshape(h, w, 2))
        valid.append(seen.reshape(h, w))
        score.append(np.where(seen, angle, np.inf).reshape(h, w))
    valid_a = np.stack(valid)
    score_a = np.stack(score)
    best = np.argmin(score_a, axis=0)
    weights = (np.arange(len(rig.cameras))[:, None, None] == best[None]) & valid_a
    return IPMGrid(names=rig.names, image_shapes=tuple(c.shape for c in rig.cameras),
                   pixels=np.stack(pixels).astype(np.float32), valid=valid_a, weights=weights.astype(np.float32))


def sample_bilinear(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear samples of an ``(h, w, K)`` image at pixels ``(M, 2)`` ``(u, v)``, clamped at its border: ``(M, K)``."""
    h, w = image.shape[:2]
    u = np.clip(uv[:, 0], 0.0, w - 1.0)
    v = np.clip(uv[:, 1], 0.0, h - 1.0)
    u0 = np.minimum(np.floor(u).astype(np.int64), max(w - 2, 0))
    v0 = np.minimum(np.floor(v).astype(np.int64), max(h - 2, 0))
    u1, v1 = np.minimum(u0 + 1, w - 1), np.minimum(v0 + 1, h - 1)
    fu, fv = (u - u0)[:, None], (v - v0)[:, None]
    img = image.astype(np.float64)
    top = img[v0, u0] * (1.0 - fu) + img[v0, u1] * fu
    bottom = img[v1, u0] * (1.0 - fu) + img[v1, u1] * fu
    return top * (1.0 - fv) + bottom * fv


def stitch(images: Mapping[str, np.ndarray] | Sequence[np.ndarray], ipm: IPMGrid, fill: int = 0) -> np.ndarray:
    """The cameras' images mapped onto the BEV grid: a bird's-eye ``(H, W, 3)`` uint8 RGB image.

    Args:
        images: each camera's ``(H_c, W_c, 3)`` image, by name (as :meth:`Renderer.render` returns
            them) or in rig order.
        ipm: the rig's :func:`build_ipm`.
        fill: the value of cells that no camera sees.
    """
    imgs = [images[n] for n in ipm.names] if isinstance(images, Mapping) else list(images)
    if len(imgs) != len(ipm.names):
        raise ValueError(f"expected {len(ipm.names)} images, got {len(imgs)}")
    h, w = ipm.shape
    acc = np.zeros((h * w, 3))
    for c, img in enumerate(imgs):
        if tuple(img.shape[:2]) != ipm.image_shapes[c]:
            raise ValueError(f"image of camera {ipm.names[c]!r} is {img.shape[:2]}, expected {ipm.image_shapes[c]}")
        wc = ipm.weights[c].reshape(-1)
        sel = np.flatnonzero(wc > 0)
        if len(sel):
            acc[sel] += wc[sel, None] * sample_bilinear(img, ipm.pixels[c].reshape(-1, 2)[sel])
    out = np.where(ipm.covered.reshape(-1, 1), acc, float(fill))
    return np.clip(np.round(out), 0, 255).astype(np.uint8).reshape(h, w, 3)
