"""Scene encoder: BEV rasters and target pose -> scene tokens (keys/values of the decoder).

Tokens are the encoder's strided feature cells projected to ``D`` (with ``token_pool > 1``, each
token a strided projection of a ``token_pool x token_pool`` block of cells, the feature grid
zero-padded at its far edges to whole blocks) plus one *target token*
(an embedding of the target pose in the ego frame), layer-normalised. Their positional
encodings (added to the keys only, DETR-style) are the fixed 2-D sinusoids of each cell
centre expressed in the target slot frame; the target token's is the encoding of the
target frame's origin. Channel switches ``use_occ`` / ``use_psd`` zero an input channel
(the paper's perception ablations), for training and inference alike.

In camera mode (``ModelConfig.input_mode = "camera"``) the BEV encoder reads the camera front
end's BEV features (:class:`multipark.model.camera_encoder.CameraBEV`) and the raster's target
channel beside them; the OCC and PSD channels of the rasters are never read, so the OCC / PSD
heads perceive from the images alone.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from multipark.model.bev_encoder import BEVEncoder
from multipark.model.config import ModelConfig
from multipark.model.pose_ops import points_to_frame
from multipark.model.positional import PoseEmbedding, sine_embed_xy

OCC, PSD, TARGET = 0, 1, 2  # input channel order


class SceneEncoder(nn.Module):
    """BEV encoder, token projection, target token and positional encodings."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        if config.camera_mode:
            from multipark.model.camera_encoder import CameraBEV

            self.camera = CameraBEV(config)
            self.bev_encoder = BEVEncoder(config, in_channels=config.camera_features + 1)
        else:
            self.bev_encoder = BEVEncoder(config)
        pool = config.token_pool
        self.proj = nn.Conv2d(config.encoder_channels[-1], config.d_model, pool, stride=pool)
        self.target_embed = PoseEmbedding(config.d_model, config.pe_min_period, config.pe_max_period)
        self.target_type = nn.Parameter(torch.zeros(config.d_model))
        self.norm = nn.LayerNorm(config.d_model)

    def mask_channels(self, bev: Tensor) -> Tensor:
        """Zero the OCC / PSD input channels switched off in the config."""
        cfg = self.config
        if cfg.use_occ and cfg.use_psd:
            return bev
        keep = torch.ones(bev.shape[1], device=bev.device, dtype=bev.dtype)
        if not cfg.use_occ:
            keep[OCC] = 0.0
        if not cfg.use_psd:
            keep[PSD] = 0.0
        return bev * keep.view(1, -1, 1, 1)

    def cell_centres(self, h: int, w: int, like: Tensor) -> Tensor:
        """Ego-frame centres ``(h * w, 2)`` of the token cells (row-major)."""
        cfg = self.config
        cell = cfg.bev_resolution * cfg.token_stride
        i = torch.arange(h, device=like.device, dtype=like.dtype)
        j = torch.arange(w, device=like.device, dtype=like.dtype)
        x = cfg.bev_x_max - (i + 0.5) * cell
        y = cfg.bev_y_max - (j + 0.5) * cell
        return torch.stack(torch.meshgrid(x, y, indexing="ij"), dim=-1).reshape(-1, 2)

    def bev_input(self, bev: Tensor, images: Tensor | None) -> dict[str, Tensor]:
        """What the BEV encoder reads, ``input``: the rasters (channels switched off zeroed), or in camera mode
        ``(B, camera_features + 1, H, W)``, the camera features and the target channel; in camera mode with
        the depth lift also its ``depth_logits``."""
        if not self.config.camera_mode:
            return {"input": self.mask_channels(bev)}
        if images is None:
            raise ValueError("a camera-mode model needs images (B, C, 3, H, W)")
        cam = self.camera(images)
        out = {"input": torch.cat([cam["features"], bev[:, TARGET:TARGET + 1].to(torch.float32)], dim=1)}
        if "depth_logits" in cam:
            out["depth_logits"] = cam["depth_logits"]
        return out

    def forward(self, bev: Tensor, target_pose: Tensor, images: Tensor | None = None) -> dict[str, Tensor]:
        """Encode a scene.

        Args:
            bev: ``(B, 3, H, W)`` rasters [occ, psd, target] (camera mode: only the target channel is read).
            target_pose: ``(B, 3)`` target rear-axle pose in the ego frame.
            images: camera mode only: ``(B, C, 3, H_img, W_img)`` camera images (uint8, or floats in [0, 1]).

        Returns:
            ``memory`` ``(B, T, D)`` tokens (``T = h*w + 1``, the target token last),
            ``memory_pos`` ``(B, T, D)`` key position encodings, ``target_pose`` ``(B, 3)``,
            ``occ_logits`` / ``psd_logits`` ``(B, H, W)``; with the camera mode's depth lift ``depth_logits``
            ``(B, C, N + 1, h, w)``.
        """
        cfg = self.config
        seen = self.bev_input(bev, images)
        enc = self.bev_encoder(seen["input"])
        feats = enc["features"]
        pool = cfg.token_pool
        if pool > 1:  # pad the far edges to whole pools: (B, C, h8, w8) -> (B, C, pool * h, pool * w)
            feats = F.pad(feats, (0, -feats.shape[-1] % pool, 0, -feats.shape[-2] % pool))
        feats = self.proj(feats)  # (B, D, h, w)
        b, d, h, w = feats.shape
        cells = feats.flatten(2).transpose(1, 2)  # (B, h*w, D)
        target_tok = self.target_embed(target_pose) + self.target_type  # (B, D)
        memory = self.norm(torch.cat([cells, target_tok.unsqueeze(1)], dim=1))
        centres = self.cell_centres(h, w, feats)  # (h*w, 2)
        centres_t = points_to_frame(target_pose[:, None, :], centres[None])  # (B, h*w, 2)
        origin = torch.zeros_like(centres_t[:, :1])
        pos = sine_embed_xy(torch.cat([centres_t, origin], dim=1), d, cfg.pe_min_period, cfg.pe_max_period)
        out = {"memory": memory, "memory_pos": pos, "target_pose": target_pose,
               "occ_logits": enc["occ_logits"], "psd_logits": enc["psd_logits"]}
        if "depth_logits" in seen:
            out["depth_logits"] = seen["depth_logits"]
        return out


def perception_outputs(scene: dict[str, Tensor]) -> dict[str, Tensor]:
    """The perception heads of an encoded scene, as every network's ``forward`` returns them: ``occ_logits``,
    ``psd_logits`` and, where the camera front end has a depth lift, ``depth_logits``."""
    return {k: scene[k] for k in ("occ_logits", "psd_logits", "depth_logits") if k in scene}
