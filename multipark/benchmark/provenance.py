"""What a benchmark output was made from, named by content, so that a copy is as up to date as the original.

Every plan, score, drive and timing file of a benchmark records the digests of its sources (the
scene file it planned, the weights that planned it) in its ``benchmark`` record, and is up to
date exactly when those digests are the current sources' ones. A file's age plays no part: the
results kept in the repository (:mod:`multipark.benchmark.store`), checked out on another
machine with new modification times, stay valid for the very weights and scenes they were
made from, and a retrained run or a regenerated suite makes them stale.

- scenes: the SHA-256 of the scene file's bytes;
- weights: the SHA-256 of a checkpoint's training config, step and model tensors (names, dtypes,
  shapes and bytes), so that a training checkpoint and the same weights stripped of the
  optimizer state (as the store keeps them) have one digest.
"""

from __future__ import annotations

import hashlib
import json
from functools import lru_cache
from pathlib import Path

from multipark.benchmark.layout import Layout
from multipark.benchmark.spec import EXPERT


def _stamp(path: Path) -> tuple[str, int, int]:
    st = path.stat()
    return str(path.resolve()), st.st_size, st.st_mtime_ns


@lru_cache(maxsize=256)
def _file_digest(key: tuple[str, int, int]) -> str:
    h = hashlib.sha256()
    with open(key[0], "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:16]


def file_digest(path: str | Path) -> str:
    """The SHA-256 of a file's bytes (16 hex digits); memoised on its path, size and modification time."""
    return _file_digest(_stamp(Path(path)))


@lru_cache(maxsize=64)
def _weights_digest(key: tuple[str, int, int]) -> str:
    import torch

    from multipark.training.checkpoint import load_checkpoint

    state = load_checkpoint(key[0])
    h = hashlib.sha256()
    h.update(json.dumps(state["config"], sort_keys=True).encode())
    h.update(str(int(state.get("step", -1))).encode())
    for name, t in sorted(state["model"].items()):
        t = t.detach().contiguous().cpu()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}".encode())
        if t.numel():
            h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()[:16]


def weights_digest(path: str | Path) -> str:
    """The digest of a checkpoint's config, step and model tensors (module docstring); memoised like
    :func:`file_digest`."""
    return _weights_digest(_stamp(Path(path)))


def sources(layout: Layout, run: str, scene_file: Path) -> dict[str, str] | None:
    """The digests a plan, score or drive file of ``run`` (a run folder, or ``expert``) on ``scene_file`` must
    record to be up to date; ``None`` while a source is missing (the run is not trained)."""
    scene_file = Path(scene_file)
    if not scene_file.exists():
        return None
    out = {"scenes": file_digest(scene_file)}
    if run != EXPERT:
        ckpt = layout.checkpoint(run)
        if not ckpt.exists():
            return None
        out["weights"] = weights_digest(ckpt)
    return out


def recorded_sources(obj: object) -> object:
    """The ``benchmark.sources`` record of a loaded output file (``None`` when it has none)."""
    return ((obj.get("benchmark") or {}).get("sources")) if isinstance(obj, dict) else None
