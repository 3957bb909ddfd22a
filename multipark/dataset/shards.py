"""Shard files and the dataset manifest.

A dataset directory holds ``dataset.json`` (format version, config and its digest) and
``shard-NNNNN.json.gz`` files, each written atomically and complete or absent: a killed run
resumes by generating the shards that are missing. A shard holds its scenes (scene JSON v1),
its samples (:mod:`multipark.dataset.samples`) and statistics (solved / dropped and why, the
scenes where the expert's time cap fired), and nothing that depends on the machine or the
clock: two builds of one config write byte-identical shards. How long the expert took is kept
beside each shard, in ``shard-NNNNN.timing.json``.

A shard is read for what it is, not only for whether it unzips: it must be the shard of its
index, built from the directory's config (its digest), with the scenes that index holds and
every field a reader needs. A shard that is not (damaged, foreign, incomplete) is refused with
one line naming the file and what is wrong, and ``multipark dataset`` regenerates it.
"""

from __future__ import annotations

import gzip
import json
import os
import zlib
from pathlib import Path

from multipark.dataset.config import DATASET_FORMAT_VERSION, DatasetConfig
from multipark.io.atomic import check_folder_writable, write_bytes_atomic, write_json_atomic
from multipark.io.errors import InputError

MANIFEST = "dataset.json"
SAMPLE_KINDS = ("full", "shift", "along")


def shard_path(root: str | os.PathLike, index: int) -> Path:
    return Path(root) / f"shard-{index:05d}.json.gz"


def timing_path(root: str | os.PathLike, index: int) -> Path:
    """Where the expert's wall times of shard ``index`` are kept (not in the shard: they vary)."""
    return Path(root) / f"shard-{index:05d}.timing.json"


def shard_bytes(shard: dict) -> bytes:
    """The file content of a shard: compact JSON, gzip without a time stamp (the same shard, the same bytes)."""
    text = json.dumps(shard, separators=(",", ":"), allow_nan=False).encode()
    return gzip.compress(text, compresslevel=6, mtime=0)


def write_shard(root: str | os.PathLike, index: int, shard: dict, timing: dict | None = None) -> None:
    """Write one shard atomically (gzip JSON), its timing file first when given."""
    if timing is not None:
        write_json_atomic(timing_path(root, index), timing)
    write_bytes_atomic(shard_path(root, index), shard_bytes(shard))


def _problem(shard, index: int, digest: str | None, scenes: int | None) -> tuple[str, str | None] | None:
    """What makes ``shard`` no valid shard ``index``: ``(reason, field)``, or ``None``."""
    if not isinstance(shard, dict):
        return "not a shard (expected a JSON object)", None
    if shard.get("version") != DATASET_FORMAT_VERSION:
        return f"unknown shard version {shard.get('version')!r} (expected {DATASET_FORMAT_VERSION})", "version"
    for name in ("shard", "digest", "scenes", "samples", "stats"):
        if name not in shard:
            return "missing: an incomplete shard", name
    if shard.get("shard") != index:
        return f"holds shard {shard.get('shard')!r}, expected {index}", "shard"
    if digest is not None and shard.get("digest") != digest:
        return (f"built from another dataset's config (digest {shard.get('digest')!r}, the directory's is "
                f"{digest!r})"), "digest"
    for name, kind in (("scenes", list), ("samples", list), ("stats", dict)):
        if not isinstance(shard.get(name), kind):
            return f"missing or not a {'list' if kind is list else 'mapping'}", name
    n = len(shard["scenes"])
    if scenes is not None and n != scenes:
        return f"holds {n} scenes, expected {scenes}", "scenes"
    for i, sc in enumerate(shard["scenes"]):
        if not isinstance(sc, dict) or not isinstance(sc.get("id"), str):
            return "not a scene with an id", f"scenes[{i}]"
    for i, s in enumerate(shard["samples"]):
        where = f"samples[{i}]"
        if not isinstance(s, dict):
            return "not a sample", where
        if isinstance(s.get("scene"), bool) or not isinstance(s.get("scene"), int) or not 0 <= s["scene"] < n:
            return f"scene index {s.get('scene')!r} is not one of the shard's {n} scenes", f"{where}.scene"
        if s.get("kind") not in SAMPLE_KINDS:
            return f"unknown kind {s.get('kind')!r}", f"{where}.kind"
        if not isinstance(s.get("start"), list) or len(s["start"]) != 3:
            return "expected [x, y, yaw]", f"{where}.start"
        sols = s.get("solutions")
        if not isinstance(sols, list) or not sols:
            return "expected a non-empty list", f"{where}.solutions"
        for j, sol in enumerate(sols):
            if not isinstance(sol, list) or not sol or not all(
                    isinstance(g, dict) and {"gear", "poses", "ds", "kappa"} <= set(g) for g in sol):
                return "expected a list of segments with gear, poses, ds and kappa", f"{where}.solutions[{j}]"
    st = shard["stats"]
    for name in ("scenes", "solved", "samples"):
        if isinstance(st.get(name), bool) or not isinstance(st.get(name), int):
            return "missing or not a whole number", f"stats.{name}"
    if st["scenes"] != n or st["samples"] != len(shard["samples"]):
        return "does not match the shard's scenes and samples", "stats"
    if not isinstance(st.get("kinds"), dict) or not isinstance(st.get("dropped"), list):
        return "missing kinds or dropped", "stats"
    if not all(isinstance(d, dict) and isinstance(d.get("reason"), str) for d in st["dropped"]):
        return "expected scene_id and reason per dropped scene", "stats.dropped"
    return None


def read_shard(root: str | os.PathLike, index: int, *, digest: str | None = None,
               scenes: int | None = None) -> dict:
    """Read one shard and check what it is.

    Args:
        root: the dataset directory.
        index: the shard's index.
        digest: the directory's config digest the shard must carry (not checked when ``None``).
        scenes: how many scenes the shard must hold (not checked when ``None``).

    Raises:
        InputError: one line naming the file (and the field): missing, damaged, another
            version, another index, another config, too few scenes, a missing field.
    """
    p = shard_path(root, index)
    try:
        with gzip.open(p, "rt", encoding="utf-8") as f:
            shard = json.load(f)
    except FileNotFoundError:
        raise InputError("missing shard", file=str(p)) from None
    except (OSError, EOFError, ValueError, zlib.error, RecursionError) as e:
        raise InputError(f"damaged shard: {' '.join(str(e).split())}", file=str(p)) from None
    problem = _problem(shard, index, digest, scenes)
    if problem is not None:
        raise InputError(problem[0], file=str(p), field=problem[1])
    return shard


def expected_scenes(config: DatasetConfig, index: int) -> int:
    """How many scenes shard ``index`` of ``config`` holds."""
    return max(0, min((index + 1) * config.shard_size, config.scenes) - index * config.shard_size)


def read_dataset_shard(root: str | os.PathLike, index: int, config: DatasetConfig | None = None,
                       digest: str | None = None) -> dict:
    """:func:`read_shard` with every check of the dataset directory ``root`` (its manifest's
    config and digest unless given)."""
    if config is None or digest is None:
        have_config, have_digest = read_manifest_digest(root)
        config, digest = config or have_config, digest or have_digest
    return read_shard(root, index, digest=digest, scenes=expected_scenes(config, index))


def shard_problem(root: str | os.PathLike, index: int, config: DatasetConfig) -> str | None:
    """``None`` when shard ``index`` exists and is a valid shard of ``config``; ``"missing"`` when it is
    absent; else the one-line reason (naming the file) why it must be regenerated."""
    try:
        read_shard(root, index, digest=config.digest(), scenes=expected_scenes(config, index))
        return None
    except InputError as e:
        return "missing" if e.reason == "missing shard" else str(e)


def shard_is_complete(root: str | os.PathLike, index: int, config: DatasetConfig | None = None) -> bool:
    """Whether the shard exists and is a valid shard of ``config`` (of the directory's manifest when ``None``)."""
    try:
        read_dataset_shard(root, index, config, config.digest() if config is not None else None)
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


def read_manifest_digest(root: str | os.PathLike) -> tuple[DatasetConfig, str]:
    """The config a dataset directory was built from and the digest its manifest records.

    The recorded digest is what the directory's shards carry, also where the config has gained
    fields since (its digest then differs from the recorded one).
    """
    man = Path(root) / MANIFEST
    try:
        have = json.loads(man.read_text())
    except FileNotFoundError:
        raise InputError("not a dataset directory (no dataset.json)", file=str(root)) from None
    except (OSError, ValueError) as e:
        raise InputError(f"unreadable manifest: {e}", file=str(man)) from None
    if not isinstance(have, dict):
        raise InputError("unreadable manifest: expected an object with format, digest and config", file=str(man))
    if have.get("format") != DATASET_FORMAT_VERSION:
        raise InputError(f"unknown dataset format {have.get('format')!r}", file=str(man), field="format")
    config = DatasetConfig.from_dict(have.get("config", {}), source=str(man))
    digest = have.get("digest")
    return config, digest if isinstance(digest, str) else config.digest()


def read_manifest(root: str | os.PathLike) -> DatasetConfig:
    """The config a dataset directory was built from."""
    return read_manifest_digest(root)[0]
