"""Per-gear-segment path smoothing (a QP solved with OSQP) and equal-arc-length resampling.

A gear segment of the raw search path is sampled at equal arc length and its waypoints are
moved to minimise

    w_smooth · Σ ‖p_{i-1} − 2 p_i + p_{i+1}‖²  +  w_deviation · Σ ‖p_i − r_i‖²

(bending plus deviation from the raw waypoints ``r_i``) subject to a box
``|p_i − r_i|_∞ ≤ b_i`` around each raw waypoint: the collision corridor, no wider than a share
of the footprint's clearance there. The first two and last two waypoints stay where they are,
so the gear shift points are exact and the headings there are kept. The result is resampled
at equal arc length, its headings taken from the geometry (the tangent, turned by π when
backing up), and accepted only when its curvature stays within ``curvature_limit / R_min``
and the collision checker finds it free; otherwise the raw segment is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
from scipy import sparse

from multipark.expert.clearance import ClearanceChecker
from multipark.geometry.se2 import wrap_angle


@dataclass(frozen=True)
class SmoothingConfig:
    """Weights and limits of the smoothing QP."""

    spacing: float = 0.25  # waypoint spacing of the QP and of the output [m] (≤ 0.5)
    w_smooth: float = 1.0  # weight of the squared second differences
    w_deviation: float = 0.02  # weight of the squared distance to the raw waypoints
    corridor: float = 0.3  # largest move of a waypoint along x or y [m]
    clearance_share: float = 0.4  # corridor at most this share of the footprint clearance there
    curvature_limit: float = 1.02  # accepted curvature, in units of 1/R_min (the metric allows 1.15)
    check_spacing: float = 0.1  # collision samples along the smoothed segment [m]
    min_waypoints: int = 7  # shorter segments are kept raw


def heading_from_geometry(points: np.ndarray, gear: int, yaw_first: float, yaw_last: float) -> np.ndarray:
    """Headings of a polyline driven in ``gear``, continuous from ``yaw_first``.

    Interior headings are the central-difference tangent (turned by π for ``gear == -1``);
    the end headings are ``yaw_first`` and ``yaw_last`` (kept exact, unwrapped to continue).

    Args:
        points: ``(N, 2)``, N ≥ 2.

    Returns:
        ``(N,)`` yaw.
    """
    n = len(points)
    yaw = np.empty(n)
    yaw[0] = yaw_first
    if n > 2:
        d = points[2:] - points[:-2]
        tang = np.arctan2(d[:, 1], d[:, 0]) + (np.pi if gear < 0 else 0.0)
        yaw[1:-1] = tang
    yaw[-1] = yaw_last
    return yaw[0] + np.concatenate([[0.0], np.cumsum(wrap_angle(np.diff(yaw)))])


def resample(poses: np.ndarray, gear: int, spacing: float) -> np.ndarray:
    """Resample a segment's polyline at equal arc length, end poses exact.

    Args:
        poses: ``(N, 3)`` waypoints.
        gear: +1 or -1 (for the headings).
        spacing: largest spacing [m]; the actual one is ``length / ceil(length / spacing)``.

    Returns:
        ``(M, 3)`` poses; headings from the geometry (:func:`heading_from_geometry`).
    """
    poses = np.asarray(poses, dtype=float)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1))])
    if s[-1] < 1e-9:
        return poses[[0, -1]].copy()
    n = max(int(np.ceil(s[-1] / spacing - 1e-9)), 1)
    q = np.linspace(0.0, s[-1], n + 1)
    pts = np.stack([np.interp(q, s, poses[:, 0]), np.interp(q, s, poses[:, 1])], axis=-1)
    pts[0], pts[-1] = poses[0, :2], poses[-1, :2]
    yaw = heading_from_geometry(pts, gear, poses[0, 2], poses[-1, 2])
    return np.concatenate([pts, yaw[:, None]], axis=1)


def max_window_curvature(poses: np.ndarray, window: float = 0.5) -> float:
    """Largest |Δyaw| / Δs over arc windows of at least ``window`` (the validity metric's measure).

    Args:
        poses: ``(N, 3)`` with continuous yaw.
    """
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1))])
    psi = poses[0, 2] + np.concatenate([[0.0], np.cumsum(wrap_angle(np.diff(poses[:, 2])))])
    end = np.searchsorted(s, s + window - 1e-9, side="left")
    keep = end < len(s)
    start = np.arange(len(s))[keep]
    end = end[keep]
    if len(start) == 0:
        start, end = np.array([0]), np.array([len(s) - 1])
    ds = np.maximum(s[end] - s[start], 1e-12)
    return float((np.abs(psi[end] - psi[start]) / ds).max())


def densify_segment(poses: np.ndarray, step: float) -> np.ndarray:
    """Linear interpolation of a segment so consecutive poses are at most ``step`` apart.

    Args:
        poses: ``(N, 3)`` with continuous yaw.

    Returns:
        ``(M, 3)``.
    """
    d = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
    parts = np.maximum(np.ceil(d / step - 1e-9), 1).astype(int)
    idx = np.repeat(np.arange(len(parts)), parts)
    frac = (np.arange(parts.sum()) - (np.cumsum(parts) - parts)[idx]) / parts[idx]
    out = poses[idx] + frac[:, None] * (poses[idx + 1] - poses[idx])
    return np.concatenate([out, poses[-1:]], axis=0)


class SegmentSmoother:
    """Smooths gear segments against one scene's collision checker."""

    def __init__(self, checker: ClearanceChecker, max_curvature: float, config: SmoothingConfig = SmoothingConfig()):
        """
        Args:
            checker: the scene's (grid) collision checker.
            max_curvature: ``1 / R_min`` of the vehicle [1/m].
            config: weights and limits.
        """
        self.checker = checker
        self.max_curvature = float(max_curvature)
        self.config = config

    def smooth(self, raw: np.ndarray, gear: int) -> tuple[np.ndarray, bool]:
        """Smooth one segment.

        Args:
            raw: ``(N, 3)`` raw waypoints at (about) equal spacing ``config.spacing``, continuous yaw.
            gear: +1 or -1.

        Returns:
            ``(poses, smoothed)``: the smoothed segment resampled at equal arc length, or
            ``raw`` itself with ``smoothed`` False when the QP fails or a check rejects it.
        """
        c = self.config
        n = len(raw)
        if n < c.min_waypoints:
            return raw, False
        free = np.ones(n, dtype=bool)
        free[[0, 1, -2, -1]] = False
        clearance = np.asarray(self.checker.clearance(raw), dtype=float)
        box = np.clip(c.clearance_share * clearance, 0.0, c.corridor)
        box[~free] = 0.0
        pts = self._solve(raw[:, :2], box)
        if pts is None:
            return raw, False
        pts[~free] = raw[~free, :2]
        cand = resample(np.concatenate([pts, raw[:, 2:3]], axis=1), gear, c.spacing)
        if not self._acceptable(cand, gear):
            return raw, False
        return cand, True

    def _solve(self, ref: np.ndarray, box: np.ndarray) -> np.ndarray | None:
        """The QP for ``(n, 2)`` reference points and ``(n,)`` box half-widths → ``(n, 2)`` or None."""
        c = self.config
        n = len(ref)
        d2 = sparse.diags([np.ones(n - 2), -2.0 * np.ones(n - 2), np.ones(n - 2)], [0, 1, 2], shape=(n - 2, n))
        p1 = (c.w_smooth * (d2.T @ d2) + c.w_deviation * sparse.eye(n)).tocsc()
        p = sparse.block_diag([p1, p1], format="csc")
        q = -c.w_deviation * np.concatenate([ref[:, 0], ref[:, 1]])
        a = sparse.eye(2 * n, format="csc")
        lo = np.concatenate([ref[:, 0] - box, ref[:, 1] - box])
        hi = np.concatenate([ref[:, 0] + box, ref[:, 1] + box])
        solver = osqp.OSQP()
        solver.setup(p, q, a, lo, hi, verbose=False, eps_abs=1e-7, eps_rel=1e-7, max_iter=4000, polishing=True)
        res = solver.solve(raise_error=False)
        if res.info.status not in ("solved", "solved inaccurate") or res.x is None:
            return None
        x = np.clip(np.asarray(res.x), lo, hi)
        return np.stack([x[:n], x[n:]], axis=-1)

    def _acceptable(self, poses: np.ndarray, gear: int) -> bool:
        """Curvature within the limit, moving along ``gear`` and collision-free."""
        if max_window_curvature(poses) > self.config.curvature_limit * self.max_curvature:
            return False
        d = np.diff(poses[:, :2], axis=0)
        mid = poses[:-1, 2] + 0.5 * wrap_angle(np.diff(poses[:, 2]))
        along = gear * (d[:, 0] * np.cos(mid) + d[:, 1] * np.sin(mid))
        if (along <= 0.0).any():
            return False
        dense = densify_segment(poses, self.config.check_spacing)
        return not bool(self.checker.collides(dense).any())
