"""A PyTorch ``Dataset`` over dataset shards, yielding the model's per-sample dicts.

Each (sample, expert solution) pair is one item: a ``full`` sample with three distinct expert
solutions gives three items with the same inputs and different labels, which is what the
multimodal decoder learns its score distribution from. Inputs come from
:func:`multipark.data.features.build_features` and labels from
:func:`multipark.data.targets.build_targets`, built apart.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from multipark.bev.config import BEVConfig
from multipark.data.features import build_features
from multipark.data.targets import build_targets
from multipark.dataset.camera_images import CameraImages, JpegStore
from multipark.dataset.item_store import item_from_rows, item_to_rows
from multipark.dataset.shards import read_dataset_shard, read_manifest_digest
from multipark.io.errors import InputError
from multipark.io.scene_io import scene_from_dict


class ShardDataset(Dataset):
    """Items of one or more dataset directories.

    Args:
        roots: dataset directory or directories.
        bev: raster extent and resolution.
        max_segments: ``Ns``; solutions with more segments are skipped.
        pieces: ``Np``.
        max_points: obstacle points per item (EC-ESDF).
        kinds: sample kinds to keep (``"full"``, ``"shift"``, ``"along"``).
        limit: keep at most this many items (first ones), for small runs.
        cache: keep every item built (:class:`ItemCache`: the 0/1 BEV raster bit-packed, about
            20 kB an item), so that later epochs skip rebuilding rasters and labels. Items are pure
            functions of the shards, so a cached item equals a rebuilt one exactly. Each process
            (and each DataLoader worker) holds its own cache.
        images: also give each item the camera images of its sample, ``item["images"]``
            ``(C, 3, H, W)`` uint8 RGB in rig order, read from the dataset's camera folder
            (:mod:`multipark.dataset.camera_files`, rendered by ``multipark camera-data``). Every
            shard used needs its camera file; the rig's cameras must share one image size. Off,
            items are exactly what they are without camera data. With ``cache``, the images are
            cached compressed (their JPEG bytes, about 27 kB a sample of the default rig, shared by
            the sample's items, :class:`~multipark.dataset.camera_images.JpegStore`) and decoded on
            each access (about 2 ms a sample of four images).
        camera_dirs: the camera folder of each root (default ``ROOT/cameras``).
        cache_dir: with ``cache``, keep the built items on disk under this folder instead
            (:class:`~multipark.dataset.item_store.ItemStore`, in a subfolder named after everything
            the items depend on): shared by every process reading the dataset and kept for later
            runs. A folder that cannot be written falls back to the in-memory cache.
    """

    def __init__(self, roots: str | os.PathLike | list, bev: BEVConfig = BEVConfig(), max_segments: int = 8,
                 pieces: int = 16, max_points: int = 512, kinds: tuple[str, ...] = ("full", "shift", "along"),
                 limit: int | None = None, cache: bool = False, images: bool = False,
                 camera_dirs: list | None = None, cache_dir: str | os.PathLike | None = None):
        roots = [roots] if isinstance(roots, (str, os.PathLike)) else list(roots)
        cameras = CameraImages(roots, camera_dirs) if images else None
        self.bev, self.max_segments, self.pieces, self.max_points = bev, max_segments, pieces, max_points
        self._scenes: list[dict] = []  # scene dicts; parsed lazily
        self._parsed: dict[int, object] = {}
        self._items: list[tuple[int, list[float], list[dict]]] = []  # (scene ref, start, solution)
        self._image_refs: list[tuple[int, int, int]] = []  # per item: (root, shard, sample) of its images
        sources = []  # per root: its digest and the shards read (what the items depend on)
        for r, root in enumerate(roots):
            config, digest = read_manifest_digest(root)
            sources.append({"digest": digest, "shards": []})
            for k in range(config.num_shards):
                try:
                    shard = read_dataset_shard(root, k, config, digest)
                except InputError as e:
                    if e.reason == "missing shard":
                        continue  # a partial dataset: use the shards that exist
                    raise  # an invalid shard: one line naming it (multipark dataset regenerates it)
                if cameras is not None:
                    cameras.check_shard(r, k, shard)
                sources[-1]["shards"].append(k)
                base = len(self._scenes)
                self._scenes += shard["scenes"]
                for n, s in enumerate(shard["samples"]):
                    if s["kind"] not in kinds:
                        continue
                    for sol in s["solutions"]:
                        if len(sol) <= max_segments:
                            self._items.append((base + s["scene"], s["start"], sol))
                            self._image_refs.append((r, k, n))
        if limit is not None:
            self._items = self._items[:limit]
        self._cameras = cameras
        self._image_refs = self._image_refs[:len(self._items)] if cameras is not None else []
        store = self._disk_cache(cache_dir, sources, kinds, limit) if cache and cache_dir is not None else None
        self._cache = store if store is not None else (ItemCache(len(self._items)) if cache else None)
        self._image_cache = JpegStore() if cache and images else None
        if not self._items:
            raise InputError("no samples found", file=", ".join(str(Path(r)) for r in roots))

    def __len__(self) -> int:
        return len(self._items)

    def _disk_cache(self, folder, sources: list[dict], kinds, limit):
        """An :class:`ItemStore` under ``folder`` for these items, or ``None`` where it cannot be written."""
        from multipark.dataset.item_store import ItemStore, store_key

        key = store_key({"sources": sources, "bev": repr(self.bev), "max_segments": self.max_segments,
                         "pieces": self.pieces, "max_points": self.max_points, "kinds": list(kinds),
                         "limit": limit, "items": len(self._items)})
        try:
            return ItemStore(Path(folder) / key, len(self._items))
        except OSError:
            return None

    def segment_counts(self) -> list[int]:
        """Per item, the segments of its GT path (the length that batches are grouped by)."""
        return [len(sol) for _, _, sol in self._items]

    def scene(self, ref: int):
        if ref not in self._parsed:
            self._parsed[ref] = scene_from_dict(self._scenes[ref])
        return self._parsed[ref]

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        item = self._item(i)
        if self._cameras is not None:
            item["images"] = self._images(i)
        return item

    def _item(self, i: int) -> dict[str, torch.Tensor]:
        if self._cache is not None and self._cache.has(i):
            return self._cache.get(i)
        item = self._build(i)
        if self._cache is not None:
            self._cache.put(i, item)
        return item

    def _images(self, i: int) -> torch.Tensor:
        """``(C, 3, H, W)`` uint8: item ``i``'s camera images."""
        ref = self._image_refs[i]
        jpegs = self._image_cache.get(ref) if self._image_cache is not None else None
        if jpegs is None:
            jpegs = self._cameras.jpegs(*ref)
            if self._image_cache is not None:
                self._image_cache.put(ref, jpegs)
        return self._cameras.decode(jpegs, ref)

    def _build(self, i: int) -> dict[str, torch.Tensor]:
        ref, start, sol = self._items[i]
        scene = self.scene(ref)
        start = np.asarray(start, dtype=float)
        feats = build_features(scene, start, self.bev, self.max_points)
        labels = build_targets([(seg["gear"], np.asarray(seg["poses"])) for seg in sol], start, self.max_segments,
                               self.pieces)
        item = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in {**feats, **labels}.items()}
        item["occ_gt"] = item["bev"][0].clone()
        item["psd_gt"] = item["bev"][1].clone()
        return item


class ItemCache:
    """Built items of a dataset, held in one preallocated array per field, row ``i`` for item ``i``.

    One array per field (allocated zeroed at the first item, so the pages of rows never filled
    cost no memory) rather than small arrays per item: small long-lived allocations made between
    an item's large temporary ones fragment the C heap, which then cannot shrink (measured: 200 kB
    of growth per cached item instead of 20 kB). The BEV raster is bit-packed when it is 0/1;
    an item whose raster is not is kept unpacked beside the arrays.

    Args:
        n: number of items.
    """

    def __init__(self, n: int):
        self.n = n
        self._filled = np.zeros(n, dtype=bool)
        self._arrays: dict[str, np.ndarray] | None = None
        self._bev_shape: tuple[int, ...] = ()
        self._raw_bev: dict[int, torch.Tensor] = {}  # items whose raster is not 0/1

    def has(self, i: int) -> bool:
        return bool(self._filled[i])

    def put(self, i: int, item: dict[str, torch.Tensor]) -> None:
        """Keep item ``i`` (its ``occ_gt`` / ``psd_gt`` are the raster's first two channels)."""
        fields, bits = item_to_rows(item)
        if self._arrays is None:
            self._bev_shape = tuple(item["bev"].shape)
            self._arrays = {k: np.zeros((self.n,) + v.shape, dtype=v.dtype) for k, v in fields.items()}
            self._arrays["bits"] = np.zeros((self.n, (item["bev"].numel() + 7) // 8), dtype=np.uint8)
        for k, v in fields.items():
            self._arrays[k][i] = v
        if bits is not None:
            self._arrays["bits"][i] = bits
        else:
            self._raw_bev[i] = item["bev"].clone()
        self._filled[i] = True

    def get(self, i: int) -> dict[str, torch.Tensor]:
        """A fresh copy of item ``i`` (changing it leaves the cache as it was)."""
        return item_from_rows(self._arrays, i, self._bev_shape, self._raw_bev[i].clone() if i in self._raw_bev else None)
