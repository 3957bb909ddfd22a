"""Checkpoints: written atomically, holding everything an exact resume needs, read as data.

A checkpoint is a ``torch.save`` dict with ``model`` (state dict of the bare model),
``optimizer``, ``scheduler``, ``step`` (optimizer steps done), ``config``
(:meth:`TrainConfig.to_dict`), ``rng`` (one entry per rank: torch, CUDA, numpy and python
generator states, as tensors and plain values) and ``format`` (version of this layout). Every
entry is a tensor or a plain value, so the file loads with ``torch.load(weights_only=True)``
(:mod:`multipark.io.torch_file`) and a crafted file cannot run code. Loading a network for
inference is :func:`multipark.model.load.load_model`.

Format 2 (this one) stores the numpy generator state as a tensor; format 1 stored numpy
arrays, which a data-only load refuses, so a format-1 run cannot be resumed (its exported
weights still load).
"""

from __future__ import annotations

import io
import random
from pathlib import Path

import numpy as np
import torch

from multipark.io.atomic import write_bytes_atomic
from multipark.io.errors import InputError
from multipark.io.torch_file import read_torch_file
from multipark.training.config import TrainConfig

FORMAT = 2


def rng_state() -> dict:
    """This process's generator states, as tensors and plain values (loadable with ``weights_only=True``)."""
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    version, mt, gauss_next = random.getstate()
    state = {"torch": torch.get_rng_state(),
             "numpy": {"kind": str(kind), "keys": torch.from_numpy(np.asarray(keys, dtype=np.int64)), "pos": int(pos),
                       "has_gauss": int(has_gauss), "cached_gaussian": float(gauss)},
             "python": {"version": int(version), "state": torch.tensor(mt, dtype=torch.int64),
                        "gauss_next": gauss_next}}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict) -> None:
    """Restore the states :func:`rng_state` returned."""
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state((n["kind"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"],
                         n["cached_gaussian"]))
    p = state["python"]
    random.setstate((p["version"], tuple(int(v) for v in p["state"].tolist()), p["gauss_next"]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def save_checkpoint(path: str | Path, model: torch.nn.Module, optimizer, scheduler, step: int,
                    config: TrainConfig, rng: list[dict]) -> None:
    """Write a checkpoint atomically (a crash leaves the previous file intact)."""
    payload = {"format": FORMAT, "model": model.state_dict(), "optimizer": optimizer.state_dict(),
               "scheduler": scheduler.state_dict(), "step": int(step), "config": config.to_dict(), "rng": rng}
    buf = io.BytesIO()
    torch.save(payload, buf)
    write_bytes_atomic(path, buf.getvalue())


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """Read a checkpoint dict (as data: see the module docstring).

    Raises:
        FileNotFoundError: no such file; InputError (a ValueError): a folder, or a file that is
            not a MultiPark checkpoint (not a torch file, one holding code, or one without model and config).
    """
    path = Path(path)
    if not path.is_dir() and not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    state = read_torch_file(path, map_location=str(map_location))
    if "model" not in state or not isinstance(state.get("config"), dict):
        raise InputError("not a MultiPark checkpoint (no model weights and training config)", file=str(path))
    return state
