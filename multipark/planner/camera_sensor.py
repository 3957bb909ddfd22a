"""The camera sensor: a scene in, the :class:`~multipark.planner.observation.CameraObservation` a car would have out.

This is the only place of camera-mode planning that reads a scene's geometry: it renders the
rig's images at the start pose (:class:`~multipark.camera.renderer.Renderer`, a look drawn per
scene) and passes them through the JPEG round trip the training images took (the camera data
are stored as JPEG, :mod:`multipark.dataset.camera_engine`), so the planner sees images like
the ones it learned from. The scene's polygons stay here; the observation carries only the
images, the start, the picked slot and the vehicle.
"""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np

from multipark.camera.jpeg import DEFAULT_QUALITY, jpeg_round_trip
from multipark.camera.renderer import Renderer
from multipark.camera.rig import Rig, load_rig
from multipark.planner.observation import CameraObservation
from multipark.scenes.model import Scene


class CameraSensor:
    """Renders observations of scenes with one rig.

    Args:
        rig: a :class:`Rig`, a rig file or a packaged rig name.
        seed: with the scene id, seeds each scene's look (lighting, colours, noise): the same
            scene gives the same images for the same seed.
        quality: JPEG quality of the round trip (``None``: the raw rendering).
    """

    def __init__(self, rig: Rig | str | Path = "default", seed: int = 0, quality: int | None = DEFAULT_QUALITY):
        self.rig = rig if isinstance(rig, Rig) else load_rig(rig)
        self.seed = seed
        self.quality = quality
        self._renderer: Renderer | None = None  # built on first use (and again in a worker process)

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_renderer": None}  # the ray tables are rebuilt where it is unpickled

    def rng(self, scene_id: str) -> np.random.Generator:
        """The generator of one scene's look."""
        return np.random.default_rng([self.seed, zlib.crc32(scene_id.encode())])

    def renderer(self) -> Renderer:
        """The rig's renderer (built on first use)."""
        if self._renderer is None:
            self._renderer = Renderer(self.rig)
        return self._renderer

    def observe(self, scene: Scene) -> CameraObservation:
        """The observation of ``scene`` from its start."""
        images = self.renderer().render(scene, self.rng(scene.id))
        if self.quality is not None:
            images = {k: jpeg_round_trip(v, self.quality) for k, v in images.items()}
        stack = np.stack([images[n].transpose(2, 0, 1) for n in self.rig.names])
        return CameraObservation(scene_id=scene.id, images=np.ascontiguousarray(stack), camera_names=self.rig.names,
                                 start=np.asarray(scene.start, dtype=float),
                                 target_pose=np.asarray(scene.target.pose, dtype=float),
                                 target_corners=np.asarray(scene.target.corners, dtype=float),
                                 vehicle=scene.vehicle)
