"""The camera mode of the model: backbones, IPM onto the BEV grid, shapes, what it reads, and the raster mode unchanged."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
import torch

from multipark.bev.grid import Grid
from multipark.camera.projection import project
from multipark.camera.rig import load_rig
from multipark.model import ModelConfig, build_anchors, build_model, build_targets
from multipark.model.camera_backbone import STRIDE, ImageBackbone
from multipark.model.camera_encoder import CameraBEV, backbone_shape, model_bev_config
from tests.camera_helpers import write_tiny_rig
from tests.test_model_batches import synthetic_batch, tiny_config

# the default config's network as it was before the camera mode: 170 tensors, their names and shapes
RASTER_TENSORS, RASTER_PARAMETERS, RASTER_DIGEST = 170, 460883, "fe2cfa36e1ff2520"
RASTER_CONFIG_KEYS = sorted(
    ["anchor_length_max", "anchor_length_min", "anchor_turn_max", "attn_dropout", "bev_height", "bev_resolution",
     "bev_width", "bev_x_max", "bev_y_max", "coord_bins", "d_model", "dropout", "ds_max", "ds_min", "encoder_bf16",
     "encoder_channels", "ffn_dim", "in_channels", "kappa_max", "kind", "n_dec_layers", "n_heads", "n_lat", "n_lon",
     "n_paths", "n_pieces", "n_segments", "occ_fill", "path_points", "pe_max_period", "pe_min_period", "token_pool",
     "use_occ", "use_psd"])


@pytest.fixture(scope="module")
def rig_file(tmp_path_factory):
    return write_tiny_rig(tmp_path_factory.mktemp("rig"))


def camera_config(rig_file, **kw) -> ModelConfig:
    return tiny_config(input_mode="camera", camera_rig=str(rig_file), camera_channels=(8, 8, 16), camera_features=8,
                       **kw)


def images_for(cfg: ModelConfig, b: int, seed: int = 0) -> torch.Tensor:
    rig = load_rig(cfg.camera_rig)
    h, w = rig.cameras[0].shape
    return torch.randint(0, 256, (b, len(rig.cameras), 3, h, w), dtype=torch.uint8,
                         generator=torch.Generator().manual_seed(seed))


def test_raster_mode_is_unchanged():
    model = build_model(ModelConfig())
    rows = [(n, list(p.shape)) for n, p in model.state_dict().items()]
    assert len(rows) == RASTER_TENSORS and sum(p.numel() for p in model.parameters()) == RASTER_PARAMETERS
    assert hashlib.sha256(json.dumps(rows).encode()).hexdigest()[:16] == RASTER_DIGEST
    assert not any(n.startswith("encoder.camera") for n, _ in rows) and not list(model.buffers())
    assert sorted(ModelConfig().to_dict()) == RASTER_CONFIG_KEYS  # no camera fields in a raster config
    assert ModelConfig.from_dict(ModelConfig().to_dict()) == ModelConfig()


def test_camera_config_round_trips_and_refuses_what_it_cannot_build(rig_file):
    cfg = camera_config(rig_file)
    d = cfg.to_dict()
    assert d["input_mode"] == "camera" and d["camera_channels"] == [8, 8, 16] and cfg.camera_mode
    assert ModelConfig.from_dict(d) == cfg
    for bad in (dict(input_mode="lidar"), dict(input_mode="camera", camera_backbone="vgg"),
                dict(input_mode="camera", camera_merge="max"), dict(input_mode="camera", camera_channels=(8, 8)),
                dict(input_mode="camera", camera_backbone="resnet", camera_channels=(8, 12, 16)),
                dict(input_mode="camera", use_occ=False)):
        with pytest.raises(ValueError):
            ModelConfig(**bad)


@pytest.mark.parametrize("backbone", ["mbconv", "resnet", "efficientnet_b0"])
def test_backbones_give_features_at_a_quarter_of_the_image(backbone):
    if backbone == "efficientnet_b0":
        pytest.importorskip("torchvision")
    cfg = ModelConfig(input_mode="camera", camera_backbone=backbone, camera_channels=(8, 12 if backbone == "mbconv" else 16, 16),
                      camera_features=6)
    out = ImageBackbone(cfg)(torch.randn(2, 3, 24, 42))
    assert out.shape == (2, 6, 6, 11) and backbone_shape(24, 42) == (6, 11) and torch.isfinite(out).all()


def test_camera_mode_forward_shapes(rig_file):
    torch.manual_seed(0)
    cfg = camera_config(rig_file)
    model = build_model(cfg)
    b = synthetic_batch(cfg, 3)
    t = build_targets(b, build_anchors(cfg))
    images = images_for(cfg, 3)
    out = model(b["bev"], b["target_pose"], t.starts, rollout_top_k=2, rollout_include=t.first_include, images=images)
    ns, npc, nq = cfg.n_segments, cfg.n_pieces, cfg.n_queries
    assert out["ds"].shape == (3, ns, 2, nq) and out["kappa"].shape == (3, ns, 2, nq, npc)
    assert out["occ_logits"].shape == (3, cfg.bev_height, cfg.bev_width) == out["psd_logits"].shape
    assert out["rollout"]["waypoints"].shape == (3, 4, ns, npc + 1, 3)
    scene = model.encode(b["bev"], b["target_pose"], images)
    assert scene["memory"].shape == (3, (cfg.bev_height // 8) * (cfg.bev_width // 8) + 1, cfg.d_model)
    bev_feats = model.encoder.camera(images)["features"]
    assert bev_feats.shape == (3, cfg.camera_features, cfg.bev_height, cfg.bev_width)
    model.eval()
    gen = model.generate(b["bev"], b["target_pose"], top_k=1, images=images)
    assert gen["final_pose"].shape == (3, 2, 3)
    # floats in [0, 1] read as the uint8 images they come from
    a = model.encoder.camera(images)["features"]
    f = model.encoder.camera(images.float() / 255.0)["features"]
    assert torch.allclose(a, f, atol=1e-5)
    with pytest.raises(ValueError, match="needs images"):
        model.encode(b["bev"], b["target_pose"])
    with pytest.raises(ValueError, match="expected images"):
        model.encode(b["bev"], b["target_pose"], images[:, :3])
    # the grids are buffers rebuilt from the rig, not weights: the checkpoint holds parameters only
    assert not any(".ipm." in k for k in model.state_dict())
    assert {n for n, _ in model.named_buffers()} == {f"encoder.camera.ipm.{k}" for k in (
        "weight", "m_crow", "m_col", "m_val", "mt_crow", "mt_col", "mt_val")}


def test_camera_mode_reads_images_and_the_target_channel_only(rig_file):
    torch.manual_seed(1)
    cfg = camera_config(rig_file)
    model = build_model(cfg).eval()
    b = synthetic_batch(cfg, 2)
    images = images_for(cfg, 2)
    starts = torch.zeros(2, 1, 3)
    ref = model(b["bev"], b["target_pose"], starts, images=images)
    other = b["bev"].clone()
    other[:, :2] = torch.rand_like(other[:, :2])  # OCC and PSD rasters replaced: nothing changes
    same = model(other, b["target_pose"], starts, images=images)
    for k in ref:
        assert torch.equal(ref[k], same[k]), k
    moved = b["bev"].clone()
    moved[:, 2] = torch.roll(moved[:, 2], 5, dims=-1)  # the target channel is read
    assert not torch.allclose(model(moved, b["target_pose"], starts, images=images)["occ_logits"], ref["occ_logits"])
    new_images = model(b["bev"], b["target_pose"], starts, images=images_for(cfg, 2, seed=9))
    assert not torch.allclose(new_images["occ_logits"], ref["occ_logits"])  # and so are the images


@pytest.fixture(scope="module")
def front_end():
    """The camera front end of a model on the default rig (160 x 96 images) and a 32 x 32 BEV at 0.5 m."""
    cfg = tiny_config(input_mode="camera")
    return cfg, CameraBEV(cfg), load_rig("default")


def test_ipm_samples_each_cell_at_its_pixel(front_end):
    cfg, cam, rig = front_end
    from multipark.camera.ipm import build_ipm

    ipm = build_ipm(rig, model_bev_config(cfg))
    h, w = backbone_shape(*rig.cameras[0].shape)
    ii, jj = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij")
    ramp = torch.stack([STRIDE * jj, STRIDE * ii])  # each feature cell holds the pixel (u, v) it is centred on
    for c in range(len(rig.cameras)):
        feats = torch.zeros(1, len(rig.cameras), 2, h, w)
        feats[0, c] = ramp
        out = cam.ipm(feats)[0].numpy()  # (2, H, W): weight · (u, v)
        wgt = cam.ipm.weight[c].numpy()
        px = ipm.pixels[c]
        inner = (wgt > 0) & (px[..., 0] >= 0) & (px[..., 0] <= STRIDE * (w - 1)) & (px[..., 1] >= 0) \
            & (px[..., 1] <= STRIDE * (h - 1))
        assert inner.sum() > 50
        got = out[:, inner] / wgt[inner]
        assert np.abs(got.T - px[inner]).max() < 1e-2  # the cell is read exactly at its pixel
        assert np.all(out[:, wgt == 0] == 0)  # a camera adds nothing where it does not see


@pytest.mark.parametrize("point", [(5.3, 0.4), (-4.2, -1.1), (1.6, 4.6), (0.8, -5.2), (6.1, 3.3)])
def test_a_feature_painted_at_a_ground_points_pixel_lands_in_its_bev_cell(front_end, point):
    cfg, cam, rig = front_end
    grid = Grid.ego(model_bev_config(cfg), (0.0, 0.0, 0.0))
    (i, j), inside = grid.cell_of(np.array(point), local=True)
    assert inside
    centre = grid.pixel_to_local(np.array([i, j], dtype=float))  # the ground point: the cell's centre
    wgt = cam.ipm.weight.numpy()
    c = int(np.argmax(wgt[:, i, j]))
    uv, seen = project(rig.cameras[c], np.array([[centre[0], centre[1], 0.0]]))
    assert seen[0]
    h, w = backbone_shape(*rig.cameras[c].shape)
    fi, fj = int(np.clip(np.round(uv[0, 1] / STRIDE), 0, h - 1)), int(np.clip(np.round(uv[0, 0] / STRIDE), 0, w - 1))
    feats = torch.zeros(1, len(rig.cameras), 1, h, w)
    feats[0, c, 0, fi, fj] = 1.0
    bev = cam.ipm(feats)[0, 0].numpy() / np.maximum(wgt[c], 1e-9)
    assert bev[i, j] >= 0.25 - 1e-6  # the point's cell is lit (bilinear weight: within half a feature cell) ...
    lit = np.argwhere(bev > 0.1)
    assert np.abs(lit - [i, j]).max() <= 6  # ... and nothing far from it (a feature cell covers metres far out)
    peak = np.unravel_index(np.argmax(bev), bev.shape)
    assert np.abs(np.array(peak) - [i, j]).max() <= 3


@pytest.mark.parametrize("merge", ["mean", "best"])
def test_the_sparse_ipm_equals_grid_sample_forward_and_backward(front_end, merge):
    from multipark.camera.ipm import build_ipm
    from multipark.model.camera_ipm import IPMSampler, grid_sample_reference

    cfg, _, rig = front_end
    ipm = build_ipm(rig, model_bev_config(cfg))
    shape = backbone_shape(*rig.cameras[0].shape)
    sampler = IPMSampler(ipm, STRIDE, shape, merge)
    feats = torch.randn(2, len(rig.cameras), 3, *shape, generator=torch.Generator().manual_seed(4), requires_grad=True)
    out = sampler(feats)
    ref = grid_sample_reference(feats, ipm, STRIDE, merge)
    assert out.shape == ref.shape and out.is_contiguous()
    assert torch.allclose(out, ref, atol=1e-5)
    assert out.abs().sum() > 0
    g = torch.randn_like(out)
    (got,) = torch.autograd.grad(out, feats, g)
    (want,) = torch.autograd.grad(ref, feats, g)
    assert torch.allclose(got, want, atol=1e-4)


def test_planes_above_the_floor_stack_one_sampling_per_height(front_end):
    """Several camera_heights: the sampler's output is the single-plane samplers' outputs, channel f · Z + z."""
    from multipark.camera.ipm import build_ipm
    from multipark.model.camera_ipm import IPMSampler

    cfg, _, rig = front_end
    shape = backbone_shape(*rig.cameras[0].shape)
    heights = (0.0, 0.5, 1.0)
    grids = [build_ipm(rig, model_bev_config(cfg), height=z) for z in heights]
    assert not np.allclose(grids[0].pixels[grids[0].valid & grids[2].valid],
                           grids[2].pixels[grids[0].valid & grids[2].valid])  # a raised plane is seen elsewhere
    feats = torch.randn(2, len(rig.cameras), 3, *shape, generator=torch.Generator().manual_seed(5))
    out = IPMSampler(grids, STRIDE, shape)(feats)
    assert out.shape == (2, 3 * len(heights), *grids[0].shape)
    for z, g in enumerate(grids):
        single = IPMSampler(g, STRIDE, shape)(feats)
        assert torch.allclose(out[:, z::len(heights)], single, atol=1e-6), z


def test_a_point_above_the_floor_maps_to_its_cell_on_its_plane(front_end):
    from multipark.camera.ipm import build_ipm

    cfg, _, rig = front_end
    bev = model_bev_config(cfg)
    ipm = build_ipm(rig, bev, height=0.8)
    grid = Grid.ego(bev, (0.0, 0.0, 0.0))
    for point in ((3.1, 0.7), (-2.4, 1.9)):
        (i, j), inside = grid.cell_of(np.array(point), local=True)
        assert inside
        centre = grid.pixel_to_local(np.array([i, j], dtype=float))
        for c, cam in enumerate(rig.cameras):
            uv, seen = project(cam, np.array([[centre[0], centre[1], 0.8]]))
            if seen[0] and ipm.valid[c, i, j]:
                assert np.allclose(uv[0], ipm.pixels[c, i, j], atol=1e-3)


def test_camera_heights_and_head_skip_build_train_and_round_trip(rig_file):
    torch.manual_seed(2)
    cfg = camera_config(rig_file, camera_heights=(0.0, 0.6), camera_head_skip=True)
    d = cfg.to_dict()
    assert d["camera_heights"] == [0.0, 0.6] and d["camera_head_skip"] is True
    assert ModelConfig.from_dict(d) == cfg
    assert "camera_heights" not in ModelConfig().to_dict()
    model = build_model(cfg)
    names = {n for n, _ in model.named_parameters()}
    assert {"encoder.camera.planes.weight", "encoder.bev_encoder.occ_skip.conv.weight",
            "encoder.bev_encoder.psd_skip.out.weight"} <= names
    assert not any(".planes." in n or "_skip." in n for n, _ in build_model(camera_config(rig_file)).named_parameters())
    b = synthetic_batch(cfg, 2)
    images = images_for(cfg, 2)
    out = model(b["bev"], b["target_pose"], torch.zeros(2, 1, 3), images=images)
    assert out["occ_logits"].shape == (2, cfg.bev_height, cfg.bev_width) == out["psd_logits"].shape
    (out["occ_logits"].sum() + out["psd_logits"].sum()).backward()
    assert model.encoder.camera.planes.weight.grad.abs().sum() > 0
    assert model.encoder.bev_encoder.occ_skip.out.weight.grad.abs().sum() > 0  # (the conv's: 0 while out is 0)
    # neutral start: the skips add nothing and the planes merge passes the floor plane on
    assert torch.equal(model.encoder.bev_encoder.occ_skip(b["bev"][:, :1].expand(-1, 9, -1, -1)),
                       torch.zeros(2, cfg.bev_height, cfg.bev_width))
    with torch.no_grad():
        stack = model.encoder.camera.ipm(torch.randn(2, 4, 8, *model.encoder.camera.ipm.feature_shape))
        assert torch.allclose(model.encoder.camera.planes(stack), stack[:, 0::2], atol=1e-6)
    for bad in ((), (0.0, 0.0), (-0.5,), (4.0,)):
        with pytest.raises(ValueError, match="camera_heights"):
            camera_config(rig_file, camera_heights=bad)


def test_head_decoder_starts_neutral_learns_and_round_trips(rig_file):
    torch.manual_seed(3)
    plain_cfg = camera_config(rig_file, bev_height=30, bev_width=27)  # odd stage sizes: the decoder crops
    cfg = camera_config(rig_file, bev_height=30, bev_width=27, camera_head_decoder=True)
    assert "camera_head_decoder" not in plain_cfg.to_dict()  # camera configs without it read as before
    assert cfg.to_dict()["camera_head_decoder"] is True and ModelConfig.from_dict(cfg.to_dict()) == cfg
    plain, model = build_model(plain_cfg), build_model(cfg)
    extra = set(model.state_dict()) - set(plain.state_dict())
    assert extra and all(".head_decoder." in k for k in extra)
    model.load_state_dict(plain.state_dict(), strict=False)  # a warm start from a model without it
    b = synthetic_batch(cfg, 2)
    images = images_for(cfg, 2)
    with torch.no_grad():
        want = plain(b["bev"], b["target_pose"], torch.zeros(2, 1, 3), images=images)
        got = model(b["bev"], b["target_pose"], torch.zeros(2, 1, 3), images=images)
    for key in ("occ_logits", "psd_logits"):
        assert got[key].shape == (2, 30, 27)
        assert torch.equal(got[key], want[key])  # the zero-initialised output adds nothing at first
    out = model(b["bev"], b["target_pose"], torch.zeros(2, 1, 3), images=images)
    (out["occ_logits"] - torch.ones_like(out["occ_logits"])).square().mean().backward()
    assert model.encoder.bev_encoder.head_decoder.out.weight.grad.abs().sum() > 0
