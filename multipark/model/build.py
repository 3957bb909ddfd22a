"""Build functions (kept apart from the modules, DETR-style)."""

from __future__ import annotations

from multipark.model.anchors import AnchorSet
from multipark.model.config import ModelConfig
from multipark.model.criterion import MultiParkCriterion
from multipark.model.loss_config import LossConfig
from multipark.model.multipark_model import MultiPark
from multipark.vehicle import DEFAULT_VEHICLE, Vehicle


def build_model(config: ModelConfig) -> MultiPark:
    """The network of ``config``."""
    return MultiPark(config)


def build_criterion(loss: LossConfig, model: ModelConfig, vehicle: Vehicle = DEFAULT_VEHICLE) -> MultiParkCriterion:
    """The criterion, its EC-ESDF from the vehicle's footprint."""
    return MultiParkCriterion(loss, model, vehicle.body_outline())


def build_anchors(model: ModelConfig) -> AnchorSet:
    """The anchor grid used to match GT segments to query classes."""
    return AnchorSet(model)
