"""Training items with labels beyond the data contract's: depth for the camera mode's depth lift, obstacle kinds.

:class:`LabelledShardDataset` is a :class:`~multipark.dataset.torch_dataset.ShardDataset` whose items also carry

- with ``depth`` (``loss.w_depth > 0``; camera images then always on), ``depth_labels``: ``(C, h, w)`` int64,
  the :class:`~multipark.camera.depth.DepthBins` label of how far along each camera feature cell's ray
  (:func:`multipark.camera.depth.feature_rays`) the scene the images show is first met (the last class
  where nothing is met within range, −1 outside the field of view). The distances are cast when a sample
  is first read, on the mesh its images were rendered from (the same generator seed,
  :func:`multipark.dataset.camera_files.image_seed`, so the same object heights), about 10 ms a sample,
  and their labels kept for later epochs in one preallocated uint8 array per process (3.75 kB a sample of
  the default rig; a DataLoader worker keeps its own, for the epoch it lives);
- with ``obstacle_kinds`` (``loss.occ_kind_weight != 1``), ``occ_kinds``: ``(H, W)`` int64, the kind code of
  the obstacle filling each cell of the OCC truth (:func:`multipark.dataset.obstacle_kinds.kind_raster`, 0
  for free), drawn when an item is read (a few milliseconds).

Labels read the scene's geometry: they supervise training and never enter a planner.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import torch

from multipark.camera.depth import IGNORE, DepthBins, feature_rays, true_depths
from multipark.camera.rig import Rig
from multipark.dataset.camera_files import image_seed
from multipark.dataset.obstacle_kinds import kind_raster
from multipark.dataset.shards import read_manifest_digest
from multipark.dataset.torch_dataset import ShardDataset


@dataclass(frozen=True)
class DepthLabels:
    """What the depth labels need: the rig the images were rendered with, the backbone's stride, the bins."""

    rig: Rig
    stride: int
    bins: DepthBins


class LabelledShardDataset(ShardDataset):
    """A :class:`ShardDataset` whose items carry ``depth_labels`` and / or ``occ_kinds`` (module docstring).

    Args:
        roots: dataset directories (with ``depth``, their camera folders rendered with its rig).
        depth: the depth labels' rig, stride and bins (at most 253 classes); ``None``: none.
        obstacle_kinds: give each item ``occ_kinds``.
        **kwargs: the other :class:`ShardDataset` options (``images`` is on with ``depth``).
    """

    _UNSET, _OUTSIDE = 255, 254  # uint8 codes of the kept depth labels: not cast yet; outside the field of view

    def __init__(self, roots: str | os.PathLike | list, depth: DepthLabels | None = None,
                 obstacle_kinds: bool = False, **kwargs) -> None:
        if depth is not None and depth.bins.classes > self._OUTSIDE:
            raise ValueError(f"at most {self._OUTSIDE} depth classes can be kept, got {depth.bins.classes}")
        if depth is not None:
            kwargs["images"] = True
        super().__init__(roots, **kwargs)
        self._obstacle_kinds = obstacle_kinds
        self._depth = depth
        if depth is None:
            return
        from multipark.camera.renderer import Renderer

        roots = [roots] if isinstance(roots, (str, os.PathLike)) else list(roots)
        self._seeds = [read_manifest_digest(r)[0].seed for r in roots]
        self._renderer = Renderer(depth.rig)
        self._rays = feature_rays(depth.rig, depth.stride)
        samples = sorted(set(self._image_refs))  # several items (solutions) share a sample's images
        index = {ref: k for k, ref in enumerate(samples)}
        self._sample_of = np.array([index[ref] for ref in self._image_refs], dtype=np.int64)
        self._labels = np.full((len(samples),) + self._rays[2].shape, self._UNSET, dtype=np.uint8)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        item = super().__getitem__(i)
        if self._depth is not None:
            item["depth_labels"] = torch.from_numpy(self.labels(i))
        if self._obstacle_kinds:
            scene_ref, start, _ = self._items[i]
            item["occ_kinds"] = torch.from_numpy(kind_raster(self.scene(scene_ref), start, self.bev).astype(np.int64))
        return item

    def labels(self, i: int) -> np.ndarray:
        """``(C, h, w)`` int64: item ``i``'s ``depth_labels`` (−1 outside the field of view)."""
        kept = self._labels[self._sample_of[i]]
        if kept[0, 0, 0] == self._UNSET:
            scene_ref, start, _ = self._items[i]
            ref = self._image_refs[i]
            rng = np.random.default_rng(image_seed(self._seeds[ref[0]], ref[1], ref[2]))
            depth = true_depths(self._renderer, self.scene(scene_ref), rng, np.asarray(start, dtype=float), self._rays)
            labels = self._depth.bins.labels(depth)
            kept[...] = np.where(labels == IGNORE, self._OUTSIDE, labels).astype(np.uint8)
        out = kept.astype(np.int64)
        out[kept == self._OUTSIDE] = IGNORE
        return out
