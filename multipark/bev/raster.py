"""Vectorised rasterisation: polygon fills, outlines, signed distance fields, bilinear lookup.

Conventions (see :mod:`multipark.bev.grid` for the grid layouts):

- **Fill**: a cell is set when its *centre* lies inside the polygon, even-odd rule, so any
  simple (or self-intersecting) ring works; several polygons are united. The fill is a
  scanline pass over all edges of all polygons at once (no loop over pixels or polygons).
- **Outline**: each edge of a closed ring is drawn as a rectangle of the line width, extended
  by half the width past both ends (square caps, so corners close); the width is never below
  one cell, so every edge leaves a connected trace.
- **Touch**: :func:`touch_polygons` is the conservative fill (centre fill, one-cell outlines
  and vertex cells) for collision maps, where an obstacle thinner than a cell must not vanish.
- **ESDF**: signed distance in metres from ``scipy.ndimage.distance_transform_edt``; positive
  in free cells (distance to the nearest occupied cell), negative in occupied cells (minus the
  distance to the nearest free cell). Distances run between cell centres less half a cell,
  so the zero level sits on the boundary between occupied and free cells.
- :func:`render_bev` gives the model's ego-frame rasters of a scene (DESIGN.md §1).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
from scipy.ndimage import distance_transform_edt

from multipark.bev.config import BEVConfig
from multipark.bev.grid import Grid
from multipark.scenes.model import Scene

PSD_LINE_WIDTH = 0.15  # width of a drawn slot marking [m]


class BEVExtentWarning(UserWarning):
    """The target slot reaches outside the BEV extent (the target pose is still an input)."""


# ---------------------------------------------------------------------------- polygons
def _rings_to_pixels(grid: Grid, polygons: Sequence[np.ndarray], local: bool) -> tuple[np.ndarray, np.ndarray]:
    """All vertices in pixel coordinates ``(V, 2)`` and each ring's vertex count ``(P,)``."""
    rings = [np.asarray(p, dtype=float).reshape(-1, 2) for p in polygons]
    rings = [r for r in rings if len(r) >= 2]
    if not rings:
        return np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
    verts = np.concatenate(rings)
    ij = grid.local_to_pixel(verts) if local else grid.world_to_pixel(verts)
    return ij, np.array([len(r) for r in rings], dtype=np.int64)


def _fill_pixel_rings(ij: np.ndarray, sizes: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Union of the even-odd fills of rings given in pixel coordinates.

    Args:
        ij: ``(V, 2)`` vertices ``(i, j)`` of all rings, ring after ring.
        sizes: ``(P,)`` vertices per ring.
        shape: ``(H, W)``.

    Returns:
        ``(H, W)`` bool: cells whose centre is inside at least one ring.
    """
    h, w = shape
    out_len = h * (w + 1)
    if len(sizes) == 0:
        return np.zeros(shape, dtype=bool)
    starts = np.cumsum(sizes) - sizes
    nxt = np.arange(len(ij)) + 1
    nxt[starts + sizes - 1] = starts
    ring = np.repeat(np.arange(len(sizes)), sizes)
    r0, c0 = ij[:, 0], ij[:, 1]
    r1, c1 = ij[nxt, 0], ij[nxt, 1]
    # An edge crosses row centre i when min(r0, r1) <= i < max(r0, r1) (half-open: every
    # closed ring then crosses each row an even number of times).
    first = np.clip(np.ceil(np.minimum(r0, r1)), 0, h).astype(np.int64)
    stop = np.clip(np.ceil(np.maximum(r0, r1)), 0, h).astype(np.int64)
    count = stop - first
    total = int(count.sum())
    if total == 0:
        return np.zeros(shape, dtype=bool)
    edge = np.repeat(np.arange(len(ij)), count)
    row = first[edge] + (np.arange(total) - np.repeat(np.cumsum(count) - count, count))
    t = c0[edge] + (row - r0[edge]) * (c1[edge] - c0[edge]) / (r1[edge] - r0[edge])
    order = np.lexsort((t, row, ring[edge]))
    t, row = t[order], row[order]
    # Consecutive crossings of one ring on one row bound an inside span: the cell centres c
    # with t0 < c <= t1.
    lo = np.clip(np.floor(t[0::2]) + 1, 0, w).astype(np.int64)
    hi = np.clip(np.floor(t[1::2]) + 1, 0, w).astype(np.int64)
    base = row[0::2] * (w + 1)
    acc = np.bincount(base + lo, minlength=out_len) - np.bincount(base + hi, minlength=out_len)
    return np.cumsum(acc.reshape(h, w + 1), axis=1)[:, :w] > 0


def fill_polygons(grid: Grid, polygons: Sequence[np.ndarray], local: bool = False) -> np.ndarray:
    """Cells whose centre lies inside any of the polygons (even-odd rule per polygon).

    Args:
        grid: the raster.
        polygons: rings ``(K, 2)``, world coordinates (grid-frame coordinates when ``local``).

    Returns:
        ``(H, W)`` bool.
    """
    ij, sizes = _rings_to_pixels(grid, polygons, local)
    return _fill_pixel_rings(ij, sizes, grid.shape)


def draw_outlines(grid: Grid, polygons: Sequence[np.ndarray], width: float, local: bool = False) -> np.ndarray:
    """Closed outlines of the polygons drawn with a line ``width`` (at least one cell).

    Args:
        grid: the raster.
        polygons: rings ``(K, 2)``, world coordinates (grid-frame coordinates when ``local``).
        width: line width [m].

    Returns:
        ``(H, W)`` bool.
    """
    ij, sizes = _rings_to_pixels(grid, polygons, local)
    if len(sizes) == 0:
        return np.zeros(grid.shape, dtype=bool)
    starts = np.cumsum(sizes) - sizes
    nxt = np.arange(len(ij)) + 1
    nxt[starts + sizes - 1] = starts
    a, b = ij, ij[nxt]
    d = b - a
    length = np.linalg.norm(d, axis=1, keepdims=True)
    d = np.where(length > 1e-12, d / np.maximum(length, 1e-12), np.array([1.0, 0.0]))
    n = np.stack([-d[:, 1], d[:, 0]], axis=1)
    half = 0.5 * max(width / grid.resolution, 1.0)
    a, b = a - half * d, b + half * d
    quads = np.stack([a + half * n, b + half * n, b - half * n, a - half * n], axis=1)
    return _fill_pixel_rings(quads.reshape(-1, 2), np.full(len(quads), 4, dtype=np.int64), grid.shape)


def touch_polygons(grid: Grid, polygons: Sequence[np.ndarray], local: bool = False) -> np.ndarray:
    """A conservative fill: every cell the polygons reach, however thin or small they are.

    The union of the centre fill, the outlines drawn one cell wide and the cells holding the
    vertices: each point of a polygon lies within about one cell of a marked cell centre.

    Args:
        grid: the raster.
        polygons: rings ``(K, 2)``, world coordinates (grid-frame coordinates when ``local``).

    Returns:
        ``(H, W)`` bool.
    """
    out = fill_polygons(grid, polygons, local) | draw_outlines(grid, polygons, grid.resolution, local)
    verts = [np.asarray(p, dtype=float).reshape(-1, 2) for p in polygons]
    if verts:
        cell, inside = grid.cell_of(np.concatenate(verts), local)
        out[cell[inside, 0], cell[inside, 1]] = True
    return out


def cover_polygons(grid: Grid, polygons: Sequence[np.ndarray], local: bool = False) -> np.ndarray:
    """Every cell that any part of a polygon touches (a superset: the occupancy a conservative
    perception stack reports).

    A cell that meets a polygon either lies inside it (its centre is, so the centre fill marks
    it) or holds a point of its outline, and then its centre is within half a cell diagonal of
    that outline: the outline drawn ``√2`` cells wide (plus a hair for centres on the border)
    marks it. Cells merely near a corner may be marked too, never fewer than those touched.

    Args:
        grid: the raster.
        polygons: rings ``(K, 2)``, world coordinates (grid-frame coordinates when ``local``).

    Returns:
        ``(H, W)`` bool.
    """
    width = (np.sqrt(2.0) + 1e-3) * grid.resolution
    return fill_polygons(grid, polygons, local) | draw_outlines(grid, polygons, width, local)


# ---------------------------------------------------------------------------- distance fields
def signed_distance(occupied: np.ndarray, resolution: float, outside: np.ndarray | None = None) -> np.ndarray:
    """Euclidean signed distance field of an occupancy raster.

    Args:
        occupied: ``(H, W)`` bool (or 0/1) occupancy.
        resolution: cell side [m].
        outside: ``distance_transform_edt(~occupied)`` (cells) when the caller has it.

    Returns:
        ``(H, W)`` float32 [m]: ``+(d_out - 0.5) * resolution`` in free cells, where ``d_out``
        is the centre distance (in cells) to the nearest occupied cell, and
        ``-(d_in - 0.5) * resolution`` in occupied cells. Without any occupied (free) cell the
        field is the raster diagonal (its negative) everywhere.
    """
    occ = np.asarray(occupied).astype(bool)
    diagonal = float(np.hypot(*occ.shape)) * resolution
    if not occ.any():
        return np.full(occ.shape, diagonal, dtype=np.float32)
    if occ.all():
        return np.full(occ.shape, -diagonal, dtype=np.float32)
    outside = distance_transform_edt(~occ) if outside is None else outside
    # The free cell nearest to an occupied cell always touches an occupied cell, so the
    # inside pass may treat far free cells as foreground: the transform is much faster when
    # few cells are background.
    inside = distance_transform_edt(occ | (outside > 1.5))
    return (np.where(occ, 0.5 - inside, outside - 0.5) * resolution).astype(np.float32)


def bilinear_pixels(values: np.ndarray, ij: np.ndarray) -> np.ndarray:
    """Bilinear interpolation of a raster at continuous pixel coordinates.

    Points off the raster take the value of the nearest border (edge replication).

    Args:
        values: ``(H, W)`` raster.
        ij: ``(..., 2)`` pixel coordinates ``(i, j)`` (cell centres at integers).

    Returns:
        ``(...)`` float64.
    """
    h, w = values.shape
    i = np.clip(ij[..., 0], 0.0, h - 1.0)
    j = np.clip(ij[..., 1], 0.0, w - 1.0)
    i0 = np.minimum(np.floor(i), max(h - 2, 0)).astype(np.int64)
    j0 = np.minimum(np.floor(j), max(w - 2, 0)).astype(np.int64)
    fi, fj = i - i0, j - j0
    i1, j1 = np.minimum(i0 + 1, h - 1), np.minimum(j0 + 1, w - 1)
    v = values.ravel()
    top = v[i0 * w + j0] * (1.0 - fj) + v[i0 * w + j1] * fj
    bottom = v[i1 * w + j0] * (1.0 - fj) + v[i1 * w + j1] * fj
    return top * (1.0 - fi) + bottom * fi


def bilinear(grid: Grid, values: np.ndarray, points, local: bool = False, fill: float | None = None) -> np.ndarray:
    """Bilinear lookup of a raster (e.g. an ESDF) at arbitrary points.

    Args:
        grid: the raster's geometry.
        values: ``(H, W)`` raster on ``grid``.
        points: ``(..., 2)`` world points (grid-frame points when ``local``).
        fill: value for points off the raster; ``None`` replicates the border.

    Returns:
        ``(...)`` float64.
    """
    ij = grid.local_to_pixel(points) if local else grid.world_to_pixel(points)
    out = bilinear_pixels(np.asarray(values), ij)
    if fill is not None:
        h, w = grid.shape
        off = (ij[..., 0] < -0.5) | (ij[..., 0] > h - 0.5) | (ij[..., 1] < -0.5) | (ij[..., 1] > w - 0.5)
        out = np.where(off, fill, out)
    return out


# ---------------------------------------------------------------------------- scene rasters
def obstacle_cells(grid: Grid, polygons: Sequence[np.ndarray], config: BEVConfig) -> np.ndarray:
    """The OCC cells of obstacle ``polygons`` (world frame) on ``grid``, filled as ``config.occ_fill`` says
    (:func:`fill_polygons` for ``"centre"``, :func:`cover_polygons` for ``"cover"``)."""
    fill = cover_polygons if config.occ_fill == "cover" else fill_polygons
    return fill(grid, polygons)


def render_bev(scene: Scene, pose=None, config: BEVConfig = BEVConfig(), with_esdf: bool = True,
               psd_width: float = PSD_LINE_WIDTH) -> dict[str, np.ndarray]:
    """The BEV rasters of a scene in the ego frame of ``pose`` (DESIGN.md §1).

    Args:
        scene: the scene (world frame).
        pose: ``(3,)`` ego pose; defaults to ``scene.start``.
        config: extent and resolution (layout ``"bev"``: row = x descending, col = y descending).
        with_esdf: also compute the obstacle ESDF.
        psd_width: width of the drawn slot markings [m].

    Returns:
        float32 ``(H, W)`` arrays: ``"occ"`` obstacle occupancy (0/1; ``config.occ_fill`` says which
        cells count: :func:`fill_polygons` or :func:`cover_polygons`), ``"psd"`` all slot
        outlines plus the target slot's outline (0/1), ``"target"`` the filled target slot
        (0/1) and, with ``with_esdf``, ``"esdf"`` the signed distance to obstacles [m].

    Warns:
        BEVExtentWarning: when part of the target slot lies outside the extent.
    """
    grid = Grid.ego(config, scene.start if pose is None else pose)
    target = np.asarray(scene.target.corners, dtype=float)
    if not np.all(config.contains(grid.world_to_local(target))):
        warnings.warn(f"scene {scene.id}: the target slot reaches outside the BEV extent "
                      f"x [{config.x_min}, {config.x_max}] m, y [{config.y_min}, {config.y_max}] m",
                      BEVExtentWarning, stacklevel=2)
    occ = obstacle_cells(grid, scene.obstacle_polygons(), config)
    psd = draw_outlines(grid, [s.corners for s in scene.slots] + [target], psd_width)
    out = {
        "occ": occ.astype(np.float32),
        "psd": psd.astype(np.float32),
        "target": fill_polygons(grid, [target]).astype(np.float32),
    }
    if with_esdf:
        out["esdf"] = signed_distance(occ, config.resolution)
    return out
