"""Exported weights: the small file ``multipark plan`` and :func:`multipark.model.load.load_model` read."""

from __future__ import annotations

import io
from pathlib import Path

from multipark.io.atomic import write_bytes_atomic
from multipark.training.checkpoint import load_checkpoint

EXPORTED_KEYS = ("format", "model", "config", "step")


def export_weights(checkpoint: str | Path, out: str | Path) -> None:
    """Write the model state and config of a checkpoint (no optimizer or generator state) atomically."""
    import torch

    state = load_checkpoint(checkpoint)
    buf = io.BytesIO()
    torch.save({k: state[k] for k in EXPORTED_KEYS if k in state}, buf)
    write_bytes_atomic(out, buf.getvalue())
