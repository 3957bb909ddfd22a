"""Gear segments ↔ curvature chunks ``{Δs, κ_1 … κ_Np}`` (paper Eq. 3).

A gear segment given as poses is resampled at ``N_p + 1`` points of equal arc length; the
chunk's ``Δs`` is the segment length over ``N_p`` and ``κ_l`` the heading change over piece
``l`` divided by its signed length ``g·Δs``, so integrating the chunk with RK2
(:func:`multipark.geometry.integrate_chunk`) reproduces the headings exactly and the positions
to within the piecewise-constant-curvature approximation.
"""

from __future__ import annotations

import numpy as np

from multipark.geometry.integrate import integrate_chunk
from multipark.geometry.se2 import wrap_angle


def resample_segment(poses: np.ndarray, n: int) -> np.ndarray:
    """Resample a segment at ``n + 1`` points of equal arc length (end points kept exact).

    Args:
        poses: ``(N, 3)`` poses along one gear segment, ``N >= 2``.
        n: number of pieces.

    Returns:
        ``(n + 1, 3)`` poses; yaw unwrapped along the segment.
    """
    poses = np.asarray(poses, dtype=float)
    yaw = np.unwrap(poses[:, 2])
    d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1))])
    s = np.linspace(0.0, d[-1], n + 1)
    out = np.stack([np.interp(s, d, poses[:, 0]), np.interp(s, d, poses[:, 1]), np.interp(s, d, yaw)], axis=1)
    out[0], out[-1] = poses[0], poses[-1]
    out[0, 2], out[-1, 2] = yaw[0], yaw[-1]
    return out


def segment_to_chunk(poses: np.ndarray, gear: int, n: int) -> tuple[float, np.ndarray, np.ndarray]:
    """Fit a curvature chunk to a gear segment.

    Args:
        poses: ``(N, 3)`` poses of the segment.
        gear: +1 or -1.
        n: number of pieces ``N_p``.

    Returns:
        ``(ds, kappa, waypoints)``: piece length [m], ``(n,)`` curvatures [1/m], and the
        ``(n + 1, 3)`` resampled waypoints the chunk approximates.
    """
    way = resample_segment(poses, n)
    length = float(np.linalg.norm(np.diff(way[:, :2], axis=0), axis=1).sum())
    ds = max(length / n, 1e-6)
    kappa = np.diff(way[:, 2]) / (gear * ds)
    return ds, kappa, way


def chunk_to_poses(start: np.ndarray, ds: float, kappa: np.ndarray, gear: int, max_step: float = 0.25) -> np.ndarray:
    """Integrate a chunk densely: each piece split into equal sub-steps of at most ``max_step``.

    Args:
        start: ``(3,)`` start pose.
        ds: piece length.
        kappa: ``(Np,)`` curvatures.
        gear: +1 or -1.

    Returns:
        ``(Np * m + 1, 3)`` poses (``m`` sub-steps per piece), yaw wrapped.
    """
    m = max(1, int(np.ceil(ds / max_step - 1e-9)))
    poses = integrate_chunk(start, ds / m, np.repeat(np.asarray(kappa, dtype=float), m), gear)
    poses[:, 2] = wrap_angle(poses[:, 2])
    return poses


def chunks_to_poses(start: np.ndarray, ds: np.ndarray, kappa: np.ndarray, gear: np.ndarray,
                    max_step: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """:func:`chunk_to_poses` of ``n`` chunks at once, as one padded array.

    Chunk ``i`` is split into ``m_i`` sub-steps per piece as :func:`chunk_to_poses` splits it;
    its pieces are integrated in the same order, so its poses are the same numbers.

    Args:
        start: ``(n, 3)`` start poses.
        ds: ``(n,)`` piece lengths.
        kappa: ``(n, Np)`` curvatures.
        gear: ``(n,)`` +1 or -1.

    Returns:
        ``poses`` ``(n, Np * M + 1, 3)`` (``M`` the largest ``m_i``; yaw wrapped), whose first
        ``sizes[i]`` rows are chunk ``i``'s (the rest, padding, run on straight), and ``sizes``
        ``(n,)`` = ``Np * m_i + 1``.
    """
    start = np.asarray(start, dtype=float).reshape(-1, 3)
    ds = np.asarray(ds, dtype=float).reshape(-1)
    kappa = np.asarray(kappa, dtype=float)
    n_p = kappa.shape[-1]
    kappa = kappa.reshape(len(ds), n_p)
    m = np.maximum(1, np.ceil(ds / max_step - 1e-9)).astype(np.int64)  # sub-steps per piece
    piece = np.arange(n_p * int(m.max(initial=1)))[None, :] // m[:, None]  # (n, Np * M) piece of each sub-step
    sub = np.where(piece < n_p, np.take_along_axis(kappa, np.minimum(piece, n_p - 1), axis=1), 0.0)
    poses = integrate_chunk(start, ds / m, sub, np.broadcast_to(np.asarray(gear), ds.shape))
    poses[..., 2] = wrap_angle(poses[..., 2])
    return poses, n_p * m + 1
