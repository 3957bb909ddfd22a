"""Camera models: 3-D points to pixels and pixels to rays, vectorised, each the other's inverse.

Two models (``Camera.model``):

- ``pinhole``: ``u = fx · X / Z + cx``, ``v = fy · Y / Z + cy``.
- ``fisheye_equidistant``: the image radius grows with the angle ``θ`` from the optical axis,
  ``r = f · θ``: ``u = fx · θ · X / ρ + cx``, ``v = fy · θ · Y / ρ + cy`` with ``ρ = √(X² + Y²)``.

``(X, Y, Z)`` are camera-frame coordinates (x right, y down, z forward) and ``(u, v)`` continuous
pixel coordinates (column, row; pixel centres at whole numbers). A point is *seen* when its angle
from the optical axis is at most ``fov_deg / 2`` (and, for the pinhole, it lies in front) and its
pixel lies on the image (within half a pixel of the outer pixel centres).
"""

from __future__ import annotations

import numpy as np

from multipark.camera.rig import Camera

_EPS = 1e-12


def vehicle_to_camera(camera: Camera, points) -> np.ndarray:
    """Vehicle-frame points ``(..., 3)`` in the camera frame ``(..., 3)``."""
    p = np.asarray(points, dtype=float) - np.asarray(camera.position)
    return p @ camera.rotation  # R^T p for each row


def camera_to_vehicle(camera: Camera, points) -> np.ndarray:
    """Camera-frame points ``(..., 3)`` in the vehicle frame ``(..., 3)``."""
    return np.asarray(points, dtype=float) @ camera.rotation.T + np.asarray(camera.position)


def project_camera(camera: Camera, points) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame points ``(N, 3)`` to pixels ``(N, 2)`` ``(u, v)`` and a seen mask ``(N,)``.

    Points that are not seen get finite pixels all the same (behind a pinhole: mirrored), so the
    mask, not the pixel, says whether a point is on the image.
    """
    p = np.asarray(points, dtype=float)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    rho = np.hypot(x, y)
    theta = np.arctan2(rho, z)  # angle from the optical axis, [0, π]
    if camera.model == "pinhole":
        zz = np.where(np.abs(z) > _EPS, z, _EPS)
        mx, my = x / zz, y / zz
        front = z > _EPS
    else:
        scale = np.where(rho > _EPS, theta / np.maximum(rho, _EPS), 1.0 / np.maximum(np.abs(z), _EPS))
        mx, my = x * scale, y * scale
        front = np.ones(theta.shape, dtype=bool)
    u = camera.fx * mx + camera.cx
    v = camera.fy * my + camera.cy
    seen = (front & (theta <= camera.half_fov + 1e-12) & (rho + np.abs(z) > _EPS)
            & (u >= -0.5) & (u <= camera.width - 0.5) & (v >= -0.5) & (v <= camera.height - 0.5))
    return np.stack([u, v], axis=-1), seen


def unproject_camera(camera: Camera, pixels) -> tuple[np.ndarray, np.ndarray]:
    """Pixels ``(N, 2)`` ``(u, v)`` to unit rays in the camera frame ``(N, 3)`` and a seen mask ``(N,)``.

    The mask is false where the ray lies outside the field of view (the corners of a fisheye
    image past its circle); those rays are still unit vectors.
    """
    uv = np.asarray(pixels, dtype=float)
    mx = (uv[..., 0] - camera.cx) / camera.fx
    my = (uv[..., 1] - camera.cy) / camera.fy
    r = np.hypot(mx, my)
    if camera.model == "pinhole":
        d = np.stack([mx, my, np.ones_like(mx)], axis=-1)
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        theta = np.arctan(r)
    else:
        theta = r  # r = θ for the equidistant model (focal lengths divided out)
        s = np.where(r > _EPS, np.sin(theta) / np.maximum(r, _EPS), 1.0)
        d = np.stack([mx * s, my * s, np.cos(theta)], axis=-1)
    seen = theta <= camera.half_fov + 1e-12
    return d, seen


def project(camera: Camera, points_vehicle) -> tuple[np.ndarray, np.ndarray]:
    """Vehicle-frame points ``(N, 3)`` to pixels ``(N, 2)`` ``(u, v)`` and a seen mask ``(N,)``."""
    return project_camera(camera, vehicle_to_camera(camera, points_vehicle))


def pixel_centres(camera: Camera) -> np.ndarray:
    """``(H, W, 2)`` pixel coordinates ``(u, v)`` of every pixel centre, ``[row, col] = (col, row)``."""
    v, u = np.meshgrid(np.arange(camera.height, dtype=float), np.arange(camera.width, dtype=float), indexing="ij")
    return np.stack([u, v], axis=-1)


def rays(camera: Camera) -> np.ndarray:
    """Unit ray directions of every pixel centre in the vehicle frame, ``(H, W, 3)``.

    The rays start at ``camera.position``; ``project(camera, position + t · rays[row, col])`` is
    ``(col, row)`` for every ``t > 0`` (for the pixels :func:`rays_seen` marks).
    """
    d, _ = unproject_camera(camera, pixel_centres(camera))
    return d @ camera.rotation.T


def rays_seen(camera: Camera) -> np.ndarray:
    """``(H, W)`` bool: the pixels whose ray lies within the field of view."""
    return unproject_camera(camera, pixel_centres(camera))[1]
