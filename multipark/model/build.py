"""Build functions (kept apart from the modules, DETR-style), by ``ModelConfig.kind``."""

from __future__ import annotations

from torch import nn

from multipark.model.anchors import AnchorSet
from multipark.model.baselines.only_reg import OnlyReg
from multipark.model.baselines.only_reg_criterion import OnlyRegCriterion
from multipark.model.baselines.parking_e2e import ParkingE2E
from multipark.model.baselines.parking_e2e_criterion import ParkingE2ECriterion
from multipark.model.baselines.parking_mlp import ParkingMLP
from multipark.model.baselines.parking_mlp_criterion import ParkingMLPCriterion
from multipark.model.baselines.trans_parking import TransParking
from multipark.model.baselines.trans_parking_criterion import TransParkingCriterion
from multipark.model.baselines.transfuser import TransFuser
from multipark.model.baselines.transfuser_criterion import TransFuserCriterion
from multipark.model.config import ModelConfig
from multipark.model.criterion import MultiParkCriterion
from multipark.model.loss_config import LossConfig
from multipark.model.multipark_model import MultiPark
from multipark.vehicle import DEFAULT_VEHICLE, Vehicle

MODELS = {"multipark": MultiPark, "onlyreg": OnlyReg, "parkinge2e": ParkingE2E, "parkingmlp": ParkingMLP,
          "transfuser": TransFuser, "transparking": TransParking}
CRITERIA = {"multipark": MultiParkCriterion, "onlyreg": OnlyRegCriterion, "parkinge2e": ParkingE2ECriterion,
            "parkingmlp": ParkingMLPCriterion, "transfuser": TransFuserCriterion,
            "transparking": TransParkingCriterion}


def build_model(config: ModelConfig) -> nn.Module:
    """The network of ``config`` (MultiPark or the baseline named by ``config.kind``)."""
    return MODELS[config.kind](config)


def build_criterion(loss: LossConfig, model: ModelConfig, vehicle: Vehicle = DEFAULT_VEHICLE) -> MultiParkCriterion:
    """The criterion of ``model.kind``, its EC-ESDF from the vehicle's footprint."""
    return CRITERIA[model.kind](loss, model, vehicle.body_outline())


def build_anchors(model: ModelConfig) -> AnchorSet:
    """The anchor grid used to match GT segments to query classes."""
    return AnchorSet(model)
