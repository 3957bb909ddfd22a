"""Loading a trained network for inference: its weights, its model config and the vehicle it plans for.

Reads a training checkpoint or an exported weights file (``multipark train --export``) as data
(:func:`multipark.io.torch_file.read_torch_file`); nothing here depends on the training package,
so a planner can run where training code is not wanted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from multipark.io.errors import InputError
from multipark.io.torch_file import read_torch_file, short_text
from multipark.model.build import build_model
from multipark.model.config import ModelConfig, check_model_values
from multipark.vehicle import Vehicle


@dataclass
class LoadedModel:
    """A network ready to plan, with what it was trained for."""

    model: nn.Module  # in eval mode, on the requested device
    config: ModelConfig  # its architecture and input rasters
    vehicle: Vehicle  # the vehicle its training paths were planned for
    step: int | None  # optimizer steps it was trained for, when the file says


def vehicle_of(d: object) -> Vehicle:
    """The vehicle of a training config's ``vehicle`` mapping (``{}`` = the default vehicle).

    Raises:
        ValueError: not a mapping, unknown fields, or values that no vehicle has.
    """
    if not isinstance(d, dict):
        raise ValueError(f"vehicle: expected a mapping, got {type(d).__name__}")
    unknown = sorted(set(d) - set(Vehicle.__dataclass_fields__))
    if unknown:
        raise ValueError(f"vehicle: unknown field(s) {', '.join(unknown)}")
    for k, v in d.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"vehicle.{k} must be a number, got {v!r}")
        if v < 0 or (v == 0 and not k.endswith("overhang")):
            raise ValueError(f"vehicle.{k} must be {'>= 0' if k.endswith('overhang') else 'positive'}, got {v}")
    return Vehicle.from_dict(d) if d else Vehicle()


def load_model(path: str | Path, device: str | torch.device = "cpu") -> LoadedModel:
    """The network of a checkpoint or weights file, in eval mode on ``device``.

    Raises:
        FileNotFoundError: no such file.
        InputError: not a MultiPark checkpoint, an unusable config, or weights that do not fit it.
    """
    state = read_torch_file(path, map_location=str(device))
    config = state.get("config")
    if "model" not in state or not isinstance(config, dict) or not isinstance(config.get("model"), dict):
        raise InputError("not a MultiPark checkpoint (no model weights and model config)", file=str(path))
    try:
        check_model_values(config["model"])
        model_config = ModelConfig.from_dict(config["model"])
        vehicle = vehicle_of(config.get("vehicle", {}))
    except (TypeError, ValueError, ArithmeticError) as e:
        raise InputError(f"unusable model config: {short_text(e)}", file=str(path)) from None
    model = build_model(model_config)
    try:
        model.load_state_dict(state["model"])
    except (RuntimeError, TypeError, AttributeError) as e:
        raise InputError(f"the weights do not fit the model of its config: {short_text(e)}", file=str(path)) from None
    step = state.get("step")
    return LoadedModel(model=model.to(device).eval(), config=model_config, vehicle=vehicle,
                       step=int(step) if isinstance(step, int) else None)
