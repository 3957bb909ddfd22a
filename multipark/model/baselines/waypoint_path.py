"""Waypoint paths of the baselines ↔ the gear-segment chunks of the plan contract.

Baselines that predict a path as waypoints (ParkingE2E's coordinate tokens, ParkingMLP's
regressed points) are supervised with one path per sample built from the GT segments, and
their predictions are converted back to gear segments so that they offer the output of
:meth:`MultiPark.generate` (``rollout_paths`` and validation read chunks):

- :func:`gt_path`: the GT segments' waypoints concatenated into one path from the start and
  subsampled to a fixed number of points, allocated to the segments in proportion to their
  lengths (each segment keeps at least one point, so every cusp is a path point), at equal arc
  length along each segment's curve (:func:`_on_curve`), headings interpolated;
- :func:`points_to_chunks`: the adapter. The path (the start prepended) is split where the
  motion direction reverses (consecutive displacements with a negative dot product); the
  first segment's gear is the sign of its first displacement along the start heading, later
  ones alternate; segments beyond ``N_s`` are dropped. All segments are then fitted jointly
  with curvature chunks bounded by ``kappa_max`` (:func:`~multipark.model.baselines.path_fit.fit_chunks`):
  a chain from the exact start pose, each chunk from the previous one's end, so the result is
  kinematically valid by construction (curvature within ``1 / R_min``, joined segments
  alternating gears, motion along the heading, the gear changes as cusps) and passes through
  the points as closely as that allows, final point and cusps weighted most. Headings are
  the method's where it predicts them (ParkingMLP's ``yaw``), else those of the fitted curve;
- :func:`chunk_output`: chunks of ``B x K`` paths -> the ``generate`` tensors, each chunk
  integrated from the previous one's end, each piece in ``SUBSTEPS`` RK2 steps as the fit
  integrates it (segments after the last collapse onto the end pose).

Fed the expert's own paths as a waypoint method emits them (:func:`gt_path`, 30 points), the
adapter returns paths that pass the validity checks and succeed in all of the 100 validation
scenes of ``runs/data/val`` (seed 1000) and 126 training scenes; the former adapter (headings
from the motion direction, no curvature bound, points on the chords) in 10 and 23: it failed the
curvature check at most segment starts. ``tests/test_waypoint_adapter.py`` checks it on fewer.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from multipark.geometry.integrate import integrate_chunk_torch
from multipark.model.baselines.path_fit import SUBSTEPS, fit_chunks
from multipark.model.config import ModelConfig
from multipark.model.pose_ops import wrap

Chunk = tuple[int, float, np.ndarray]  # (gear, ds, kappa (N_p,))
MIN_STEP = 1e-3  # consecutive points closer than this [m] are merged by the adapter


def _allocate(lengths: np.ndarray, n: int) -> np.ndarray:
    """``n`` points over segments in proportion to their lengths, at least one each."""
    total = max(float(lengths.sum()), 1e-9)
    alloc = np.maximum(1, np.round(n * lengths / total).astype(int))
    while alloc.sum() > n and alloc.max() > 1:
        alloc[np.argmax(alloc)] -= 1
    while alloc.sum() < n:
        alloc[np.argmax(lengths / alloc)] += 1
    return alloc


def _on_curve(seg: np.ndarray, gear: int, m: int) -> np.ndarray:
    """``m + 1`` poses at equal arc-length fractions of a GT segment's ``(N_p + 1, 3)`` waypoints.

    Positions between two waypoints follow the cubic Hermite curve whose end tangents are the
    waypoints' headings (gear-signed, as long as the chord), so the points lie on the curved path,
    not on its chords (a chord of 0.8 m on a 4.4 m radius misses the arc by 1.8 cm, which turns the
    direction between neighbouring points by 2 to 3 degrees); headings are interpolated linearly.
    The segment's end points are kept exact.
    """
    n_p = len(seg) - 1
    s = np.linspace(0.0, 1.0, m + 1) * n_p
    i = np.minimum(s.astype(int), n_p - 1)
    t = (s - i)[:, None]
    p0, p1 = seg[i, :2], seg[i + 1, :2]
    h = np.linalg.norm(p1 - p0, axis=1, keepdims=True)
    m0 = gear * h * np.stack([np.cos(seg[i, 2]), np.sin(seg[i, 2])], axis=1)
    m1 = gear * h * np.stack([np.cos(seg[i + 1, 2]), np.sin(seg[i + 1, 2])], axis=1)
    xy = ((2 * t ** 3 - 3 * t ** 2 + 1) * p0 + (t ** 3 - 2 * t ** 2 + t) * m0 + (-2 * t ** 3 + 3 * t ** 2) * p1
          + (t ** 3 - t ** 2) * m1)
    yaw = seg[i, 2] + t[:, 0] * (seg[i + 1, 2] - seg[i, 2])
    out = np.concatenate([xy, yaw[:, None]], axis=1)
    out[0], out[-1] = seg[0], seg[-1]
    return out


def gt_path(batch: dict[str, Tensor], n_points: int) -> Tensor:
    """The GT path of each sample as ``n_points`` poses after the start.

    Args:
        batch: with ``gt_gear`` ``(B, N_s)`` and ``gt_waypoints`` ``(B, N_s, N_p + 1, 3)``.
        n_points: ``P``; a path with more segments than ``P`` keeps its first ``P`` segments.

    Returns:
        ``(B, P + 1, 3)`` poses (x, y, unwrapped yaw), the start first.
    """
    gear = batch["gt_gear"].cpu().numpy()
    wps = batch["gt_waypoints"].double().cpu().numpy()
    out = np.zeros((gear.shape[0], n_points + 1, 3))
    for b in range(gear.shape[0]):
        real = [j for j in range(gear.shape[1]) if gear[b, j] != 0][:n_points]
        if not real:
            continue
        segs = [wps[b, j] for j in real]
        lengths = np.array([np.linalg.norm(np.diff(s[:, :2], axis=0), axis=1).sum() for s in segs])
        parts = [segs[0][:1]]
        for j, seg, m in zip(real, segs, _allocate(lengths, n_points)):
            parts.append(_on_curve(seg, int(gear[b, j]), int(m))[1:])
        path = np.concatenate(parts)
        path[:, 2] = np.unwrap(path[:, 2])
        out[b] = path
    return torch.as_tensor(out, dtype=batch["gt_waypoints"].dtype, device=batch["gt_waypoints"].device)


def points_to_chunks(points: np.ndarray, n_segments: int, n_pieces: int, kappa_max: float = ModelConfig.kappa_max,
                     yaw: np.ndarray | None = None) -> list[Chunk]:
    """The adapter (module docstring): waypoints after the start -> gear-segment chunks.

    Args:
        points: ``(N, 2)`` ego-frame positions after the start ``(0, 0, 0)``.
        n_segments, n_pieces: ``N_s`` and ``N_p``.
        kappa_max: the curvature bound [1/m] (``ModelConfig.kappa_max``, the vehicle's ``1 / R_min``).
        yaw: ``(N,)`` the method's headings [rad] of the points, or ``None`` (headings from the fit).

    Returns:
        Up to ``N_s`` chunks, gears alternating, ``|κ| <= kappa_max``; empty when the path does not move.

    Raises:
        ValueError: points not ``(N, 2)`` or not finite, ``yaw`` not ``(N,)`` or not finite.
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or not np.isfinite(pts).all():
        raise ValueError(f"points must be finite (N, 2) positions, got shape {pts.shape}")
    if yaw is not None:
        yaw = np.asarray(yaw, dtype=float)
        if yaw.shape != (len(pts),) or not np.isfinite(yaw).all():
            raise ValueError(f"yaw must be {len(pts)} finite headings, got shape {yaw.shape}")
        yaw = np.concatenate([[0.0], yaw])
    pts = np.concatenate([np.zeros((1, 2)), pts])
    keep = [0]
    for i in range(1, len(pts)):
        if np.linalg.norm(pts[i] - pts[keep[-1]]) > MIN_STEP:
            keep.append(i)
    pts = pts[keep]
    if len(pts) < 2:
        return []
    d = np.diff(pts, axis=0)
    cusps = [i + 1 for i in range(len(d) - 1) if float(d[i] @ d[i + 1]) < 0.0]
    bounds = ([0] + cusps + [len(pts) - 1])[:n_segments + 1]
    gear = 1 if d[0, 0] >= 0.0 else -1
    gears = [gear * (-1) ** k for k in range(len(bounds) - 1)]
    segments = [pts[a:b + 1] for a, b in zip(bounds[:-1], bounds[1:])]
    yaws = None if yaw is None else [yaw[keep][a + 1:b + 1] for a, b in zip(bounds[:-1], bounds[1:])]
    fits = fit_chunks(segments, gears, n_pieces, kappa_max, yaws)
    return [(g, ds, kappa) for g, (ds, kappa) in zip(gears, fits)]


def chunk_output(chunks: list[list[list[Chunk]]], config: ModelConfig, like: Tensor) -> dict[str, Tensor]:
    """Chunks of ``B x K`` paths -> the :meth:`MultiPark.generate` tensors (but ``score`` / ``log_score``).

    Returns:
        ``gear`` ``(B, K, N_s)`` int64, ``ds`` ``(B, K, N_s)``, ``kappa`` ``(B, K, N_s, N_p)``,
        ``waypoints`` ``(B, K, N_s, N_p + 1, 3)``, ``segment_mask`` ``(B, K, N_s)``,
        ``num_segments`` ``(B, K)``, ``final_pose`` ``(B, K, 3)`` (yaw wrapped), on ``like``'s device and dtype.
    """
    b, k, ns, n_p = len(chunks), len(chunks[0]), config.n_segments, config.n_pieces
    gear = np.zeros((b, k, ns), dtype=np.int64)
    ds = np.zeros((b, k, ns))
    kappa = np.zeros((b, k, ns, n_p))
    for i, row in enumerate(chunks):
        for j, path in enumerate(row):
            for s, (g, d, kap) in enumerate(path[:ns]):
                gear[i, j, s], ds[i, j, s], kappa[i, j, s] = g, d, kap
    gear_t = torch.as_tensor(gear, device=like.device)
    ds_t = torch.as_tensor(ds, dtype=like.dtype, device=like.device)
    kappa_t = torch.as_tensor(kappa, dtype=like.dtype, device=like.device)
    mask = gear_t != 0
    start = like.new_zeros(b, k, 3)
    wps = []
    for s in range(ns):
        g = torch.where(mask[..., s], gear_t[..., s], torch.ones_like(gear_t[..., s])).to(like.dtype)
        fine = kappa_t[..., s, :].repeat_interleave(SUBSTEPS, dim=-1)  # each piece in SUBSTEPS steps, as fitted
        wp = integrate_chunk_torch(start, ds_t[..., s] / SUBSTEPS, fine, g)[..., ::SUBSTEPS, :]
        wp = torch.where(mask[..., s, None, None], wp, start.unsqueeze(-2).expand_as(wp))
        wps.append(wp)
        start = wp[..., -1, :]
    final = torch.cat([start[..., :2], wrap(start[..., 2:])], dim=-1)
    return {"gear": gear_t, "ds": ds_t, "kappa": kappa_t, "waypoints": torch.stack(wps, dim=2),
            "segment_mask": mask, "num_segments": mask.sum(-1), "final_pose": final}
