"""TransFuser's waypoint decoder (Chitta et al. 2022) on the MultiPark scene encoder.

The pooled scene (mean of the cell tokens and the target token) initialises the hidden state
of a GRU; at every step the GRU reads the current waypoint and the *target point* (the target
pose's position, as TransFuser's goal location) and predicts the next waypoint as a
*differential* offset from the current one, for ``P = path_points`` steps from the start.
Trained with L1 on the GT path's waypoints
(:class:`~multipark.model.baselines.transfuser_criterion.TransFuserCriterion`). ``generate``
converts the one path to gear segments with the adapter of :mod:`.waypoint_path` (``K = 1``,
``top_k`` is not used). The scene encoder reads the rasters, or in camera mode
(``ModelConfig.input_mode``) the ``images`` and the target channel.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from multipark.model.baselines.waypoint_path import chunk_output, points_to_chunks
from multipark.model.config import ModelConfig
from multipark.model.scene_encoder import SceneEncoder, perception_outputs


class TransFuser(nn.Module):
    """Scene encoder + GRU differential-waypoint decoder (see the module docstring)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.encoder = SceneEncoder(config)
        d, h = config.d_model, config.ffn_dim
        self.join = nn.Sequential(nn.Linear(2 * d, h), nn.ReLU())
        self.gru = nn.GRUCell(4, h)
        self.delta = nn.Linear(h, 2)

    def encode(self, bev: Tensor, target_pose: Tensor, images: Tensor | None = None) -> dict[str, Tensor]:
        """``(B, 3, H, W)`` rasters and ``(B, 3)`` target pose (camera mode: and ``(B, C, 3, H_img, W_img)``
        images) -> scene dict (see :class:`SceneEncoder`)."""
        return self.encoder(bev, target_pose, images)

    def forward(self, bev: Tensor, target_pose: Tensor, images: Tensor | None = None) -> dict[str, Tensor]:
        """Decode the waypoints.

        Args:
            bev: ``(B, 3, H, W)`` (camera mode: only the target channel is read); target_pose: ``(B, 3)``.
            images: camera mode only: ``(B, C, 3, H_img, W_img)`` camera images.

        Returns:
            ``path_points`` ``(B, P, 2)`` waypoints after the start, ``occ_logits`` / ``psd_logits`` ``(B, H, W)``.
        """
        return self.waypoints(self.encode(bev, target_pose, images))

    def waypoints(self, scene: dict[str, Tensor]) -> dict[str, Tensor]:
        """The :meth:`forward` outputs of an :meth:`encode` output."""
        mem = scene["memory"]
        z = self.join(torch.cat([mem[:, :-1].mean(1), mem[:, -1]], dim=-1))
        goal = scene["target_pose"][:, :2]
        x = torch.zeros_like(goal)
        points = []
        for _ in range(self.config.path_points):
            z = self.gru(torch.cat([x, goal], dim=-1), z)
            x = x + self.delta(z)
            points.append(x)
        return {"path_points": torch.stack(points, dim=1), **perception_outputs(scene)}

    @torch.no_grad()
    def generate(self, bev: Tensor, target_pose: Tensor, top_k: int = 1, images: Tensor | None = None,
                 scene: dict[str, Tensor] | None = None) -> dict[str, Tensor]:
        """The one path as gear segments: the :meth:`MultiPark.generate` keys (``K = 1``).

        Args:
            bev: ``(B, 3, H, W)`` (camera mode: only the target channel is read); target_pose: ``(B, 3)``.
            top_k: not used.
            images: camera mode only: ``(B, C, 3, H_img, W_img)`` camera images.
            scene: the :meth:`encode` output of these inputs, when the caller has it already.
        """
        cfg = self.config
        scene = self.encode(bev, target_pose, images) if scene is None else scene
        pts = self.waypoints(scene)["path_points"].cpu().double().numpy()
        out = chunk_output([[points_to_chunks(p, cfg.n_segments, cfg.n_pieces, cfg.kappa_max)] for p in pts], cfg, bev)
        out["log_score"] = bev.new_zeros(bev.shape[0], 1)
        out["score"] = torch.ones_like(out["log_score"])
        return out
