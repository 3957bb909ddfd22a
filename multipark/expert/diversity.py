"""How different two paths are: mean distance between poses at equal shares of their length."""

from __future__ import annotations

import numpy as np

from multipark.plan import Path


def resample_positions(path: Path, n: int = 64) -> np.ndarray:
    """``n`` positions ``(n, 2)`` at equal shares of the path's arc length (ends included)."""
    xy = path.poses()[:, :2]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    if s[-1] <= 0.0:
        return np.repeat(xy[:1], n, axis=0)
    q = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(q, s, xy[:, 0]), np.interp(q, s, xy[:, 1])], axis=-1)


def path_distance(a: Path, b: Path, n: int = 64) -> float:
    """Mean distance [m] between the two paths' positions at equal shares of their lengths."""
    return float(np.linalg.norm(resample_positions(a, n) - resample_positions(b, n), axis=1).mean())


def is_distinct(path: Path, kept: list[Path], min_distance: float) -> bool:
    """Whether ``path`` is at least ``min_distance`` from every path in ``kept``."""
    return all(path_distance(path, k) >= min_distance for k in kept)
