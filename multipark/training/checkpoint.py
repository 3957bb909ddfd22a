"""Checkpoints: written atomically, holding everything an exact resume needs.

A checkpoint is a ``torch.save`` dict with ``model`` (state dict of the bare model),
``optimizer``, ``scheduler``, ``step`` (optimizer steps done), ``config``
(:meth:`TrainConfig.to_dict`), ``rng`` (one entry per rank: torch, CUDA, numpy and python
generator states) and ``format`` (version of this layout).
"""

from __future__ import annotations

import io
import random
from pathlib import Path

import numpy as np
import torch

from multipark.io.atomic import write_bytes_atomic
from multipark.model.build import build_model
from multipark.model.multipark_model import MultiPark
from multipark.training.config import TrainConfig

FORMAT = 1


def rng_state() -> dict:
    """This process's generator states."""
    state = {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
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
    """Read a checkpoint dict.

    Raises:
        FileNotFoundError: no such file; ValueError: not a MultiPark checkpoint.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    state = torch.load(path, map_location=map_location, weights_only=False)
    if not isinstance(state, dict) or "model" not in state or "config" not in state:
        raise ValueError(f"{path}: not a MultiPark checkpoint")
    return state


def load_model(checkpoint_path: str | Path, device: str | torch.device = "cpu") -> tuple[MultiPark, TrainConfig]:
    """The trained model (in eval mode, on ``device``) and its training config."""
    state = load_checkpoint(checkpoint_path, map_location=device)
    config = TrainConfig.from_dict(state["config"])
    model = build_model(config.model)
    model.load_state_dict(state["model"])
    return model.to(device).eval(), config
