"""Waypoint paths of the baselines ↔ the gear-segment chunks of the plan contract.

Baselines that predict a path as waypoints (ParkingE2E's coordinate tokens, ParkingMLP's
regressed points) are supervised with one path per sample built from the GT segments, and
their predictions are converted back to gear segments so that they offer the output of
:meth:`MultiPark.generate` (``rollout_paths`` and validation read chunks):

- :func:`gt_path`: the GT segments' waypoints concatenated into one path from the start and
  subsampled to a fixed number of points, allocated to the segments in proportion to their
  lengths (each segment keeps at least one point, so every cusp is a path point);
- :func:`points_to_chunks`: the adapter. The path (the start prepended) is split where the
  motion direction reverses (consecutive displacements with a negative dot product); the
  first segment's gear is the sign of its first displacement along the start heading, later
  ones alternate. Headings come from the motion direction (``+π`` when reversing; the start
  heading is exact, each later segment starts with the previous one's end heading); each
  segment is resampled and fitted with a curvature chunk
  (:func:`multipark.data.chunks.segment_to_chunk`); segments beyond ``N_s`` are dropped;
- :func:`chunk_output`: chunks of ``B x K`` paths -> the ``generate`` tensors, each chunk
  integrated from the previous one's end (segments after the last collapse onto the end pose).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

from multipark.data.chunks import resample_segment, segment_to_chunk
from multipark.geometry.integrate import integrate_chunk_torch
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
        segs = [wps[b, j] for j in range(gear.shape[1]) if gear[b, j] != 0][:n_points]
        if not segs:
            continue
        lengths = np.array([np.linalg.norm(np.diff(s[:, :2], axis=0), axis=1).sum() for s in segs])
        parts = [segs[0][:1]]
        for seg, m in zip(segs, _allocate(lengths, n_points)):
            parts.append(resample_segment(seg, int(m))[1:])
        path = np.concatenate(parts)
        path[:, 2] = np.unwrap(path[:, 2])
        out[b] = path
    return torch.as_tensor(out, dtype=batch["gt_waypoints"].dtype, device=batch["gt_waypoints"].device)


def _circular_mean(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(a) + np.sin(b), np.cos(a) + np.cos(b))


def points_to_chunks(points: np.ndarray, n_segments: int, n_pieces: int) -> list[Chunk]:
    """The adapter (module docstring): waypoints after the start -> gear-segment chunks.

    Args:
        points: ``(N, 2)`` ego-frame positions after the start ``(0, 0, 0)``.
        n_segments, n_pieces: ``N_s`` and ``N_p``.

    Returns:
        Up to ``N_s`` chunks, gears alternating; empty when the path does not move.
    """
    pts = np.concatenate([np.zeros((1, 2)), np.asarray(points, dtype=float).reshape(-1, 2)])
    keep = [0]
    for i in range(1, len(pts)):
        if np.linalg.norm(pts[i] - pts[keep[-1]]) > MIN_STEP:
            keep.append(i)
    pts = pts[keep]
    if len(pts) < 2:
        return []
    d = np.diff(pts, axis=0)
    cusps = [i + 1 for i in range(len(d) - 1) if float(d[i] @ d[i + 1]) < 0.0]
    bounds = [0] + cusps + [len(pts) - 1]
    gear = 1 if d[0, 0] >= 0.0 else -1
    yaw_start = 0.0
    chunks: list[Chunk] = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        if len(chunks) == n_segments:
            break
        seg = pts[a:b + 1]
        steps = np.diff(seg, axis=0)
        edge = np.arctan2(steps[:, 1], steps[:, 0]) + (0.0 if gear > 0 else math.pi)
        yaw = np.concatenate([[yaw_start], _circular_mean(edge[:-1], edge[1:]), edge[-1:]])
        ds, kappa, way = segment_to_chunk(np.concatenate([seg, yaw[:, None]], axis=1), gear, n_pieces)
        chunks.append((gear, ds, kappa))
        yaw_start = float(way[-1, 2])
        gear = -gear
    return chunks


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
        wp = integrate_chunk_torch(start, ds_t[..., s], kappa_t[..., s, :], g)
        wp = torch.where(mask[..., s, None, None], wp, start.unsqueeze(-2).expand_as(wp))
        wps.append(wp)
        start = wp[..., -1, :]
    final = torch.cat([start[..., :2], wrap(start[..., 2:])], dim=-1)
    return {"gear": gear_t, "ds": ds_t, "kappa": kappa_t, "waypoints": torch.stack(wps, dim=2),
            "segment_mask": mask, "num_segments": mask.sum(-1), "final_pose": final}
