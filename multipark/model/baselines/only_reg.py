"""OnlyReg: MultiPark without the classification head, regressing one path.

One regression query per gear (``n_lon = n_lat = 1``; the config's padding query is kept
only as a never-chosen slot): the score head is removed (:class:`FixedScores`: the regression
query always wins) and nothing is trained for it
(:class:`~multipark.model.baselines.only_reg_criterion.OnlyRegCriterion`). What is left to
decide is the gear and the stop, both by the validity head: the first segment takes the gear
whose query is valid at the start, each later segment (the other gear, as in MultiPark) is
driven while its validity is at least 0.5. ``generate`` returns that one path (``K = 1``),
its ``log_score`` the summed validity log-probabilities of its choices. Its inputs are MultiPark's:
the rasters, or in camera mode the images and the target channel (``images`` of ``forward`` /
``encode`` / ``generate``).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from multipark.model.config import ModelConfig
from multipark.model.multipark_model import MultiPark

NEVER = -1e4  # score logit of the padding slot: the regression query always wins


class FixedScores(nn.Module):
    """Parameter-free stand-in for the score head: logit 0 for every query, ``NEVER`` for padding."""

    def __init__(self, pad_index: int) -> None:
        super().__init__()
        self.pad_index = pad_index

    def forward(self, x: Tensor) -> Tensor:
        """``(..., N_q, D)`` query features -> ``(..., N_q)`` logits."""
        logits = x.new_zeros(x.shape[:-1])
        logits[..., self.pad_index] = NEVER
        return logits


class OnlyReg(MultiPark):
    """MultiPark with one regression query per gear and no score head (see the module docstring)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__(config)
        self.decoder.score_head = FixedScores(config.pad_index)

    def rollout(self, scene: dict[str, Tensor], top_k: int = 1, include: Tensor | None = None) -> dict[str, Tensor]:
        """Both gears' chains (``K = 2``, forward-first first); ``top_k`` / ``include`` are not used.

        The :meth:`MultiPark.rollout` dict; ``log_score`` also counts the first segment's validity.
        """
        out = super().rollout(scene, 1, None)
        b = scene["memory"].shape[0]
        v0 = self.decode(scene, scene["memory"].new_zeros(b, 1, 3))["valid_logits"][:, 0, :, 0]  # (B, 2)
        out["log_score"] = out["log_score"] + F.logsigmoid(v0).gather(1, out["branch_row"])
        return out

    @torch.no_grad()
    def generate(self, bev: Tensor, target_pose: Tensor, top_k: int = 1, images: Tensor | None = None,
                 scene: dict[str, Tensor] | None = None) -> dict[str, Tensor]:
        """The one regressed path (``K = 1``; ``top_k`` is not used): the :meth:`MultiPark.generate` keys.

        Args:
            bev: ``(B, 3, H, W)`` (camera mode: only the target channel is read); target_pose: ``(B, 3)``.
            images: camera mode only: ``(B, C, 3, H_img, W_img)`` camera images.
            scene: the :meth:`encode` output of these inputs, when the caller has it already.
        """
        out = super().generate(bev, target_pose, 1, images=images, scene=scene)
        out = {name: v[:, :1] for name, v in out.items()}
        out["score"] = torch.ones_like(out["log_score"])
        return out
