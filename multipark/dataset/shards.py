"""Shard files and the dataset manifest.

A dataset directory holds ``dataset.json`` (format version, config and its digest) and
``shard-NNNNN.json.gz`` files, each written atomically and complete or absent: a killed run
resumes by generating the shards that are missing. A shard holds its scenes (scene JSON v1),
its samples (:mod:`multipark.dataset.samples`) and statistics (solved / dropped and why, time).
"""

from __future__ import annotations

import gzip
import json
import os
from pathlib import Path

from multipark.dataset.config import DATASET_FORMAT_VERSION, DatasetConfig
from multipark.io.atomic import check_folder_writable, write_bytes_atomic, write_json_atomic
from multipark.io.errors import InputError

MANIFEST = "dataset.json"


def shard_path(root: str | os.PathLike, index: int) -> Path:
    return Path(root) / f"shard-{index:05d}.json.gz"


def write_shard(root: str | os.PathLike, index: int, shard: dict) -> None:
    """Write one shard atomically (gzip JSON)."""
    data = gzip.compress(json.dumps(shard, separators=(",", ":"), allow_nan=False).encode(), compresslevel=6)
    write_bytes_atomic(shard_path(root, index), data)


def read_shard(root: str | os.PathLike, index: int) -> dict:
    """Read one shard; a damaged file raises :class:`InputError` naming it."""
    p = shard_path(root, index)
    try:
        with gzip.open(p, "rt", encoding="utf-8") as f:
            shard = json.load(f)
    except FileNotFoundError:
        raise InputError("missing shard", file=str(p)) from None
    except (OSError, EOFError, ValueError) as e:
        raise InputError(f"damaged shard: {' '.join(str(e).split())}", file=str(p)) from None
    if not isinstance(shard, dict) or shard.get("version") != DATASET_FORMAT_VERSION:
        raise InputError("unknown shard version", file=str(p), field="version")
    return shard


def shard_is_complete(root: str | os.PathLike, index: int) -> bool:
    """Whether the shard exists and reads back (atomic writes make partial files impossible)."""
    try:
        read_shard(root, index)
        return True
    except InputError:
        return False


def check_dataset_dir(root: str | os.PathLike, config: DatasetConfig) -> bool:
    """Check, without writing anything, that ``root`` can hold the dataset of ``config``.

    Returns:
        Whether ``root`` already holds that dataset's manifest.

    Raises:
        InputError: as :func:`open_dataset_dir`.
    """
    root = Path(root)
    man = root / MANIFEST
    if root.exists() and not root.is_dir():
        raise InputError("exists and is not a directory", file=str(root))
    if man.exists():
        try:
            have = json.loads(man.read_text())
        except (OSError, ValueError) as e:
            raise InputError(f"unreadable manifest: {e}", file=str(man)) from None
        if not isinstance(have, dict) or not isinstance(have.get("config", {}), dict):
            raise InputError("unreadable manifest: expected an object with format, digest and config",
                             file=str(man))
        if have.get("format") != DATASET_FORMAT_VERSION:
            raise InputError(f"dataset format {have.get('format')!r} differs from {DATASET_FORMAT_VERSION}; "
                             "use another directory", file=str(man), field="format")
        if have.get("digest") != config.digest():
            diff = sorted(k for k, v in config.to_dict().items() if have.get("config", {}).get(k) != v)
            raise InputError(f"built from another config (differs in {', '.join(diff) or 'format'}); "
                             "use another directory or the same config", file=str(man), field="config")
        return True
    if root.exists() and any(root.iterdir()):
        raise InputError("not empty and holds no dataset manifest; refusing to write there", file=str(root))
    check_folder_writable(root)
    return False


def open_dataset_dir(root: str | os.PathLike, config: DatasetConfig) -> None:
    """Create ``root`` with its manifest, or check that an existing one was built from ``config``.

    Raises:
        InputError: the directory holds a dataset of another format version or config, or
            other files without a manifest.
    """
    if check_dataset_dir(root, config):
        return
    root = Path(root)
    man = root / MANIFEST
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create: {e.strerror}", file=str(root)) from None
    write_json_atomic(man, {"format": DATASET_FORMAT_VERSION, "digest": config.digest(), "config": config.to_dict()},
                      indent=1)


def read_manifest(root: str | os.PathLike) -> DatasetConfig:
    """The config a dataset directory was built from."""
    man = Path(root) / MANIFEST
    try:
        have = json.loads(man.read_text())
    except FileNotFoundError:
        raise InputError("not a dataset directory (no dataset.json)", file=str(root)) from None
    except (OSError, ValueError) as e:
        raise InputError(f"unreadable manifest: {e}", file=str(man)) from None
    if have.get("format") != DATASET_FORMAT_VERSION:
        raise InputError(f"unknown dataset format {have.get('format')!r}", file=str(man), field="format")
    return DatasetConfig.from_dict(have.get("config", {}), source=str(man))
