"""Depth along the rays of a camera feature map: bins, the rays themselves, and true depths for labels.

The camera mode's depth lift (:class:`multipark.model.camera_lift.DepthLift`) predicts, for every cell
of a camera's feature map, a distribution over distances along the cell's ray and places the cell's
features where that distribution puts them (Lift-Splat-Shoot, Philion & Fidler 2020). The rays are
those of the feature cells' centre pixels: cell ``(i, j)`` is centred on pixel ``(u, v) = (s·j, s·i)``
at stride ``s`` (:mod:`multipark.model.camera_backbone`).

- :class:`DepthBins`: ``count`` uniform bins of distance along the ray within ``[near, far]`` metres and
  one more, the last, for *beyond*: a ray that meets nothing within ``far`` (the background, a far
  wall). Features put in it land nowhere.
- :func:`feature_rays`: the rays, in the vehicle frame, and whether each lies in its camera's field of view.
- :func:`true_depths`: where the rays first meet the scene rendered from a pose (the mesh the images
  show, :meth:`multipark.camera.renderer.Renderer.look_and_mesh`): the labels of the depth head
  (BEVDepth, Li et al. 2023: an explicitly supervised depth). They read the scene's geometry and
  serve training only; nothing at planning time reads them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multipark.camera.projection import unproject_camera
from multipark.camera.rig import Rig

IGNORE = -1  # label of a ray outside its camera's field of view (no loss)


@dataclass(frozen=True)
class DepthBins:
    """``count`` uniform distance bins within ``[near, far]`` [m] along a ray, plus the *beyond* bin."""

    near: float = 0.5
    far: float = 16.5
    count: int = 64

    def __post_init__(self) -> None:
        if not (0.0 <= self.near < self.far) or self.count < 1:
            raise ValueError(f"depth bins need 0 <= near < far and count >= 1, got near={self.near}, "
                             f"far={self.far}, count={self.count}")

    @property
    def width(self) -> float:
        """[m] one bin's extent along the ray."""
        return (self.far - self.near) / self.count

    @property
    def classes(self) -> int:
        """Labels a ray can take: the ``count`` bins and *beyond* (index ``count``)."""
        return self.count + 1

    def centres(self) -> np.ndarray:
        """``(count,)`` [m] the bins' centre distances."""
        return self.near + (np.arange(self.count) + 0.5) * self.width

    def labels(self, depth: np.ndarray) -> np.ndarray:
        """Distances ``(...)`` [m] (``inf``: no hit; ``nan``: outside the field of view) -> int64 labels:
        the bin (a distance below ``near`` in the first), ``count`` for beyond ``far``, :data:`IGNORE` for nan."""
        d = np.asarray(depth, dtype=np.float64)
        out = np.full(d.shape, IGNORE, dtype=np.int64)
        known = ~np.isnan(d)
        k = np.floor((np.clip(d[known], self.near, None) - self.near) / self.width)
        out[known] = np.where(d[known] < self.far, np.minimum(k, self.count - 1), self.count).astype(np.int64)
        return out


def feature_shape(height: int, width: int, stride: int) -> tuple[int, int]:
    """The ``(h, w)`` of a feature map at ``stride`` whose cell ``(i, j)`` sits on pixel ``(stride·j, stride·i)``."""
    return (-(-height // stride), -(-width // stride))


def feature_rays(rig: Rig, stride: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rays of every camera's feature cells, in the vehicle frame.

    Returns:
        ``(origins, directions, seen)``: ``(C, h, w, 3)`` ray starts (the camera's position),
        ``(C, h, w, 3)`` unit directions, ``(C, h, w)`` bool: within the field of view. Cameras in rig
        order; every camera of one image size.

    Raises:
        ValueError: cameras of different image sizes.
    """
    shapes = {c.shape for c in rig.cameras}
    if len(shapes) != 1:
        raise ValueError(f"the rig's cameras differ in image size ({sorted(shapes)})")
    h, w = feature_shape(*shapes.pop(), stride)
    v, u = np.meshgrid(np.arange(h) * float(stride), np.arange(w) * float(stride), indexing="ij")
    pixels = np.stack([u, v], axis=-1)
    origins, directions, seen = [], [], []
    for cam in rig.cameras:
        d, s = unproject_camera(cam, pixels)
        directions.append(d @ cam.rotation.T)
        origins.append(np.broadcast_to(np.asarray(cam.position, dtype=float), (h, w, 3)))
        seen.append(s)
    return np.stack(origins), np.stack(directions), np.stack(seen)


def true_depths(renderer, scene, rng: np.random.Generator, pose, rays: tuple[np.ndarray, np.ndarray, np.ndarray]
                ) -> np.ndarray:
    """``(C, h, w)`` float32 [m]: how far along each feature ray the scene rendered from ``pose`` is first met.

    Args:
        renderer: the :class:`~multipark.camera.renderer.Renderer` of the images (its rig and ranges).
        scene: the scene.
        rng: the generator the images were rendered with, fresh (its first draws give the look and the
            object heights, as :meth:`Renderer.render` draws them).
        pose: ``(3,)`` world rear-axle pose the images were rendered from.
        rays: :func:`feature_rays` of the renderer's rig.

    Returns:
        Distances along the rays; ``inf`` where a ray meets nothing, ``nan`` outside the field of view.
    """
    from multipark.camera.renderer import cast

    origins, directions, seen = rays
    _, mesh = renderer.look_and_mesh(scene, rng, pose)
    o, d = origins[seen], directions[seen]
    _, t = cast(mesh, o, d)
    out = np.full(seen.shape, np.nan, dtype=np.float32)
    out[seen] = t
    return out
