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
        cache: keep every item built, compactly (the binary BEV channels bit-packed, about 20 kB an
            item), so that later epochs skip rebuilding rasters and labels. Items are pure functions
            of the shards, so a cached item equals a rebuilt one exactly. Each process (and each
            DataLoader worker) holds its own cache.
    """

    def __init__(self, roots: str | os.PathLike | list, bev: BEVConfig = BEVConfig(), max_segments: int = 8,
                 pieces: int = 16, max_points: int = 512, kinds: tuple[str, ...] = ("full", "shift", "along"),
                 limit: int | None = None, cache: bool = False):
        roots = [roots] if isinstance(roots, (str, os.PathLike)) else list(roots)
        self.bev, self.max_segments, self.pieces, self.max_points = bev, max_segments, pieces, max_points
        self._scenes: list[dict] = []  # scene dicts; parsed lazily
        self._parsed: dict[int, object] = {}
        self._items: list[tuple[int, list[float], list[dict]]] = []  # (scene ref, start, solution)
        for root in roots:
            config, digest = read_manifest_digest(root)
            for k in range(config.num_shards):
                try:
                    shard = read_dataset_shard(root, k, config, digest)
                except InputError as e:
                    if e.reason == "missing shard":
                        continue  # a partial dataset: use the shards that exist
                    raise  # an invalid shard: one line naming it (multipark dataset regenerates it)
                base = len(self._scenes)
                self._scenes += shard["scenes"]
                for s in shard["samples"]:
                    if s["kind"] not in kinds:
                        continue
                    for sol in s["solutions"]:
                        if len(sol) <= max_segments:
                            self._items.append((base + s["scene"], s["start"], sol))
        if limit is not None:
            self._items = self._items[:limit]
        self._cache: dict[int, tuple] | None = {} if cache else None
        if not self._items:
            raise InputError("no samples found", file=", ".join(str(Path(r)) for r in roots))

    def __len__(self) -> int:
        return len(self._items)

    def scene(self, ref: int):
        if ref not in self._parsed:
            self._parsed[ref] = scene_from_dict(self._scenes[ref])
        return self._parsed[ref]

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        if self._cache is not None and i in self._cache:
            return _unpack(*self._cache[i])
        item = self._build(i)
        if self._cache is not None:
            self._cache[i] = _pack(item)
        return item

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


def _pack(item: dict[str, torch.Tensor]) -> tuple[np.ndarray | None, tuple[int, ...], dict[str, torch.Tensor]]:
    """``(bits, shape, rest)``: a 0/1 BEV raster bit-packed (``bits`` None: kept as it is in ``rest``)."""
    bev = item["bev"].numpy()
    rest = {k: v for k, v in item.items() if k not in ("bev", "occ_gt", "psd_gt")}
    if not ((bev == 0) | (bev == 1)).all():
        return None, bev.shape, {**rest, "bev": item["bev"]}
    return np.packbits(bev.astype(bool), axis=None), bev.shape, rest


def _unpack(bits: np.ndarray | None, shape: tuple[int, ...], rest: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    if bits is None:
        bev = rest["bev"].clone()
    else:
        bev = torch.from_numpy(np.unpackbits(bits, count=int(np.prod(shape))).reshape(shape).astype(np.float32))
    item = {**{k: v.clone() for k, v in rest.items()}, "bev": bev}
    item["occ_gt"] = bev[0].clone()
    item["psd_gt"] = bev[1].clone()
    return item
