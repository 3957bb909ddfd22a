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
from multipark.io.errors import InputError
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
        FileNotFoundError: no such file; InputError (a ValueError): a folder, or a file that is
            not a MultiPark checkpoint (not a torch file, or one without model and config).
    """
    path = Path(path)
    if path.is_dir():
        raise InputError("is a directory, expected a checkpoint file", file=str(path))
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    try:
        state = torch.load(path, map_location=map_location, weights_only=False)
    except Exception as e:  # unpickling raises many types (UnpicklingError, RuntimeError, EOFError, ...)
        raise InputError(f"not a MultiPark checkpoint ({type(e).__name__}: {_short(e)})", file=str(path)) from None
    if (not isinstance(state, dict) or "model" not in state or not isinstance(state.get("config"), dict)):
        raise InputError("not a MultiPark checkpoint (no model weights and training config)", file=str(path))
    return state


def load_model(checkpoint_path: str | Path, device: str | torch.device = "cpu") -> tuple[MultiPark, TrainConfig]:
    """The trained model (in eval mode, on ``device``) and its training config.

    Raises:
        FileNotFoundError: no such file; InputError: not a usable MultiPark checkpoint.
    """
    state = load_checkpoint(checkpoint_path, map_location=device)
    try:
        config = TrainConfig.from_dict(state["config"])
    except (TypeError, ValueError, ArithmeticError) as e:
        raise InputError(f"unusable training config: {_short(e)}", file=str(checkpoint_path)) from None
    model = build_model(config.model)
    try:
        model.load_state_dict(state["model"])
    except (RuntimeError, TypeError, AttributeError) as e:
        raise InputError(f"the weights do not fit the model of its config: {_short(e)}",
                         file=str(checkpoint_path)) from None
    return model.to(device).eval(), config


def _short(e: BaseException, limit: int = 160) -> str:
    text = " ".join(str(e).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."
