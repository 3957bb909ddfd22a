"""ParkingE2E's loss: CE on the coordinate tokens of the GT path (plus the heatmap terms).

The GT path is the GT segments' waypoints concatenated and subsampled to ``path_points``
points (:func:`~multipark.model.baselines.waypoint_path.gt_path`); the model reads the
sequence without its last token and is trained to predict it without its first
(``loss_wpt``, weight ``w_waypoint``).
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor

from multipark.model.baselines.coord_tokens import CoordTokenizer
from multipark.model.baselines.path_criterion import PathCriterion
from multipark.model.baselines.waypoint_path import gt_path
from multipark.model.config import ModelConfig
from multipark.model.loss_config import LossConfig


class ParkingE2ECriterion(PathCriterion):
    """Token CE and heatmap terms."""

    def __init__(self, loss: LossConfig, model: ModelConfig, outline) -> None:
        super().__init__(loss, model, outline)
        self.tokenizer = CoordTokenizer(model)

    def sequence(self, batch: dict[str, Tensor]) -> Tensor:
        """``(B, 2P + 2)`` GT token sequences."""
        return self.tokenizer.encode(gt_path(batch, self.model_cfg.path_points)[:, 1:, :2])

    def model_inputs(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        return {"tokens": self.sequence(batch)[:, :-1]}

    def path_losses(self, outputs: dict[str, Tensor], batch: dict[str, Tensor], stage: int) -> dict[str, Tensor]:
        target = self.sequence(batch)[:, 1:]
        logits = outputs["token_logits"]
        return {"loss_wpt": F.cross_entropy(logits.flatten(0, 1), target.flatten(), ignore_index=self.tokenizer.pad)}
