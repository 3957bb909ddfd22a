"""Camera images as JPEG bytes: how rendered training images are stored (:mod:`multipark.dataset.camera_files`).

Why JPEG: the renderer adds sensor noise to every pixel (the network must not learn one exact
look), and noise is what lossless coders cannot squeeze. Measured on 20 rendered samples of the
default rig (four 160 × 96 images, 184 kB raw) on a 2-core CPU: PNG 109 kB a sample (encode
14 ms, decode 3.2 ms), lossless WebP 104 kB (encode 100 ms), deflate of the raw pixels 133 kB,
against 27 kB for JPEG at quality 90 with full-resolution colour (encode 1.3 ms, decode 1–2 ms).
The JPEG error, a mean of 3.6 grey levels, is below the sensor noise the renderer draws
(σ 1 … 7.6 levels), and a car's camera stream is compressed as well. Colour is kept at full
resolution (no 4:2:0 subsampling, which would save another 25 %) so that the thin yellow slot
markings keep their colour.

Pillow (a matplotlib dependency) encodes and decodes. Its encoder is deterministic: one image
and quality give the same bytes on one machine (another libjpeg build may differ in the last
bits). A planner that renders its own images can pass them through :func:`jpeg_round_trip`
to see exactly what training saw.
"""

from __future__ import annotations

import io

import numpy as np

DEFAULT_QUALITY = 90


def encode_jpeg(image: np.ndarray, quality: int = DEFAULT_QUALITY) -> bytes:
    """An ``(H, W, 3)`` uint8 RGB image as JPEG bytes (4:4:4, optimised Huffman tables, no metadata)."""
    from PIL import Image

    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) uint8 image, got {img.shape} {img.dtype}")
    if not 1 <= quality <= 100:
        raise ValueError(f"JPEG quality must be within [1, 100], got {quality}")
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="JPEG", quality=int(quality), subsampling=0, optimize=True)
    return buf.getvalue()


def decode_jpeg(data: bytes) -> np.ndarray:
    """JPEG bytes as an ``(H, W, 3)`` uint8 RGB image.

    Raises:
        ValueError: the bytes are no decodable image.
    """
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data)) as im:
            return np.asarray(im.convert("RGB"))
    except (OSError, UnidentifiedImageError, SyntaxError) as e:
        raise ValueError(f"not a decodable JPEG image: {' '.join(str(e).split())}") from None


def jpeg_round_trip(image: np.ndarray, quality: int = DEFAULT_QUALITY) -> np.ndarray:
    """``image`` ``(H, W, 3)`` uint8 as it reads back from its JPEG bytes."""
    return decode_jpeg(encode_jpeg(image, quality))
