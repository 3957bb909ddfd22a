"""A dataset's built training items on disk, shared by every process that reads them.

:class:`~multipark.dataset.torch_dataset.ItemCache` keeps the items a process has built in its own
memory: under data-parallel training each process then builds the whole dataset once for itself
(a process's batches of later epochs are drawn from all items), and every new run starts cold.
Building an item (rasters and labels from the scene) costs about 30 ms of CPU, the model step on
its share of a batch about as much, so cold items make the first epochs of a run up to twice as
slow.

:class:`ItemStore` keeps the same arrays (one row per item, the 0/1 raster bit-packed) in
memory-mapped files under a folder, ``DATASET/.items/<key>/``: the first process to need an item
builds and writes it, every other process and every later run reads it. The key is a digest of
everything an item depends on: the datasets' manifest digests and the shards present, the
options of the :class:`~multipark.dataset.torch_dataset.ShardDataset` (raster extent, segment
and piece counts, obstacle points, sample kinds, limit) and the source of the modules that build
items (so a change of that code starts a new store instead of serving stale items).

Concurrency: items are pure functions of the shards, so two processes writing the same row
write the same bytes; a row's ``filled`` flag is set after its data. Creating the files is done
once under an exclusive ``fcntl`` lock. Items whose raster is not 0/1 are kept in the process's
memory instead (none in datasets the engine builds).
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
from pathlib import Path

import numpy as np
import torch

STORE_VERSION = 1
_SOURCE_PACKAGES = ("bev", "data", "geometry", "scenes", "vehicle")  # what item building reads (hashed)


def source_digest() -> str:
    """Digest of the source files that build items (the packages in ``_SOURCE_PACKAGES``)."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for pkg in _SOURCE_PACKAGES:
        for f in sorted((root / pkg).rglob("*.py")):
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
    h.update((root / "dataset" / "torch_dataset.py").read_bytes())
    return h.hexdigest()


def item_from_rows(arrays: dict[str, np.ndarray], i: int, bev_shape: tuple[int, ...],
                   bev: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """Item ``i`` rebuilt from per-field arrays (row ``i`` of each; ``bits``: the bit-packed 0/1 raster of
    shape ``bev_shape``, unless ``bev`` gives the raster): fresh tensors, with ``occ_gt`` / ``psd_gt``
    the raster's first two channels. Shared by the in-memory and the on-disk caches."""
    item = {k: torch.from_numpy(np.array(v[i])) for k, v in arrays.items() if k != "bits"}
    if bev is None:
        bits = np.unpackbits(arrays["bits"][i], count=int(np.prod(bev_shape)))
        bev = torch.from_numpy(bits.reshape(bev_shape).astype(np.float32))
    item["bev"] = bev
    item["occ_gt"] = bev[0].clone()
    item["psd_gt"] = bev[1].clone()
    return item


def item_to_rows(item: dict[str, torch.Tensor]) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
    """An item as the caches keep it: its fields but the raster (and ``occ_gt`` / ``psd_gt``, the raster's
    first two channels) as arrays, and the raster bit-packed (``None`` when it is not 0/1). The inverse
    of :func:`item_from_rows`."""
    bev = item["bev"].numpy()
    fields = {k: v.numpy() for k, v in item.items() if k not in ("bev", "occ_gt", "psd_gt")}
    binary = ((bev == 0) | (bev == 1)).all()
    return fields, np.packbits(bev.astype(bool), axis=None) if binary else None


def store_key(description: dict) -> str:
    """The folder name of a store: a digest of ``description`` (JSON-serialisable), the store
    version and :func:`source_digest`."""
    text = json.dumps({"version": STORE_VERSION, "source": source_digest(), **description}, sort_keys=True,
                      default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


class ItemStore:
    """Items ``0 .. n-1`` of a dataset in memory-mapped files under ``folder`` (see the module docstring).

    Same interface as :class:`~multipark.dataset.torch_dataset.ItemCache`: :meth:`has`, :meth:`put`, :meth:`get`.

    Args:
        folder: the store's own folder (created), e.g. ``DATASET/.items/<store_key(...)>``.
        n: number of items.
    """

    def __init__(self, folder: str | os.PathLike, n: int):
        self.folder = Path(folder)
        self.n = n
        self._arrays: dict[str, np.ndarray] | None = None
        self._filled: np.ndarray | None = None
        self._bev_shape: tuple[int, ...] = ()
        self._raw: dict[int, dict[str, torch.Tensor]] = {}  # items whose raster is not 0/1: this process only
        self.folder.mkdir(parents=True, exist_ok=True)
        self._open()

    # -------------------------------------------------------------------------------- files
    def _layout_path(self) -> Path:
        return self.folder / "layout.json"

    def _open(self) -> bool:
        """Map the files when another process (or an earlier run) has created them; ``True`` if mapped."""
        if self._arrays is not None:
            return True
        try:
            layout = json.loads(self._layout_path().read_text())
        except (FileNotFoundError, ValueError):
            return False
        if layout.get("n") != self.n:
            raise RuntimeError(f"{self._layout_path()}: holds {layout.get('n')} items, the dataset has {self.n}")
        self._bev_shape = tuple(layout["bev_shape"])
        self._arrays = {k: np.load(self.folder / f"{k}.npy", mmap_mode="r+") for k in layout["fields"]}
        self._filled = np.load(self.folder / "filled.npy", mmap_mode="r+")
        return True

    def _create(self, bev_shape: tuple[int, ...], fields: dict[str, np.ndarray]) -> None:
        """Create the files from one item's field shapes (once, under the folder's lock)."""
        with open(self.folder / ".lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                if self._open():  # created meanwhile
                    return
                specs = {k: ((self.n,) + v.shape, v.dtype) for k, v in fields.items()}
                specs["bits"] = ((self.n, (int(np.prod(bev_shape)) + 7) // 8), np.dtype(np.uint8))
                for k, (shape, dtype) in specs.items():
                    np.lib.format.open_memmap(self.folder / f"{k}.npy", mode="w+", dtype=dtype, shape=shape).flush()
                np.lib.format.open_memmap(self.folder / "filled.npy", mode="w+", dtype=np.uint8,
                                          shape=(self.n,)).flush()
                tmp = self.folder / "layout.json.tmp"
                tmp.write_text(json.dumps({"n": self.n, "bev_shape": list(bev_shape), "fields": list(specs)}))
                tmp.replace(self._layout_path())  # the files exist before the layout names them
                self._open()
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)

    # -------------------------------------------------------------------------------- cache interface
    def has(self, i: int) -> bool:
        if i in self._raw:
            return True
        return self._open() and bool(self._filled[i])

    def put(self, i: int, item: dict[str, torch.Tensor]) -> None:
        """Keep item ``i`` (its ``occ_gt`` / ``psd_gt`` are the raster's first two channels)."""
        fields, bits = item_to_rows(item)
        if bits is None:
            self._raw[i] = {k: v.clone() for k, v in item.items()}
            return
        if self._arrays is None:
            self._create(tuple(item["bev"].shape), fields)
        a = self._arrays
        for k, v in fields.items():
            a[k][i] = v
        a["bits"][i] = bits
        self._filled[i] = 1  # after the data

    def get(self, i: int) -> dict[str, torch.Tensor]:
        """A fresh copy of item ``i`` (changing it leaves the store as it was)."""
        if i in self._raw:
            return {k: v.clone() for k, v in self._raw[i].items()}
        return item_from_rows(self._arrays, i, self._bev_shape)
