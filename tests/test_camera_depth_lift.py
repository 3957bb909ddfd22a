"""The camera mode's depth lift: its bins and labels, where its points land, the rendered depths, the warm start."""

import numpy as np
import pytest
import torch

from multipark.bev.config import BEVConfig
from multipark.camera.depth import IGNORE, DepthBins, feature_rays, true_depths
from multipark.camera.renderer import RenderConfig, Renderer
from multipark.camera.rig import load_rig
from multipark.camera.scene_mesh import GeometryRanges
from multipark.model.camera_encoder import CameraBEV, model_bev_config
from multipark.model.camera_lift import DepthLift, splat_geometry
from multipark.model.config import ModelConfig
from multipark.model.criterion import depth_loss
from multipark.scenes.model import Obstacle
from tests.helpers import box
from tests.test_camera_render import BOX, STILL, floor_scene


def test_bins_label_distances_and_the_beyond_class():
    bins = DepthBins(near=1.0, far=5.0, count=4)
    d = np.array([0.2, 1.0, 1.99, 2.0, 4.99, 5.0, np.inf, np.nan])
    assert bins.labels(d).tolist() == [0, 0, 0, 1, 3, 4, 4, IGNORE]
    assert np.allclose(bins.centres(), [1.5, 2.5, 3.5, 4.5])
    with pytest.raises(ValueError, match="near < far"):
        DepthBins(near=3.0, far=2.0)


def test_a_bin_point_lands_in_the_bev_cell_it_lies_in():
    rig, bev, bins = load_rig("default"), BEVConfig(), DepthBins(near=0.5, far=16.5, count=32)
    source, cell = splat_geometry(rig, bev, 4, bins)
    origins, directions, seen = feature_rays(rig, 4)
    c, h, w = seen.shape
    assert len(source) > 0 and source.max() < c * h * w * bins.count
    rng = np.random.default_rng(0)
    for k in rng.choice(len(source), 50, replace=False):
        cam, i, j, n = np.unravel_index(source[k], (c, h, w, bins.count))
        p = origins[cam, i, j] + bins.centres()[n] * directions[cam, i, j]
        assert seen[cam, i, j] and -0.25 <= p[2] <= 2.5
        # the raster's row i covers x in (x_max - (i + 1) res, x_max - i res], its column j likewise in y
        row, col = int((bev.x_max - p[0]) // bev.resolution), int((bev.y_max - p[1]) // bev.resolution)
        assert cell[k] == row * bev.shape[1] + col
    # the front camera (at x = 3.78 m, a fisheye wider than 180 degrees) places nothing behind x = 2 m
    front = source // (h * w * bins.count) == 0
    rows = cell[front] // bev.shape[1]
    assert (bev.x_max - (rows + 0.5) * bev.resolution).min() > 2.0


def test_the_splat_puts_each_ray_where_its_depth_says():
    rig = load_rig("default")
    bev = BEVConfig()
    bins = DepthBins(near=0.5, far=16.5, count=16)
    lift = DepthLift(rig, bev, 4, in_features=8, context=2, bins=bins)
    assert lift.feature_shape == (24, 40)
    with torch.no_grad():  # every ray certain of bin 5, context (1, 2)
        last = lift.head[-1]
        last.weight.zero_()
        last.bias.zero_()
        last.bias[5] = 50.0
        last.bias[bins.classes:] = torch.tensor([1.0, 2.0])
    out = lift(torch.zeros(1, 4, 8, 24, 40))
    assert out["depth_logits"].shape == (1, 4, bins.classes, 24, 40)
    source, cell = splat_geometry(rig, bev, 4, bins)
    want = np.bincount(cell[source % bins.count == 5], minlength=bev.shape[0] * bev.shape[1]).reshape(bev.shape)
    got = out["features"][0].detach().numpy()
    assert np.allclose(got[0], want, atol=1e-4) and np.allclose(got[1], 2 * want, atol=1e-4)
    assert want.sum() > 100


def test_rendered_depths_meet_the_box_and_the_floor():
    renderer = Renderer(load_rig("default"), STILL)
    scene = floor_scene([Obstacle("box", box(*BOX))])
    rays = feature_rays(renderer.rig, 4)
    depth = true_depths(renderer, scene, np.random.default_rng(3), scene.start, rays)
    origins, directions, seen = rays
    assert np.isnan(depth[~seen]).all() and not np.isnan(depth[seen]).any()
    hit = np.isfinite(depth)
    p = origins[hit] + depth[hit, None] * directions[hit]
    on_box = (np.abs(p[:, 0] - BOX[0]) <= 0.501) & (np.abs(p[:, 1] - BOX[1]) <= 0.501) & (p[:, 2] > 0.01)
    assert on_box.sum() >= 3  # the front camera's rays meet the box (0.8 m high) ...
    assert (p[on_box, 2] <= 0.8 + 1e-3).all()
    assert np.abs(p[~on_box, 2]).max() < 1e-3  # ... and every other hit is on the floor (no ego, no walls)
    # the ray of the front camera's cell nearest the box's centre meets the box's near face (x = 5.5 m)
    front = directions[0]
    to_box = np.array([BOX[0] - 0.5, BOX[1], 0.4]) - origins[0, 0, 0]
    i, j = np.unravel_index(np.argmax(front.reshape(-1, 3) @ (to_box / np.linalg.norm(to_box))), front.shape[:2])
    q = origins[0, i, j] + depth[0, i, j] * front[i, j]
    assert abs(q[0] - (BOX[0] - 0.5)) < 0.02


def _camera_config(**kw) -> ModelConfig:
    return ModelConfig(input_mode="camera", camera_heights=(0.0, 0.5), camera_channels=(8, 8, 16),
                       camera_features=8, **kw)


def test_a_lift_warm_started_from_a_model_without_it_computes_the_same():
    torch.manual_seed(0)
    plain = CameraBEV(_camera_config()).eval()
    lifted = CameraBEV(_camera_config(camera_depth_bins=16, camera_lift_features=4)).eval()
    missing, unexpected = lifted.load_state_dict(plain.state_dict(), strict=False)
    assert not unexpected and all(k.startswith(("lift.", "lift_out.")) for k in missing)
    images = torch.randint(0, 256, (2, 4, 3, 96, 160), dtype=torch.uint8)
    a, b = plain(images), lifted(images)
    assert torch.allclose(a["features"], b["features"]) and "depth_logits" not in a
    assert b["depth_logits"].shape == (2, 4, 17, 24, 40)
    # and the lift takes part once its output convolution moves
    b["features"].sum().backward()
    assert lifted.lift_out.weight.grad.abs().sum() > 0


def test_depth_loss_ignores_rays_outside_the_view_and_falls_when_right():
    bins = DepthBins(near=0.5, far=4.5, count=4)
    labels = torch.from_numpy(bins.labels(np.array([[[[1.0, np.nan], [10.0, np.inf]]]])))  # bin 0, -, beyond x 2
    assert labels.tolist() == [[[[0, IGNORE], [4, 4]]]]
    logits = torch.zeros(1, 1, 5, 2, 2)
    assert torch.isclose(depth_loss(logits, labels), torch.log(torch.tensor(5.0)))
    logits[0, 0, 0, 0, 0] = logits[0, 0, 4, 1, 0] = logits[0, 0, 4, 1, 1] = 10.0
    logits[0, 0, 2, 0, 1] = 50.0  # the ignored ray: no effect
    assert depth_loss(logits, labels) < 1e-3


def test_the_depths_meet_the_mesh_the_images_show():
    """Box heights drawn at random: the rays that meet the box are the pixels where the box is rendered."""
    still = RenderConfig(appearance=STILL.appearance, geometry=GeometryRanges(box_height=(0.3, 2.0)), draw_ego=False)
    renderer = Renderer(load_rig("default"), still)
    boxes = [Obstacle("box", box(x, y, 0.8, 0.8)) for x, y in ((5.0, 0.8), (6.5, -1.2), (8.0, 0.4))]
    scene, bare = floor_scene(boxes), floor_scene()
    rays = feature_rays(renderer.rig, 4)
    for seed in (1, 2, 3):
        depth = true_depths(renderer, scene, np.random.default_rng(seed), scene.start, rays)
        floor = true_depths(renderer, bare, np.random.default_rng(seed), scene.start, rays)
        a = renderer.render(scene, np.random.default_rng(seed))["front"].astype(int)
        b = renderer.render(bare, np.random.default_rng(seed))["front"].astype(int)
        drawn = np.abs(a - b).sum(axis=2)[::4, ::4] > 0  # the feature cells' pixels where the boxes show
        met = ~np.isclose(depth[0], floor[0], equal_nan=True)  # the front camera's rays that meet a box first
        assert met.sum() > 10 and np.array_equal(met, drawn)


def test_the_lift_fields_stay_out_of_a_config_without_it():
    assert "camera_depth_bins" not in _camera_config().to_dict()
    d = _camera_config(camera_depth_bins=8).to_dict()
    assert d["camera_depth_bins"] == 8 and d["camera_depth_range"] == [0.5, 16.5]
    assert ModelConfig.from_dict(d).depth_lift
    with pytest.raises(ValueError, match="camera_depth_range"):
        _camera_config(camera_depth_bins=8, camera_depth_range=(1.0,))
    assert model_bev_config(_camera_config()).shape == (200, 160)
    from multipark.model import LossConfig
    from multipark.training import TrainConfig

    with pytest.raises(ValueError, match="w_depth"):  # a depth loss without a lift to supervise
        TrainConfig(model=_camera_config(), loss=LossConfig(w_depth=0.5))
    TrainConfig(model=_camera_config(camera_depth_bins=8), loss=LossConfig(w_depth=0.5))
