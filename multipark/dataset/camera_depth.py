"""Training items with the depth labels of the camera mode's depth lift (``loss.w_depth > 0``).

:class:`DepthShardDataset` is a :class:`~multipark.dataset.torch_dataset.ShardDataset` with camera images
whose items also carry ``depth_gt``: ``(C, h, w)`` float32, how far along each camera feature cell's ray
(:func:`multipark.camera.depth.feature_rays`) the scene the images show is first met, ``inf`` where
nothing is, ``nan`` outside the field of view. The distances are cast when an item is first read, on
the mesh the sample's images were rendered from (the same generator seed,
:func:`multipark.dataset.camera_files.image_seed`, so the same object heights), about 10 ms a sample,
and kept in memory as float16 (7.5 kB a sample of the default rig) for later epochs. Labels read the
scene's geometry: they supervise training and never enter a planner.
"""

from __future__ import annotations

import os

import numpy as np
import torch

from multipark.camera.depth import feature_rays, true_depths
from multipark.camera.rig import Rig
from multipark.dataset.camera_files import image_seed
from multipark.dataset.shards import read_manifest_digest
from multipark.dataset.torch_dataset import ShardDataset


class DepthShardDataset(ShardDataset):
    """A :class:`ShardDataset` with ``images`` and each item's ``depth_gt`` (module docstring).

    Args:
        roots: dataset directories (their camera folders rendered with ``rig``).
        rig: the rig the images were rendered with.
        stride: image pixels per feature cell of the camera backbone.
        **kwargs: the other :class:`ShardDataset` options (``images`` is always on).
    """

    def __init__(self, roots: str | os.PathLike | list, rig: Rig, stride: int, **kwargs) -> None:
        kwargs["images"] = True
        super().__init__(roots, **kwargs)
        from multipark.camera.renderer import Renderer

        roots = [roots] if isinstance(roots, (str, os.PathLike)) else list(roots)
        self._seeds = [read_manifest_digest(r)[0].seed for r in roots]
        self._renderer = Renderer(rig)
        self._rays = feature_rays(rig, stride)
        self._depths: dict[tuple[int, int, int], np.ndarray] = {}

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        item = super().__getitem__(i)
        item["depth_gt"] = torch.from_numpy(self.depth(i))
        return item

    def depth(self, i: int) -> np.ndarray:
        """``(C, h, w)`` float32: item ``i``'s ``depth_gt``."""
        ref = self._image_refs[i]
        kept = self._depths.get(ref)
        if kept is None:
            scene_ref, start, _ = self._items[i]
            rng = np.random.default_rng(image_seed(self._seeds[ref[0]], ref[1], ref[2]))
            kept = true_depths(self._renderer, self.scene(scene_ref), rng, np.asarray(start, dtype=float),
                               self._rays).astype(np.float16)
            self._depths[ref] = kept
        return kept.astype(np.float32)
