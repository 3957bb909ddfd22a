"""Starting a fresh run from another run's weights (``TrainConfig.init_from``).

Every tensor of the checkpoint whose name and shape match the new model's is copied into it; the
rest keep their fresh initialisation. The use it is made for: a camera-mode model started from the
shipped raster model. Its decoder, heads and BEV encoder (all but the encoder's first
convolution, which reads 33 camera-feature channels instead of 3 rasters) match and start
trained; the image backbone starts from scratch. Optimizer state and step are not taken: the run
starts at step 0 with its own schedule.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from multipark.io.errors import InputError
from multipark.io.torch_file import read_torch_file

ASSETS = Path(__file__).resolve().parent.parent / "assets"  # the shipped checkpoints


def resolve_init_path(path: str | Path) -> Path:
    """``path`` if it exists, else the shipped checkpoint of that file name (``multipark/assets/NAME``).

    Raises:
        FileNotFoundError: neither exists.
    """
    p = Path(path)
    if p.exists():
        return p
    shipped = ASSETS / p.name
    if p.name == str(path) and shipped.exists():
        return shipped
    raise FileNotFoundError(f"init_from: no such file: {path} (nor a shipped checkpoint of that name in {ASSETS})")


@dataclass(frozen=True)
class WarmStart:
    """What :func:`warm_start` copied."""

    copied: int  # tensors copied
    skipped_shape: tuple[str, ...]  # same name, other shape (kept fresh)
    fresh: tuple[str, ...]  # the model's tensors the file does not have (kept fresh)

    def summary(self, path: str | Path) -> str:
        """One line for the training log."""
        return (f"init_from {path}: {self.copied} tensors copied, {len(self.skipped_shape)} of another shape and "
                f"{len(self.fresh)} new kept fresh")


def warm_start(model: nn.Module, path: str | Path) -> WarmStart:
    """Copy ``path``'s tensors of matching name and shape into ``model`` (see the module docstring).

    ``path``: a file, or the file name of a shipped checkpoint (:func:`resolve_init_path`).

    Raises:
        FileNotFoundError: no such file.
        InputError: not a MultiPark checkpoint, or no tensor matches.
    """
    path = resolve_init_path(path)
    state = read_torch_file(path, map_location="cpu")
    weights = state.get("model") if isinstance(state, dict) else None
    if not isinstance(weights, dict):
        raise InputError("not a MultiPark checkpoint (no model weights)", file=str(path), field="init_from")
    own = model.state_dict()
    take, other = {}, []
    for name, tensor in weights.items():
        if name in own and isinstance(tensor, torch.Tensor):
            if tuple(tensor.shape) == tuple(own[name].shape):
                take[name] = tensor
            else:
                other.append(name)
    if not take:
        raise InputError("no tensor of this file matches the model in name and shape", file=str(path),
                         field="init_from")
    with torch.no_grad():
        for name, tensor in take.items():
            own[name].copy_(tensor.to(own[name].dtype))
    fresh = tuple(sorted(set(own) - set(take) - set(other)))
    return WarmStart(copied=len(take), skipped_shape=tuple(sorted(other)), fresh=fresh)
