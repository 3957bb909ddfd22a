"""The camera front end (``ModelConfig.input_mode = "camera"``): surround-view images -> BEV features.

Paper §Unified BEV Representation: images -> EfficientNet -> IPM with the cameras' intrinsics
and extrinsics -> a BEV feature map. Here: each camera's image goes through the shared
:class:`~multipark.model.camera_backbone.ImageBackbone` (trained from scratch), its features are
sampled onto the BEV grid through the rig's calibration (:class:`~multipark.model.camera_ipm.IPMSampler`,
grids built once from the rig file named by ``ModelConfig.camera_rig``) and merged over the
cameras. The result enters the same BEV encoder as the rasters do in raster mode, with the
target-slot channel (the user's pick, not perception) beside it; the encoder's OCC and PSD
heads then predict from images alone (:class:`multipark.model.scene_encoder.SceneEncoder`).

``ModelConfig.camera_heights`` lifts the IPM off the floor: with several heights the features are
sampled on one plane per height (a car's side is seen at 0.5 m and 1 m where it stands, not
smeared across the floor beyond it) and a 1x1 convolution merges the planes per cell back to
``camera_features`` channels, so the BEV encoder reads the same width either way. The default,
``(0.0,)``, is the paper's flat-floor IPM.

``ModelConfig.camera_depth_bins > 0`` adds a depth lift beside the IPM
(:class:`~multipark.model.camera_lift.DepthLift`): each feature cell's context placed along its ray
by a predicted depth distribution, which ``loss.w_depth`` supervises with the rendered depths. Its
``camera_lift_features`` channels enter the same ``camera_features`` channels through a 1x1
convolution that starts at zero, so a model warm-started from one without the lift starts out
computing what that model computes.

``ModelConfig.camera_pixel_ipm`` also samples the images' own pixels (normalised RGB) onto the same
planes, at the images' full resolution rather than the backbone's quarter (where a car meets the
floor, the IPM image holds the edge to a cell; the features hold it to about four pixels), and adds
a small convolution of those ``3 · Z`` channels (3x3 to 16 channels, ReLU, 1x1 to
``camera_features``) to the features; its last layer starts at zero, so a warm-started model
starts out computing what its source computes.

History frames: the paper feeds ``t`` past frames. This front end sees one frame, the one at
the planning start. The data engine's samples are static scenes seen from single start poses;
there is no recorded drive whose past frames would align with a sample, and rendering past
frames means choosing a past trajectory the sample does not have (the expert path leads away
from the start, not to it). In a static scene past frames add coverage of what the cameras no
longer see rather than motion; the planner replans from each new frame. Past frames would enter
as more images per sample, warped by the ego motion into the current BEV grid before the merge.

Images: ``(B, C, 3, H, W)``, uint8 (0 … 255) or floating point in ``[0, 1]``, cameras in rig order,
every camera of one size.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from multipark.bev.config import BEVConfig
from multipark.camera.ipm import build_ipm
from multipark.camera.rig import Rig, load_rig
from multipark.model.camera_backbone import STRIDE, ImageBackbone
from multipark.model.camera_ipm import IPMSampler
from multipark.model.camera_lift import DepthLift
from multipark.model.config import ModelConfig

IMAGE_MEAN, IMAGE_STD = 0.45, 0.25  # of the renderer's images, roughly: inputs near zero mean, unit spread
PIXEL_WIDTH = 16  # channels of the pixel IPM's first convolution (camera_pixel_ipm)


def model_bev_config(config: ModelConfig) -> BEVConfig:
    """The BEV extent of a model config (its ``bev_*`` fields)."""
    m = config
    return BEVConfig(x_min=m.bev_x_max - m.bev_height * m.bev_resolution, x_max=m.bev_x_max,
                     y_min=m.bev_y_max - m.bev_width * m.bev_resolution, y_max=m.bev_y_max,
                     resolution=m.bev_resolution)


def backbone_shape(height: int, width: int) -> tuple[int, int]:
    """The backbone's output ``(h, w)`` for ``height`` x ``width`` images (two stride-2 steps, each rounding up)."""
    return (math.ceil(math.ceil(height / 2) / 2), math.ceil(math.ceil(width / 2) / 2))


class CameraBEV(nn.Module):
    """Surround-view images -> ``(B, camera_features, H_bev, W_bev)`` BEV features (module docstring).

    Args:
        config: the model config (camera fields, BEV extent).
        rig: the camera rig; default: the one ``config.camera_rig`` names.

    Raises:
        ValueError: cameras of different image sizes.
    """

    def __init__(self, config: ModelConfig, rig: Rig | None = None) -> None:
        super().__init__()
        rig = rig if rig is not None else load_rig(config.camera_rig)
        shapes = {c.shape for c in rig.cameras}
        if len(shapes) != 1:
            raise ValueError(f"the rig's cameras differ in image size ({sorted(shapes)}); a batch stacks them")
        self.image_shape: tuple[int, int] = shapes.pop()
        self.camera_names: tuple[str, ...] = rig.names
        self.backbone = ImageBackbone(config)
        bev = model_bev_config(config)
        grids = [build_ipm(rig, bev, height=z) for z in config.camera_heights]
        self.ipm = IPMSampler(grids, STRIDE, backbone_shape(*self.image_shape), config.camera_merge)
        # several planes: their features merged per cell to camera_features channels (one linear map)
        f, z = config.camera_features, len(grids)
        self.planes = nn.Conv2d(f * z, f, 1) if z > 1 else None
        if self.planes is not None:  # starts as the floor plane: feature f is channel f * z of the stack
            with torch.no_grad():
                self.planes.weight.zero_()
                self.planes.bias.zero_()
                self.planes.weight[torch.arange(f), torch.arange(f) * z] = 1.0
        self.pixel_ipm = self.pixel_net = None
        if config.camera_pixel_ipm:
            self.pixel_ipm = IPMSampler(grids, 1, self.image_shape, config.camera_merge)
            self.pixel_net = nn.Sequential(nn.Conv2d(3 * z, PIXEL_WIDTH, 3, padding=1), nn.ReLU(inplace=True),
                                           nn.Conv2d(PIXEL_WIDTH, f, 1))
            nn.init.zeros_(self.pixel_net[2].weight)
            nn.init.zeros_(self.pixel_net[2].bias)
        self.lift = None
        if config.depth_lift:
            self.lift = DepthLift(rig, bev, STRIDE, f, config.camera_lift_features, config.depth_bins())
            self.lift_out = nn.Conv2d(config.camera_lift_features, f, 1)
            nn.init.zeros_(self.lift_out.weight)
            nn.init.zeros_(self.lift_out.bias)

    def normalise(self, images: Tensor) -> Tensor:
        """``(..., 3, H, W)`` uint8 or ``[0, 1]`` floats -> float32, about zero mean and unit spread."""
        x = images.float() / 255.0 if images.dtype == torch.uint8 else images.float()
        return (x - IMAGE_MEAN) / IMAGE_STD

    def forward(self, images: Tensor) -> dict[str, Tensor]:
        """``(B, C, 3, H, W)`` images -> ``features`` ``(B, F, H_bev, W_bev)`` BEV features and, with the depth
        lift, ``depth_logits`` ``(B, C, N + 1, h, w)`` (:class:`~multipark.model.camera_lift.DepthLift`)."""
        b, c = images.shape[:2]
        if c != len(self.camera_names) or tuple(images.shape[2:]) != (3, *self.image_shape):
            raise ValueError(f"expected images (B, {len(self.camera_names)}, 3, {self.image_shape[0]}, "
                             f"{self.image_shape[1]}), got {tuple(images.shape)}")
        x = self.normalise(images)
        feats = self.backbone(x.flatten(0, 1)).unflatten(0, (b, c))  # (B, C, F, h, w)
        bev = self.ipm(feats)
        bev = bev if self.planes is None else self.planes(bev)
        if self.pixel_ipm is not None:
            bev = bev + self.pixel_net(self.pixel_ipm(x))  # (B, 3 · Z, H_bev, W_bev) pixels -> features
        if self.lift is None:
            return {"features": bev}
        lifted = self.lift(feats)
        return {"features": bev + self.lift_out(lifted["features"]), "depth_logits": lifted["depth_logits"]}
