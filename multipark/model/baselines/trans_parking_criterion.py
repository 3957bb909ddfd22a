"""TransParking's loss: CE on both token streams of the GT path (``loss_wpt``, their mean) plus the heatmap terms."""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor

from multipark.model.baselines.coord_tokens import CoordTokenizer
from multipark.model.baselines.path_criterion import PathCriterion
from multipark.model.baselines.waypoint_path import gt_path
from multipark.model.config import ModelConfig
from multipark.model.loss_config import LossConfig


class TransParkingCriterion(PathCriterion):
    """Dual-stream token CE and heatmap terms."""

    def __init__(self, loss: LossConfig, model: ModelConfig, outline) -> None:
        super().__init__(loss, model, outline)
        self.tokenizer = CoordTokenizer(model)

    def streams(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """``(B, P + 2)`` GT x and y streams."""
        pts = gt_path(batch, self.model_cfg.path_points)[:, 1:]
        return self.tokenizer.encode_axis(pts[..., 0], 0), self.tokenizer.encode_axis(pts[..., 1], 1)

    def model_inputs(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        xs, ys = self.streams(batch)
        return {"x_tokens": xs[:, :-1], "y_tokens": ys[:, :-1]}

    def path_losses(self, outputs: dict[str, Tensor], batch: dict[str, Tensor], stage: int) -> dict[str, Tensor]:
        xs, ys = self.streams(batch)
        ce = [F.cross_entropy(outputs[f"{a}_logits"].flatten(0, 1), s[:, 1:].flatten())
              for a, s in (("x", xs), ("y", ys))]
        return {"loss_wpt": 0.5 * (ce[0] + ce[1])}
