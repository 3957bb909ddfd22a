"""The camera mode's pixel IPM: the images' own pixels on the BEV planes, and a warm start that changes nothing."""

import numpy as np
import torch

from multipark.camera.ipm import build_ipm
from multipark.camera.rig import load_rig
from multipark.model.camera_encoder import CameraBEV, model_bev_config
from multipark.model.config import ModelConfig


def _camera_config(**kw) -> ModelConfig:
    return ModelConfig(input_mode="camera", camera_heights=(0.0, 0.5), camera_channels=(8, 8, 16),
                       camera_features=8, **kw)


def test_a_pixel_lands_in_the_bev_cell_the_rig_projects_it_from():
    cam = CameraBEV(_camera_config(camera_pixel_ipm=True)).eval()
    grid = build_ipm(load_rig("default"), model_bev_config(_camera_config()), height=0.0)
    front = 0  # the rig's first camera
    r, c = 69, 80  # about 6 m ahead of the rear axle, on the centre line: the front camera sees it
    assert grid.valid[front, r, c]
    u, v = np.rint(grid.pixels[front, r, c]).astype(int)
    x = torch.zeros(1, 4, 3, 96, 160)
    x[0, front, :, v, u] = 1.0  # one lit pixel
    bev = cam.pixel_ipm(x)  # (1, 3 · Z, H, W): channel k of plane z at k · Z + z
    floor = bev[0, 0::2].sum(0)
    assert floor[r, c] > 0
    lit = torch.nonzero(floor > 0)
    assert (lit - torch.tensor([r, c])).abs().max() <= 6  # only cells near it read that pixel (near the car a
    # pixel spans a few cells along its ray, far fewer than the backbone's 4-pixel feature cells)
    assert bev.shape == (1, 6, 200, 160)


def test_a_pixel_ipm_warm_started_from_a_model_without_it_computes_the_same():
    torch.manual_seed(0)
    plain = CameraBEV(_camera_config()).eval()
    pixel = CameraBEV(_camera_config(camera_pixel_ipm=True)).eval()
    missing, unexpected = pixel.load_state_dict(plain.state_dict(), strict=False)
    assert not unexpected and missing and all(k.startswith("pixel_net.") for k in missing)
    images = torch.randint(0, 256, (2, 4, 3, 96, 160), dtype=torch.uint8)
    assert torch.allclose(plain(images)["features"], pixel(images)["features"])
    pixel(images)["features"].sum().backward()  # and it takes part once its last layer moves
    assert pixel.pixel_net[2].weight.grad.abs().sum() > 0


def test_the_pixel_ipm_field_stays_out_of_a_config_without_it():
    assert "camera_pixel_ipm" not in _camera_config().to_dict()
    d = _camera_config(camera_pixel_ipm=True).to_dict()
    assert d["camera_pixel_ipm"] is True and ModelConfig.from_dict(d).camera_pixel_ipm
    assert "camera_pixel_ipm" not in ModelConfig().to_dict()  # nor in a raster config
