"""Common base of the baselines' criteria: the MultiPark heatmap terms, plain per-term weights.

A baseline criterion offers the protocol of :func:`multipark.training.step.compute_losses` for
models that are not decoded from segment starts: ``model_inputs(batch)`` gives the extra
keyword inputs of the model's ``forward`` (e.g. teacher-forced tokens; a camera-mode batch's
``images`` are added by ``compute_losses``), and
``forward(outputs, batch, stage)`` the unweighted terms. Every baseline keeps the scene
encoder's OCC/PSD heatmap losses (same encoder, same auxiliary supervision as MultiPark);
its weights are the same in both training stages.
"""

from __future__ import annotations

from abc import abstractmethod

from torch import Tensor

from multipark.model.config import ModelConfig
from multipark.model.criterion import MultiParkCriterion
from multipark.model.loss_config import LossConfig


class PathCriterion(MultiParkCriterion):
    """Heatmap terms plus a baseline's own terms (subclasses add them)."""

    def __init__(self, loss: LossConfig, model: ModelConfig, outline) -> None:
        super().__init__(loss, model, outline)

    def weights(self, stage: int) -> dict[str, float]:
        """The same weights in both stages."""
        return dict(self.weight_dict)

    def model_inputs(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """Extra keyword inputs of the model's ``forward`` (none by default)."""
        return {}

    @abstractmethod
    def path_losses(self, outputs: dict[str, Tensor], batch: dict[str, Tensor], stage: int) -> dict[str, Tensor]:
        """The baseline's own unweighted terms (each named in ``weight_dict``)."""

    def forward(self, outputs: dict[str, Tensor], batch: dict[str, Tensor], targets=None,
                stage: int = 1) -> dict[str, Tensor]:
        """Unweighted loss terms; total = ``Σ weights(stage)[k] · losses[k]``."""
        if stage not in (1, 2):
            raise ValueError(f"stage must be 1 or 2, got {stage}")
        losses = self.heatmap_losses(outputs, batch)
        losses.update(self.path_losses(outputs, batch, stage))
        return losses
