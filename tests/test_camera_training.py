"""A camera-mode config trains: dataset, camera images, items with images, a few optimizer steps, validation."""

from __future__ import annotations

import csv
import math

import torch

from multipark.model import LossConfig
from multipark.model.load import load_model
from multipark.training import NoiseConfig, TrainConfig, train
from multipark.training.datasets import prepare_data
from tests.camera_helpers import write_tiny_rig
from tests.test_model_batches import tiny_config


def _camera_run(tmp_path, loss: LossConfig | None = None, **model_fields) -> TrainConfig:
    """A tiny camera-mode run: two scenes, the tiny rig (24 x 40 images), a coarse BEV, 2 + 1 steps
    (``loss`` default: ``LossConfig(rollout_top_k=1)``)."""
    loss = LossConfig(rollout_top_k=1) if loss is None else loss
    recipe = tmp_path / "recipe.yaml"
    recipe.write_text("dataset:\n  scenes: 2\n  seed: 5\n  shard_size: 2\n  difficulty_mix: {normal: 1.0}\n"
                      "  type_mix: {perpendicular: 1.0}\n  along_starts: 0\n")
    model = tiny_config(input_mode="camera", camera_rig=str(write_tiny_rig(tmp_path)), camera_channels=(8, 8, 16),
                        camera_features=8, bev_height=40, bev_width=32, bev_resolution=0.8, bev_x_max=16.0,
                        bev_y_max=12.8, **model_fields)
    return TrainConfig(model=model, loss=loss, noise=NoiseConfig(), batch_size=2,
                       stage1_steps=2, stage2_steps=1, warmup_steps=0, log_every=1, val_every=0, val_max_samples=2,
                       ckpt_every=100, progress=False, num_threads=1,
                       data=dict(train_dir=str(tmp_path / "train"), train_dataset=str(recipe),
                                 val_dir=str(tmp_path / "val"), val_scenes=1, workers=1, max_points=64))


def test_a_camera_mode_config_trains_a_few_steps(tmp_path):
    cfg = _camera_run(tmp_path)
    model = cfg.model
    train_set, val_set = prepare_data(cfg, report=False)
    assert (tmp_path / "train" / "cameras" / "shard-00000.zip").exists()
    assert (tmp_path / "val" / "cameras" / "shard-00000.zip").exists()
    item = train_set[0]
    assert item["images"].shape == (4, 3, 24, 40) and item["images"].dtype == torch.uint8
    final = train(cfg, train_set, val_set, tmp_path / "run")
    with open(tmp_path / "run" / "train.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["stage"]) for r in rows] == [1, 1, 2]
    assert all(math.isfinite(float(r["loss"])) and math.isfinite(float(r["loss_occ"])) for r in rows)
    with open(tmp_path / "run" / "val.csv", newline="") as f:
        assert math.isfinite(float(next(csv.DictReader(f))["val_loss"]))
    loaded = load_model(final)
    assert loaded.config.camera_mode and loaded.config == model
    batch = {k: v.unsqueeze(0) for k, v in item.items()}
    out = loaded.model(batch["bev"], batch["target_pose"], torch.zeros(1, 1, 3), images=batch["images"])
    assert out["occ_logits"].shape == (1, model.bev_height, model.bev_width)


def test_the_depth_lift_trains_on_rendered_depths(tmp_path):
    cfg = _camera_run(tmp_path, LossConfig(rollout_top_k=1, w_depth=0.5), camera_depth_bins=8)
    train_set, val_set = prepare_data(cfg, report=False)
    item = train_set[0]
    labels = item["depth_labels"]
    assert labels.shape == (4, 6, 10) and labels.dtype == torch.int64  # the 24 x 40 images' feature cells
    assert labels.min() >= -1 and labels.max() <= 8 and ((labels >= 0) & (labels < 8)).any()
    assert torch.equal(train_set[0]["depth_labels"], labels)  # kept, not drawn anew
    train(cfg, train_set, val_set, tmp_path / "run")
    with open(tmp_path / "run" / "train.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows and all(math.isfinite(float(r["loss_depth"])) and float(r["loss_depth"]) > 0 for r in rows)


def test_warm_start_copies_the_matching_tensors_and_keeps_the_rest_fresh(tmp_path):
    import pytest

    from multipark.io.errors import InputError
    from multipark.model import build_model
    from multipark.training.warm_start import resolve_init_path, warm_start

    geometry = dict(bev_height=40, bev_width=32, bev_resolution=0.8, bev_x_max=16.0, bev_y_max=12.8)
    torch.manual_seed(0)
    raster = build_model(tiny_config(**geometry))
    torch.save({"model": raster.state_dict(), "config": {}}, tmp_path / "raster.pt")
    torch.manual_seed(1)
    camera = build_model(tiny_config(input_mode="camera", camera_rig=str(write_tiny_rig(tmp_path)),
                                     camera_channels=(8, 8, 16), camera_features=8, **geometry))
    before = {k: v.clone() for k, v in camera.state_dict().items()}
    done = warm_start(camera, tmp_path / "raster.pt")
    after, source = camera.state_dict(), raster.state_dict()
    decoder = [k for k in after if k.startswith("decoder.")]
    assert decoder and all(torch.equal(after[k], source[k]) for k in decoder)
    assert done.copied >= len(decoder)
    first_conv = [k for k in done.skipped_shape if k.startswith("encoder.bev_encoder.")]
    assert first_conv  # the encoder's first convolution reads other channels: kept fresh
    assert all(torch.equal(after[k], before[k]) for k in first_conv)
    backbone = [k for k in after if ".camera.backbone." in k]
    assert backbone and set(backbone) <= set(done.fresh)
    assert all(torch.equal(after[k], before[k]) for k in backbone)
    assert "init_from" in done.summary(tmp_path / "raster.pt")
    torch.save({"model": {"other.weight": torch.zeros(2)}}, tmp_path / "other.pt")
    with pytest.raises(InputError, match="no tensor"):
        warm_start(camera, tmp_path / "other.pt")
    with pytest.raises(FileNotFoundError, match="init_from"):
        resolve_init_path(tmp_path / "missing.pt")
    assert resolve_init_path("multipark_default.pt").name == "multipark_default.pt"  # a shipped checkpoint's name


def test_a_run_recorded_before_newer_model_fields_still_resumes(tmp_path):
    """A camera run's recorded model section lacks fields added since (camera_heights, ...): their defaults."""
    import pytest

    from multipark.io.errors import InputError
    from multipark.model import build_model
    from multipark.training.checkpoint import rng_state, save_checkpoint
    from multipark.training.resume import check_resume
    from multipark.training.train_loop import make_optimizer

    cfg = TrainConfig(model=tiny_config(input_mode="camera", camera_rig=str(write_tiny_rig(tmp_path)),
                                        camera_channels=(8, 8, 16), camera_features=8), progress=False)
    model = build_model(cfg.model)
    opt = make_optimizer(model, cfg)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: 1.0)
    save_checkpoint(tmp_path / "last.pt", model, opt, sched, 3, cfg, [rng_state()])
    state = torch.load(tmp_path / "last.pt")
    for name in ("camera_heights", "camera_head_skip"):
        del state["config"]["model"][name]  # as code of an earlier version wrote it
    torch.save(state, tmp_path / "last.pt")
    check_resume(cfg, tmp_path)  # no error
    other = TrainConfig.from_dict({**cfg.to_dict(), "model": {**cfg.model.to_dict(), "camera_heights": [0.0, 1.0]}})
    with pytest.raises(InputError, match="model.camera_heights"):
        check_resume(other, tmp_path)
