"""RGB images as PNG files, written atomically (through matplotlib's PNG writer: no extra dependency)."""

from __future__ import annotations

import io
import os

import numpy as np

from multipark.io.atomic import write_bytes_atomic


def png_bytes(image: np.ndarray) -> bytes:
    """An ``(H, W, 3)`` uint8 RGB image encoded as PNG."""
    from matplotlib.image import imsave

    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) uint8 image, got {img.shape} {img.dtype}")
    buf = io.BytesIO()
    imsave(buf, img, format="png")
    return buf.getvalue()


def write_png(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write an ``(H, W, 3)`` uint8 RGB image to ``path`` as PNG, atomically."""
    write_bytes_atomic(path, png_bytes(image))
