"""Camera image files beside a dataset's shards: one zip file per shard, one JPEG per sample and camera.

Layout of a camera folder (by default ``DATASET/cameras``)::

    cameras.json          the manifest: format, digest, the dataset's digest, JPEG quality, the rig
    shard-NNNNN.zip       the images of dataset shard NNNNN

A shard's zip file holds ``meta.json`` and, for sample ``i`` of the shard (its position in the
shard's ``samples`` list) and each camera of the rig, ``IIIII/CAMERA.jpg``: the camera's image
rendered at the sample's start pose (:mod:`multipark.camera.jpeg` says why JPEG). Members are
stored, not deflated again (JPEG bytes do not shrink), so one sample's images are read without
touching the others, and any unzip tool or image viewer opens them.

``meta.json`` ties the file to what it shows: the shard's index, the camera folder's digest (rig,
quality, dataset), the number of samples and a hash of their scene ids and start poses (a shard
regenerated with other samples makes its images stale), the camera names and image shapes. A file
is valid when it opens, its meta matches, it holds exactly the members it must and every member's
CRC-32 is right (:func:`camera_file_problem`); any other file is reported in one line and
re-rendered (:mod:`multipark.dataset.camera_engine`).

Files are written atomically, with fixed zip time stamps and attributes: the same shard, rig,
quality and seeds give the same bytes.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

from multipark.camera.rig import Rig
from multipark.io.atomic import write_bytes_atomic, write_json_atomic
from multipark.io.errors import InputError

CAMERA_FORMAT_VERSION = 1  # bump when the renderer or the file layout changes what a file holds
CAMERA_DIR = "cameras"
CAMERA_MANIFEST = "cameras.json"
META = "meta.json"
SEED_TAG = 0xCA3E7A  # keeps the image generators apart from the dataset's own draws
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # the earliest zip time stamp: files do not depend on the clock


@dataclass(frozen=True)
class CameraDataSpec:
    """What a camera folder holds: the images of one dataset, by one rig, at one JPEG quality."""

    rig: Rig
    quality: int  # JPEG quality, 1 … 100
    dataset_digest: str  # the dataset manifest's digest (multipark.dataset.shards)

    def to_dict(self) -> dict:
        return {"format": CAMERA_FORMAT_VERSION, "dataset_digest": self.dataset_digest, "quality": self.quality,
                "rig": self.rig.to_dict()}

    def digest(self) -> str:
        """A short hash of everything that changes the images."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()[:16]


def default_camera_dir(root: str | os.PathLike) -> Path:
    """The camera folder of the dataset directory ``root``."""
    return Path(root) / CAMERA_DIR


def camera_path(camera_dir: str | os.PathLike, index: int) -> Path:
    """The camera file of dataset shard ``index``."""
    return Path(camera_dir) / f"shard-{index:05d}.zip"


def image_seed(dataset_seed: int, shard: int, sample: int) -> list[int]:
    """The ``numpy.random.default_rng`` seed of sample ``sample`` of shard ``shard``'s images."""
    return [int(dataset_seed), int(shard), int(sample), SEED_TAG]


def samples_key(shard: dict) -> str:
    """A short hash of a dataset shard's samples as the images see them: scene ids and start poses, in order."""
    scenes = shard["scenes"]
    rows = [[scenes[s["scene"]]["id"], [round(float(v), 5) for v in s["start"]]] for s in shard["samples"]]
    return hashlib.sha256(json.dumps(rows, separators=(",", ":")).encode()).hexdigest()[:16]


def member_name(sample: int, camera: str) -> str:
    """The zip member of one sample's image of one camera."""
    return f"{sample:05d}/{camera}.jpg"


def file_meta(spec: CameraDataSpec, index: int, shard: dict) -> dict:
    """The ``meta.json`` of shard ``index``'s camera file."""
    return {"format": CAMERA_FORMAT_VERSION, "shard": index, "digest": spec.digest(),
            "samples": len(shard["samples"]), "samples_key": samples_key(shard),
            "cameras": list(spec.rig.names), "image_shapes": [list(c.shape) for c in spec.rig.cameras]}


def _info(name: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name, date_time=_ZIP_TIME)
    info.compress_type = zipfile.ZIP_STORED
    info.create_system = 3
    info.external_attr = 0o644 << 16
    return info


def camera_file_bytes(meta: dict, images: list[list[bytes]]) -> bytes:
    """A camera file's content: ``meta.json``, then each sample's JPEGs (``images[i][c]``, rig order)."""
    names = meta["cameras"]
    if len(images) != meta["samples"] or any(len(row) != len(names) for row in images):
        raise ValueError(f"expected {meta['samples']} samples of {len(names)} images")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr(_info(META), json.dumps(meta, sort_keys=True, separators=(",", ":")))
        for i, row in enumerate(images):
            for name, data in zip(names, row):
                zf.writestr(_info(member_name(i, name)), data)
    return buf.getvalue()


def write_camera_file(camera_dir: str | os.PathLike, index: int, meta: dict, images: list[list[bytes]]) -> None:
    """Write shard ``index``'s camera file atomically."""
    write_bytes_atomic(camera_path(camera_dir, index), camera_file_bytes(meta, images))


def _read_meta(zf: zipfile.ZipFile, path: Path) -> dict:
    try:
        meta = json.loads(zf.read(META))
    except KeyError:
        raise InputError(f"damaged camera file: no {META}", file=str(path)) from None
    except (ValueError, zipfile.BadZipFile, zlib.error, OSError) as e:
        raise InputError(f"damaged camera file: {' '.join(str(e).split())}", file=str(path)) from None
    if not isinstance(meta, dict):
        raise InputError(f"damaged camera file: {META} is not an object", file=str(path))
    return meta


def _check_meta(meta: dict, path: Path, want: dict) -> None:
    if meta.get("format") != CAMERA_FORMAT_VERSION:
        raise InputError(f"camera file format {meta.get('format')!r}, expected {CAMERA_FORMAT_VERSION}",
                         file=str(path), field="format")
    what = {"shard": "holds the images of shard {have!r}, expected {want!r}",
            "digest": "rendered for another camera folder (digest {have!r}, expected {want!r}: another rig, "
                      "quality or dataset)",
            "samples": "holds {have!r} samples, the shard {want!r}",
            "samples_key": "shows other samples than the shard holds (the shard was regenerated)",
            "cameras": "holds cameras {have!r}, the rig {want!r}",
            "image_shapes": "holds images of shapes {have!r}, the rig's are {want!r}"}
    for key, text in what.items():
        if meta.get(key) != want[key]:
            raise InputError(text.format(have=meta.get(key), want=want[key]), file=str(path), field=key)


def check_camera_file(camera_dir: str | os.PathLike, index: int, want: dict, *, crc: bool = True) -> None:
    """Check that shard ``index``'s camera file is the one ``want`` (its :func:`file_meta`) describes.

    Args:
        crc: also read every member and check its CRC-32 (the whole file is read).

    Raises:
        InputError: one line naming the file: missing, damaged, stale or foreign.
    """
    path = camera_path(camera_dir, index)
    try:
        with zipfile.ZipFile(path) as zf:
            meta = _read_meta(zf, path)
            _check_meta(meta, path, want)
            names = set(zf.namelist())
            expected = {META} | {member_name(i, c) for i in range(want["samples"]) for c in want["cameras"]}
            if names != expected:
                extra, missing = sorted(names - expected), sorted(expected - names)
                detail = f"missing {missing[0]}" if missing else f"unexpected {extra[0]}"
                raise InputError(f"incomplete camera file ({detail})", file=str(path))
            bad = zf.testzip() if crc else None
            if bad is not None:
                raise InputError(f"damaged camera file: bad CRC-32 in {bad}", file=str(path))
    except InputError:
        raise
    except FileNotFoundError:
        raise InputError("missing camera file", file=str(path)) from None
    except (zipfile.BadZipFile, zlib.error, OSError, EOFError, ValueError) as e:
        raise InputError(f"damaged camera file: {' '.join(str(e).split())}", file=str(path)) from None


def camera_file_problem(camera_dir: str | os.PathLike, index: int, want: dict) -> str | None:
    """``None`` for a valid camera file (:func:`check_camera_file`), ``"missing"`` when absent, else the
    one-line reason (naming the file) why it must be rendered again."""
    try:
        check_camera_file(camera_dir, index, want)
        return None
    except InputError as e:
        return "missing" if e.reason == "missing camera file" else str(e)


@contextlib.contextmanager
def _read_errors(path: Path):
    """Turn what reading the camera file ``path`` raises into one-line :class:`InputError` s naming it."""
    try:
        yield
    except FileNotFoundError:
        raise InputError("missing camera file", file=str(path)) from None
    except KeyError as e:
        raise InputError(f"incomplete camera file (missing {e.args[0]})", file=str(path)) from None
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError) as e:
        raise InputError(f"damaged camera file: {' '.join(str(e).split())}", file=str(path)) from None
    except OSError as e:
        raise InputError(f"cannot read camera file: {e.strerror or e}", file=str(path)) from None


class CameraFileReader:
    """Reads samples' JPEG bytes from camera files, keeping up to ``max_open`` of them open.

    Opening a zip file parses its whole central directory (four members a sample, some two thousand
    a shard), which costs more than reading one sample's images; a training epoch reads every sample
    once in random order, so a reader keeps the files it opened (the least recently used closed past
    ``max_open``). A file replaced on disk while open is still read from the copy that was opened
    (the dataset's files are checked when it is opened, and do not change while it trains).
    Pickled (a data-loader worker started by spawn), or used in a forked process, it starts with
    none open, so that no two processes share a file offset. One reader per thread.
    """

    def __init__(self, max_open: int = 256) -> None:
        if max_open < 1:
            raise ValueError(f"max_open must be at least 1, got {max_open}")
        self.max_open = max_open
        self._open: dict[Path, zipfile.ZipFile] = {}  # least recently used first
        self._pid = os.getpid()  # the process whose files ``_open`` holds

    def read(self, camera_dir: str | os.PathLike, index: int, sample: int, cameras: tuple[str, ...]) -> list[bytes]:
        """The JPEG bytes of one sample's images, in ``cameras`` order (each member's CRC-32 checked on reading).

        Raises:
            InputError: the file is missing, unreadable or damaged (naming it).
        """
        path = camera_path(camera_dir, index)
        try:
            with _read_errors(path):
                zf = self._zip(path)
                return [zf.read(member_name(sample, c)) for c in cameras]
        except InputError:
            self._drop(path)  # opened anew next time
            raise

    def _zip(self, path: Path) -> zipfile.ZipFile:
        if self._pid != os.getpid():  # forked: the parent's files are the parent's
            self._open, self._pid = {}, os.getpid()
        zf = self._open.pop(path, None)
        if zf is None:
            while len(self._open) >= self.max_open:
                self._open.pop(next(iter(self._open))).close()
            zf = zipfile.ZipFile(path)
        self._open[path] = zf  # now the most recently used
        return zf

    def _drop(self, path: Path) -> None:
        zf = self._open.pop(path, None)
        if zf is not None:
            zf.close()

    def close(self) -> None:
        """Close every open file."""
        while self._open:
            self._open.popitem()[1].close()

    def __getstate__(self) -> dict:
        return {"max_open": self.max_open, "_open": {}, "_pid": -1}


# ---------------------------------------------------------------------------------------- manifest
def read_camera_manifest(camera_dir: str | os.PathLike) -> dict:
    """The manifest of a camera folder (``format``, ``digest``, ``dataset_digest``, ``quality``, ``rig``).

    Raises:
        InputError: no manifest, or an unreadable one.
    """
    man = Path(camera_dir) / CAMERA_MANIFEST
    try:
        have = json.loads(man.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("no camera images here (no cameras.json); render them with multipark camera-data",
                         file=str(camera_dir)) from None
    except (OSError, ValueError) as e:
        raise InputError(f"unreadable camera manifest: {' '.join(str(e).split())}", file=str(man)) from None
    keys = ("format", "digest", "dataset_digest", "quality", "rig")
    if not isinstance(have, dict) or any(k not in have for k in keys):
        raise InputError(f"unreadable camera manifest: expected an object with {', '.join(keys)}", file=str(man))
    if have["format"] != CAMERA_FORMAT_VERSION:
        raise InputError(f"camera format {have['format']!r} differs from {CAMERA_FORMAT_VERSION}; render into "
                         "another folder", file=str(man), field="format")
    return have


def open_camera_dir(camera_dir: str | os.PathLike, spec: CameraDataSpec) -> None:
    """Create a camera folder with its manifest, or check that an existing one holds ``spec``'s images.

    Raises:
        InputError: the folder holds the images of another rig, quality or dataset (named), or other
            files without a manifest.
    """
    root = Path(camera_dir)
    man = root / CAMERA_MANIFEST
    if root.exists() and not root.is_dir():
        raise InputError("exists and is not a directory", file=str(root))
    if man.exists():
        have = read_camera_manifest(root)
        if have["digest"] != spec.digest():
            want = spec.to_dict()
            diff = [k for k in ("dataset_digest", "quality", "rig") if have.get(k) != want[k]]
            names = {"dataset_digest": "dataset", "quality": "JPEG quality", "rig": "rig"}
            raise InputError(f"holds the images of another {' and '.join(names[k] for k in diff) or 'format'}; "
                             "render into another folder (--out) or with the same settings", file=str(man))
        return
    if root.exists() and any(root.iterdir()):
        raise InputError("not empty and holds no camera manifest; refusing to write there", file=str(root))
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create: {e.strerror or e}", file=str(root)) from None
    write_json_atomic(man, {**spec.to_dict(), "digest": spec.digest()}, indent=1)
