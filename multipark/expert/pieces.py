"""Paths made of constant-curvature pieces, the raw output of the search.

A piece is ``(signed length [m], curvature [1/m])``: a positive length drives forward, a
negative one backward; the curvature is ``dψ/ds`` along the signed arc length, so driving a
piece from pose ``p`` ends at ``exact_arc(p, length, curvature)``.
"""

from __future__ import annotations

import math

import numpy as np

from multipark.geometry.integrate import exact_arc

Piece = tuple[float, float]  # (signed length [m], curvature [1/m])


def merge_pieces(pieces: list[Piece], tol: float = 1e-9) -> list[Piece]:
    """Drop empty pieces and join consecutive ones of the same direction and curvature."""
    out: list[Piece] = []
    for length, kappa in pieces:
        if abs(length) < tol:
            continue
        if out and abs(out[-1][1] - kappa) < tol and (out[-1][0] > 0) == (length > 0):
            out[-1] = (out[-1][0] + length, kappa)
        else:
            out.append((float(length), float(kappa)))
    return out


def end_pose(start, pieces: list[Piece]) -> np.ndarray:
    """The pose reached from ``start`` ``(3,)`` by driving ``pieces``: ``(3,)``, yaw unwrapped."""
    pose = np.asarray(start, dtype=float).copy()
    for length, kappa in pieces:
        pose = exact_arc(pose, length, kappa)
    return pose


def sample_pieces(start, pieces: list[Piece], step: float) -> list[tuple[int, np.ndarray]]:
    """Sample pieces into gear segments.

    Consecutive pieces of one direction form one gear segment; each piece is sampled with
    equal spacing of at most ``step`` along its arc, its end points exact.

    Args:
        start: ``(3,)`` start pose.
        pieces: in driving order.
        step: largest spacing [m].

    Returns:
        ``[(gear, (N, 3) poses), ...]``; consecutive segments alternate gears and share their
        joint pose. Yaw is continuous (not wrapped) along the whole path.
    """
    pose = np.asarray(start, dtype=float).copy()
    segments: list[tuple[int, list[np.ndarray]]] = []
    for length, kappa in pieces:
        if abs(length) < 1e-12:
            continue
        gear = 1 if length > 0 else -1
        n = max(int(np.ceil(abs(length) / step - 1e-9)), 1)
        s = np.linspace(0.0, length, n + 1)[1:]
        poses = exact_arc(np.broadcast_to(pose, (n, 3)), s, np.full(n, kappa))
        if segments and segments[-1][0] == gear:
            segments[-1][1].append(poses)
        else:
            segments.append((gear, [pose[None, :], poses]))
        pose = poses[-1].copy()
    return [(g, np.concatenate(parts, axis=0)) for g, parts in segments]


def sample_poses(start, pieces: list[Piece], step: float) -> np.ndarray:
    """All poses of :func:`sample_pieces` in one ``(N, 3)`` array (joints once).

    The same poses as concatenating :func:`sample_pieces`' segments, computed in one vectorised
    arc evaluation (the search calls this for every shot it checks).
    """
    x, y, psi = (float(v) for v in np.asarray(start, dtype=float)[:3])
    rows = []  # (x, y, psi, length, kappa, n) per non-empty piece
    for length, kappa in pieces:
        if abs(length) < 1e-12:
            continue
        n = max(int(np.ceil(abs(length) / step - 1e-9)), 1)
        rows.append((x, y, psi, length, kappa, n))
        half = 0.5 * length * kappa
        chord = length * (math.sin(half) / half if abs(half) > 1e-12 else 1.0)
        x, y, psi = x + chord * math.cos(psi + half), y + chord * math.sin(psi + half), psi + 2.0 * half
    first = np.array([[float(v) for v in np.asarray(start, dtype=float)[:3]]])
    if not rows:
        return first
    table = np.asarray(rows, dtype=float)
    counts = table[:, 5].astype(int)
    idx = np.repeat(np.arange(len(rows)), counts)
    local = np.arange(len(idx)) - np.repeat(np.cumsum(counts) - counts, counts) + 1.0
    s = table[idx, 3] * local / table[idx, 5]
    return np.concatenate([first, exact_arc(table[idx, :3], s, table[idx, 4])], axis=0)


def split_gears(pieces: list[Piece]) -> list[list[Piece]]:
    """Group consecutive pieces of one driving direction (one gear segment each)."""
    groups: list[list[Piece]] = []
    for p in pieces:
        if abs(p[0]) < 1e-12:
            continue
        if groups and (groups[-1][-1][0] > 0) == (p[0] > 0):
            groups[-1].append(p)
        else:
            groups.append([p])
    return groups


def sample_equal(start, pieces: list[Piece], spacing: float) -> np.ndarray:
    """Sample one gear segment at exactly equal arc length along its arcs.

    Args:
        start: ``(3,)`` pose where the segment starts.
        pieces: pieces of one direction.
        spacing: largest spacing [m]; the actual one is ``length / ceil(length / spacing)``.

    Returns:
        ``(N + 1, 3)`` poses, the first being ``start``, the last the segment's end; yaw continuous.
    """
    start = np.asarray(start, dtype=float)
    lengths = np.array([abs(l) for l, _ in pieces])
    total = float(lengths.sum())
    n = max(int(np.ceil(total / spacing - 1e-9)), 1)
    s = np.linspace(0.0, total, n + 1)
    bounds = np.concatenate([[0.0], np.cumsum(lengths)])
    starts = [start]
    for length, kappa in pieces:
        starts.append(exact_arc(starts[-1], length, kappa))
    k = np.clip(np.searchsorted(bounds, s, side="right") - 1, 0, len(pieces) - 1)
    sign = np.array([1.0 if l > 0 else -1.0 for l, _ in pieces])
    kap = np.array([kp for _, kp in pieces])
    out = exact_arc(np.stack(starts[:-1])[k], sign[k] * (s - bounds[k]), kap[k])
    out[0] = start
    out[-1] = starts[-1]
    return out
