"""ParkingMLP (after AD-MLP, Zhai et al. 2023) on the MultiPark scene encoder.

The autoregressive transformer is replaced by an MLP on pooled scene features: the mean of the
scene's cell tokens, its target token and the raw target pose ``(x, y, cos ψ, sin ψ)`` ->
all ``P`` waypoints ``(x, y, ψ)`` of ``K = n_paths`` anchor-free paths and one score logit per
path. Training: :class:`~multipark.model.baselines.parking_mlp_criterion.ParkingMLPCriterion`.
``generate`` turns each path into gear segments with the adapter of :mod:`.waypoint_path`, its
curvature-limited fit matching the regressed headings as well as the points (so the final heading is the
network's), and returns all ``K`` paths best first (``top_k`` is not used). The scene encoder reads the rasters,
or in camera mode (``ModelConfig.input_mode``) the ``images`` and the target channel.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from multipark.model.baselines.waypoint_path import chunk_output, points_to_chunks
from multipark.model.config import ModelConfig
from multipark.model.scene_encoder import SceneEncoder, perception_outputs


class ParkingMLP(nn.Module):
    """Scene encoder + MLP path regressor (see the module docstring)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.encoder = SceneEncoder(config)
        d, h, k, p = config.d_model, config.ffn_dim, config.n_paths, config.path_points
        self.mlp = nn.Sequential(nn.Linear(2 * d + 4, h), nn.ReLU(), nn.Dropout(config.dropout),
                                 nn.Linear(h, h), nn.ReLU(), nn.Dropout(config.dropout),
                                 nn.Linear(h, k * (3 * p + 1)))

    def encode(self, bev: Tensor, target_pose: Tensor, images: Tensor | None = None) -> dict[str, Tensor]:
        """``(B, 3, H, W)`` rasters and ``(B, 3)`` target pose (camera mode: and ``(B, C, 3, H_img, W_img)``
        images) -> scene dict (see :class:`SceneEncoder`)."""
        return self.encoder(bev, target_pose, images)

    def forward(self, bev: Tensor, target_pose: Tensor, images: Tensor | None = None) -> dict[str, Tensor]:
        """Regress the paths.

        Args:
            bev: ``(B, 3, H, W)`` (camera mode: only the target channel is read); target_pose: ``(B, 3)``.
            images: camera mode only: ``(B, C, 3, H_img, W_img)`` camera images.

        Returns:
            ``path_poses`` ``(B, K, P, 3)`` waypoints after the start (x, y [m], unwrapped yaw),
            ``path_logits`` ``(B, K)``, ``occ_logits`` / ``psd_logits`` ``(B, H, W)``.
        """
        return self.regress(self.encode(bev, target_pose, images))

    def regress(self, scene: dict[str, Tensor]) -> dict[str, Tensor]:
        """The :meth:`forward` outputs of an :meth:`encode` output."""
        cfg = self.config
        mem, t = scene["memory"], scene["target_pose"]
        b = mem.shape[0]
        pose = torch.stack([t[:, 0], t[:, 1], torch.cos(t[:, 2]), torch.sin(t[:, 2])], dim=-1)
        out = self.mlp(torch.cat([mem[:, :-1].mean(1), mem[:, -1], pose], dim=-1)).view(b, cfg.n_paths, -1)
        return {"path_poses": out[..., 1:].reshape(b, cfg.n_paths, cfg.path_points, 3),
                "path_logits": out[..., 0], **perception_outputs(scene)}

    @torch.no_grad()
    def generate(self, bev: Tensor, target_pose: Tensor, top_k: int = 1, images: Tensor | None = None,
                 scene: dict[str, Tensor] | None = None) -> dict[str, Tensor]:
        """All ``K`` paths as gear segments, best first: the :meth:`MultiPark.generate` keys.

        Args:
            bev: ``(B, 3, H, W)`` (camera mode: only the target channel is read); target_pose: ``(B, 3)``.
            top_k: not used.
            images: camera mode only: ``(B, C, 3, H_img, W_img)`` camera images.
            scene: the :meth:`encode` output of these inputs, when the caller has it already.
        """
        cfg = self.config
        out = self.regress(self.encode(bev, target_pose, images) if scene is None else scene)
        log_score = torch.log_softmax(out["path_logits"], dim=-1)
        order = log_score.argsort(dim=-1, descending=True)
        poses = out["path_poses"].gather(1, order[..., None, None].expand_as(out["path_poses"]))
        poses = poses.cpu().double().numpy()  # (B, K, P, 3): the regressed headings are fitted with the points
        chunks = [[points_to_chunks(path[:, :2], cfg.n_segments, cfg.n_pieces, cfg.kappa_max, yaw=path[:, 2])
                   for path in row] for row in poses]
        res = chunk_output(chunks, cfg, bev)
        res["log_score"] = log_score.gather(1, order)
        res["score"] = res["log_score"].exp()
        return res
