"""Ray-cast camera images of a scene: every pixel's ray against the scene's triangles in 3-D.

The ray engine is Intel Embree through trimesh and embreex. Shading: the
triangle's albedo (:mod:`multipark.camera.scene_mesh`) lit by an ambient share plus a directional
light on the face normal, a light falloff with the distance from the camera, a world-anchored
brightness pattern on the floor; then each camera's exposure, the white balance, a vignette and
Gaussian sensor noise (:mod:`multipark.camera.appearance`). A ray that hits nothing sees the
background (a gradient from the horizon up); pixels outside the field of view are black.

Everything random is drawn from the generator passed to :meth:`Renderer.render`, in a fixed
order: the same scene, pose, rig and seed give the same images.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multipark.camera.appearance import Appearance, AppearanceRanges, sample_appearance
from multipark.camera.projection import pixel_centres, unproject_camera
from multipark.camera.rig import Rig
from multipark.camera.scene_mesh import FLOOR, GeometryRanges, SceneMesh, build_scene_mesh, ego_drawable
from multipark.geometry.se2 import transform_points
from multipark.scenes.model import Scene


@dataclass(frozen=True)
class RenderConfig:
    """What the renderer draws and the ranges each sample's look is drawn from."""

    appearance: AppearanceRanges = AppearanceRanges()
    geometry: GeometryRanges = GeometryRanges()
    draw_ego: bool = True  # the ego's own body (skipped when a camera of the rig would sit inside it)


def _embree_intersector():
    """trimesh's Embree ray intersector class (embreex), with a clear message where it is missing."""
    try:
        from trimesh.ray.ray_pyembree import RayMeshIntersector
    except ImportError as e:
        raise ImportError(f"the camera renderer casts its rays with trimesh and embreex ({e}); install them with "
                          "pip install trimesh embreex") from None
    return RayMeshIntersector


def cast(mesh: SceneMesh, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First hits of rays ``(N, 3)`` (unit ``directions``) on ``mesh``.

    Returns:
        ``(tri, t)``: ``(N,)`` triangle index (−1 for a miss) and ``(N,)`` distance along the ray
        (``inf`` for a miss).
    """
    import trimesh

    tm = trimesh.Trimesh(vertices=mesh.vertices, faces=mesh.faces, process=False, validate=False)
    tri = np.asarray(_embree_intersector()(tm).intersects_first(origins, directions), dtype=np.int64)
    t = np.full(len(tri), np.inf)
    hit = tri >= 0
    if hit.any():
        n = mesh.normals[tri[hit]]
        p0 = mesh.vertices[mesh.faces[tri[hit], 0]]
        denom = np.einsum("ij,ij->i", directions[hit], n)
        num = np.einsum("ij,ij->i", p0 - origins[hit], n)
        t[hit] = num / np.where(np.abs(denom) > 1e-12, denom, 1e-12)
    return tri, np.maximum(t, 0.0)


class Renderer:
    """Renders a rig's camera images of scenes; holds the rig's rays, computed once."""

    def __init__(self, rig: Rig, config: RenderConfig = RenderConfig()):
        self.rig = rig
        self.config = config
        _embree_intersector()  # fail here, not at the first render, where embreex is missing
        dirs, pix, edge, offsets = [], [], [], [0]
        for cam in rig.cameras:
            d, seen = unproject_camera(cam, pixel_centres(cam))
            d = d.reshape(-1, 3)
            flat = np.flatnonzero(seen.reshape(-1))
            dirs.append(d[flat] @ cam.rotation.T)
            pix.append(flat)
            edge.append(np.arccos(np.clip(d[flat, 2], -1.0, 1.0)) / cam.half_fov)
            offsets.append(offsets[-1] + len(flat))
        # the rays of the seen pixels of every camera, camera after camera, in the vehicle frame:
        # camera k's are rows offsets[k]:offsets[k + 1]
        self.directions = np.concatenate(dirs)  # (N, 3) unit vectors
        self.origins = np.concatenate([np.broadcast_to(np.asarray(c.position, dtype=float), (len(p), 3))
                                       for c, p in zip(rig.cameras, pix)])  # (N, 3)
        self.offsets = tuple(offsets)  # (C + 1,)
        self._pixels = pix  # per camera: flat indices of its seen pixels
        self._edge = np.concatenate(edge)  # (N,) angle from the optical axis / half the field of view

    @property
    def num_rays(self) -> int:
        """Rays cast per sample (the seen pixels of all cameras)."""
        return len(self.directions)

    def mesh(self, scene: Scene, pose, look: Appearance, rng: np.random.Generator) -> SceneMesh:
        """The scene's triangles in the ego frame of ``pose`` (heights and colours drawn by ``rng``)."""
        positions = np.array([c.position for c in self.rig.cameras])
        draw_ego = self.config.draw_ego and ego_drawable(scene.vehicle, positions, self.config.geometry)
        return build_scene_mesh(scene, pose, look, rng, self.config.geometry, draw_ego=draw_ego)

    def look_and_mesh(self, scene: Scene, rng: np.random.Generator, pose) -> tuple[Appearance, SceneMesh]:
        """A sample's look and the scene's triangles seen from ``pose``, drawn from ``rng`` in the order
        :meth:`render` draws them (so a caller that casts the rig's rays itself sees what the images show)."""
        look = sample_appearance(rng, len(self.rig.cameras), self.config.appearance)
        return look, self.mesh(scene, np.asarray(pose, dtype=float).reshape(3), look, rng)

    def render(self, scene: Scene, rng: np.random.Generator, pose=None) -> dict[str, np.ndarray]:
        """Every camera's image of ``scene`` seen from ``pose``.

        Args:
            scene: the scene (world frame).
            rng: the sample's generator: its look, object heights and colours, sensor noise.
            pose: ``(3,)`` world rear-axle pose ``[x, y, yaw]`` of the ego; the scene's start if omitted.

        Returns:
            ``{camera name: (H, W, 3) uint8 RGB}`` in rig order.
        """
        pose = np.asarray(scene.start if pose is None else pose, dtype=float).reshape(3)
        look, mesh = self.look_and_mesh(scene, rng, pose)
        colour = self.shade(mesh, look, pose)
        out = {}
        for k, cam in enumerate(self.rig.cameras):
            a, b = self.offsets[k], self.offsets[k + 1]
            c = colour[a:b] * (look.exposure * look.camera_gain[k])
            c = c * (1.0 - look.vignette * self._edge[a:b, None] ** 2)
            c = c + rng.normal(0.0, look.noise_sigma, c.shape)
            img = np.zeros((cam.height * cam.width, 3), dtype=np.uint8)
            img[self._pixels[k]] = np.round(np.clip(c, 0.0, 1.0) * 255.0).astype(np.uint8)
            out[cam.name] = img.reshape(cam.height, cam.width, 3)
        return out

    def shade(self, mesh: SceneMesh, look: Appearance, pose) -> np.ndarray:
        """Linear RGB ``(N, 3)`` of every ray before exposure, vignette and noise."""
        o, d = self.origins, self.directions
        tri, t = cast(mesh, o, d)
        hit = tri >= 0
        colour = np.empty((len(d), 3))
        up = np.clip(d[~hit, 2:3], 0.0, 1.0)
        colour[~hit] = look.horizon_rgb + (look.zenith_rgb - look.horizon_rgb) * up
        th, tt, dh = tri[hit], t[hit], d[hit]
        n = mesh.normals[th]
        n = np.where((np.einsum("ij,ij->i", n, dh) > 0.0)[:, None], -n, n)  # towards the viewer
        lam = np.clip(n @ look.light_dir, 0.0, 1.0)
        shade = look.ambient + (1.0 - look.ambient) * lam
        albedo = mesh.rgb[th]
        floor = mesh.kind[th] == FLOOR
        if floor.any() and look.floor_texture > 0.0:
            p = o[hit][floor] + tt[floor, None] * dh[floor]
            w = transform_points(pose, p[:, :2])  # world-anchored: the pattern stays put as the ego moves
            k1, k2, p1, p2 = look.floor_phase
            albedo[floor] *= (1.0 + look.floor_texture * np.sin(k1 * w[:, 0] + p1) * np.sin(k2 * w[:, 1] + p2))[:, None]
        falloff = 1.0 / (1.0 + (tt / look.falloff_m) ** 2)
        colour[hit] = albedo * (shade * falloff)[:, None]
        return colour * look.tint
