"""SE(2) poses ``[x, y, yaw]`` as numpy arrays; every function broadcasts over leading axes."""

from __future__ import annotations

import numpy as np


def wrap_angle(a):
    """Wrap angles to ``[-pi, pi)``."""
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def compose(a, b) -> np.ndarray:
    """``a ∘ b``: pose ``b`` given in frame ``a``, expressed in ``a``'s parent frame.

    Args:
        a, b: ``(..., 3)`` poses (broadcast).

    Returns:
        ``(..., 3)`` poses.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return np.stack([x, y, wrap_angle(a[..., 2] + b[..., 2])], axis=-1)


def inverse(a) -> np.ndarray:
    """Inverse pose: ``compose(a, inverse(a)) == identity``.

    Args:
        a: ``(..., 3)`` poses.
    """
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -(c * a[..., 0] + s * a[..., 1])
    y = s * a[..., 0] - c * a[..., 1]
    return np.stack([x, y, wrap_angle(-a[..., 2])], axis=-1)


def relative(frame, pose) -> np.ndarray:
    """``pose`` (in the parent frame) expressed in ``frame``: ``inverse(frame) ∘ pose``."""
    return compose(inverse(frame), pose)


def transform_points(frame, points) -> np.ndarray:
    """Points given in ``frame`` mapped to the frame's parent.

    Args:
        frame: ``(3,)`` pose.
        points: ``(..., 2)`` points.
    """
    frame = np.asarray(frame, dtype=float)
    points = np.asarray(points, dtype=float)
    c, s = np.cos(frame[2]), np.sin(frame[2])
    x = frame[0] + c * points[..., 0] - s * points[..., 1]
    y = frame[1] + s * points[..., 0] + c * points[..., 1]
    return np.stack([x, y], axis=-1)


def to_frame(frame, points) -> np.ndarray:
    """Points given in the parent frame expressed in ``frame`` (inverse of :func:`transform_points`)."""
    return transform_points(inverse(frame), points)
