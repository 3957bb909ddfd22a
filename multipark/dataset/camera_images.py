"""Reading the camera images of dataset samples for :class:`multipark.dataset.torch_dataset.ShardDataset`,
and keeping their JPEG bytes in memory (:class:`JpegStore`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from multipark.camera.jpeg import decode_jpeg
from multipark.camera.rig import rig_from_dict
from multipark.dataset.camera_files import (
    CAMERA_FORMAT_VERSION,
    CameraFileReader,
    camera_path,
    check_camera_file,
    default_camera_dir,
    read_camera_manifest,
    samples_key,
)
from multipark.dataset.shards import read_manifest_digest
from multipark.io.errors import InputError


class CameraImages:
    """The camera folders of one or more dataset directories, checked against them.

    Args:
        roots: dataset directories.
        camera_dirs: each root's camera folder (default ``ROOT/cameras``).

    Raises:
        InputError: a folder without camera images, images of another dataset, rigs that differ
            between the folders, or cameras of different image sizes (they are stacked).
    """

    def __init__(self, roots: list, camera_dirs: list | None = None) -> None:
        dirs = [default_camera_dir(r) for r in roots] if camera_dirs is None else [Path(d) for d in camera_dirs]
        if len(dirs) != len(roots):
            raise InputError(f"{len(dirs)} camera folders for {len(roots)} dataset directories")
        self.dirs: tuple[Path, ...] = tuple(dirs)
        self.digests: list[str] = []
        layout = None
        for root, d in zip(roots, dirs):
            man = read_camera_manifest(d)
            _, dataset_digest = read_manifest_digest(root)
            if man["dataset_digest"] != dataset_digest:
                raise InputError(f"holds the images of another dataset (digest {man['dataset_digest']!r}, the "
                                 f"dataset's is {dataset_digest!r}); render them again", file=str(d))
            rig = rig_from_dict(man["rig"], source=str(d))
            here = (rig.names, tuple(c.shape for c in rig.cameras))
            if layout is not None and here != layout:
                raise InputError(f"holds cameras {list(here[0])} of sizes {list(here[1])}, another folder "
                                 f"{list(layout[0])} of sizes {list(layout[1])}", file=str(d))
            if len(set(here[1])) != 1:
                raise InputError(f"the rig's cameras differ in image size ({list(here[1])}); a batch stacks them",
                                 file=str(d))
            layout = here
            self.digests.append(man["digest"])
        self.names: tuple[str, ...] = layout[0]
        self.shape: tuple[int, int] = layout[1][0]
        self._reader = CameraFileReader()  # files kept open between samples

    def check_shard(self, root: int, index: int, shard: dict) -> None:
        """Check that shard ``index`` of root ``root`` has its camera file (without reading its images).

        Raises:
            InputError: one line naming the file: missing (with the command that renders it), stale,
                foreign or damaged.
        """
        want = {"format": CAMERA_FORMAT_VERSION, "shard": index, "digest": self.digests[root],
                "samples": len(shard["samples"]), "samples_key": samples_key(shard), "cameras": list(self.names),
                "image_shapes": [list(self.shape)] * len(self.names)}
        try:
            check_camera_file(self.dirs[root], index, want, crc=False)
        except InputError as e:
            if e.reason == "missing camera file":
                raise InputError("missing camera file; render it with multipark camera-data",
                                 file=e.file) from None
            raise

    def jpegs(self, root: int, index: int, sample: int) -> list[bytes]:
        """One sample's JPEG bytes, rig order."""
        return self._reader.read(self.dirs[root], index, sample, self.names)

    def decode(self, jpegs: list[bytes], ref: tuple[int, int, int]) -> torch.Tensor:
        """``(C, 3, H, W)`` uint8 from one sample's JPEG bytes (``ref``: its root, shard and sample, for errors)."""
        try:
            imgs = [decode_jpeg(b) for b in jpegs]
        except ValueError as e:
            raise InputError(f"sample {ref[2]}: {e}", file=str(camera_path(self.dirs[ref[0]], ref[1]))) from None
        if any(im.shape[:2] != self.shape for im in imgs):
            raise InputError(f"sample {ref[2]}: an image is not {self.shape[0]}x{self.shape[1]}",
                             file=str(camera_path(self.dirs[ref[0]], ref[1])))
        return torch.from_numpy(np.ascontiguousarray(np.stack(imgs).transpose(0, 3, 1, 2)))



class JpegStore:
    """Each sample's JPEG bytes, kept in memory for later epochs, appended into large blocks.

    One block of 16 MB holds some 600 samples of the default rig: long-lived objects of a few
    kilobytes per image, made between an item's large temporary arrays, would fragment the C
    heap (as the item cache's per-item arrays did, :class:`multipark.dataset.torch_dataset.ItemCache`).
    """

    BLOCK = 16 << 20  # bytes per block; a sample larger than that gets a block of its own

    def __init__(self) -> None:
        self._blocks: list[bytearray] = []
        self._used = 0  # bytes used of the last block
        self._index: dict[tuple[int, int, int], tuple[int, int, tuple[int, ...]]] = {}  # key -> block, offset, sizes

    def __len__(self) -> int:
        return len(self._index)

    def get(self, key: tuple[int, int, int]) -> list[bytes] | None:
        """The JPEG bytes kept under ``key`` (a sample's root, shard and index), or ``None``."""
        if key not in self._index:
            return None
        b, offset, sizes = self._index[key]
        view = memoryview(self._blocks[b])
        out = []
        for n in sizes:
            out.append(bytes(view[offset:offset + n]))
            offset += n
        return out

    def put(self, key: tuple[int, int, int], jpegs: list[bytes]) -> None:
        """Keep one sample's JPEG bytes under ``key``."""
        total = sum(len(j) for j in jpegs)
        if not self._blocks or self._used + total > len(self._blocks[-1]):
            self._blocks.append(bytearray(max(self.BLOCK, total)))
            self._used = 0
        block, offset = self._blocks[-1], self._used
        for j in jpegs:
            block[self._used:self._used + len(j)] = j
            self._used += len(j)
        self._index[key] = (len(self._blocks) - 1, offset, tuple(len(j) for j in jpegs))
