"""Training items with the depth labels of the camera mode's depth lift (``loss.w_depth > 0``).

:class:`DepthShardDataset` is a :class:`~multipark.dataset.torch_dataset.ShardDataset` with camera images
whose items also carry ``depth_labels``: ``(C, h, w)`` int64, the :class:`~multipark.camera.depth.DepthBins`
label of how far along each camera feature cell's ray (:func:`multipark.camera.depth.feature_rays`) the
scene the images show is first met (the last class where nothing is met within range, −1 outside the
field of view). The distances are cast when a sample is first read, on the mesh its images were
rendered from (the same generator seed, :func:`multipark.dataset.camera_files.image_seed`, so the same
object heights), about 10 ms a sample, and their labels kept for later epochs in one preallocated
uint8 array per process (3.75 kB a sample of the default rig; a DataLoader worker keeps its own, for
the epoch it lives). Labels read the scene's geometry: they supervise training and never enter a planner.
"""

from __future__ import annotations

import os

import numpy as np
import torch

from multipark.camera.depth import IGNORE, DepthBins, feature_rays, true_depths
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
        bins: the depth lift's bins (at most 255 classes).
        **kwargs: the other :class:`ShardDataset` options (``images`` is always on).
    """

    _UNSET, _OUTSIDE = 255, 254  # uint8 codes of the kept labels: not cast yet; outside the field of view

    def __init__(self, roots: str | os.PathLike | list, rig: Rig, stride: int, bins: DepthBins, **kwargs) -> None:
        if bins.classes > self._OUTSIDE:
            raise ValueError(f"at most {self._OUTSIDE} depth classes can be kept, got {bins.classes}")
        kwargs["images"] = True
        super().__init__(roots, **kwargs)
        from multipark.camera.renderer import Renderer

        roots = [roots] if isinstance(roots, (str, os.PathLike)) else list(roots)
        self._seeds = [read_manifest_digest(r)[0].seed for r in roots]
        self._renderer = Renderer(rig)
        self._rays = feature_rays(rig, stride)
        self._bins = bins
        samples = sorted(set(self._image_refs))  # several items (solutions) share a sample's images
        index = {ref: k for k, ref in enumerate(samples)}
        self._sample_of = np.array([index[ref] for ref in self._image_refs], dtype=np.int64)
        self._labels = np.full((len(samples),) + self._rays[2].shape, self._UNSET, dtype=np.uint8)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        item = super().__getitem__(i)
        item["depth_labels"] = torch.from_numpy(self.labels(i))
        return item

    def labels(self, i: int) -> np.ndarray:
        """``(C, h, w)`` int64: item ``i``'s ``depth_labels`` (−1 outside the field of view)."""
        kept = self._labels[self._sample_of[i]]
        if kept[0, 0, 0] == self._UNSET:
            scene_ref, start, _ = self._items[i]
            ref = self._image_refs[i]
            rng = np.random.default_rng(image_seed(self._seeds[ref[0]], ref[1], ref[2]))
            depth = true_depths(self._renderer, self.scene(scene_ref), rng, np.asarray(start, dtype=float), self._rays)
            labels = self._bins.labels(depth)
            kept[...] = np.where(labels == IGNORE, self._OUTSIDE, labels).astype(np.uint8)
        out = kept.astype(np.int64)
        out[kept == self._OUTSIDE] = IGNORE
        return out
