"""The training loop: overfitting, exact resume, checkpoints, logs, configs, validation hook."""

from __future__ import annotations

import csv
import math

import pytest
import torch

from multipark.model import LossConfig, build_model
from multipark.model.load import load_model
from multipark.training import NoiseConfig, SyntheticParkingDataset, TrainConfig, load_config, save_config, train
from multipark.training.checkpoint import load_checkpoint, rng_state, save_checkpoint
from multipark.training.schedule import lr_multiplier
from multipark.training.train_loop import make_optimizer
from tests.test_model_batches import synthetic_batch, tiny_config


def _config(**kw) -> TrainConfig:
    base = dict(model=tiny_config(), loss=LossConfig(rollout_top_k=2), noise=NoiseConfig(enabled=False), batch_size=4,
                stage1_steps=150, stage2_steps=0, lr=3e-3, stage2_lr=1e-3, warmup_steps=10, weight_decay=0.0,
                log_every=1, val_every=0, ckpt_every=1000, progress=False, num_threads=1)
    base.update(kw)
    return TrainConfig(**base)


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_training_overfits_a_handful_of_samples(tmp_path):
    cfg = _config()
    ds = SyntheticParkingDataset(4, cfg.model, seed=1, n_points=64)
    final = train(cfg, ds, None, tmp_path)
    assert final == tmp_path / "final.pt" and final.exists()
    loss = [float(r["loss"]) for r in _rows(tmp_path / "train.csv")]
    assert len(loss) == 150
    first, last = sum(loss[:5]) / 5, sum(loss[-5:]) / 5
    assert last < first / 10, (first, last)
    loaded = load_model(final)
    assert loaded.config.to_dict() == cfg.model.to_dict() and loaded.vehicle == cfg.get_vehicle()
    assert load_checkpoint(final)["config"] == cfg.to_dict() and not loaded.model.training


def test_resume_continues_exactly(tmp_path):
    """N steps straight == N/2 steps, checkpoint, resume, N/2 steps (across the stage switch, noise and dropout on)."""
    kw = dict(model=tiny_config(dropout=0.1), noise=NoiseConfig(), stage1_steps=3, stage2_steps=3, log_every=1)
    ds = SyntheticParkingDataset(12, tiny_config(), seed=3, n_points=64)
    straight = train(_config(**kw), ds, None, tmp_path / "a")
    half = train(_config(stop_at_step=3, **kw), ds, None, tmp_path / "b")
    assert half.name == "last.pt" and load_checkpoint(half)["step"] == 3
    resumed = train(_config(**kw), ds, None, tmp_path / "b", resume=True)
    sa, sb = load_checkpoint(straight), load_checkpoint(resumed)
    assert sa["step"] == sb["step"] == 6
    for name, p in sa["model"].items():
        assert torch.equal(p, sb["model"][name]), name
    cols = ("step", "stage", "lr", "loss", "loss_endpoint")
    ra = [{c: r[c] for c in cols} for r in _rows(tmp_path / "a" / "train.csv")]
    rb = [{c: r[c] for c in cols} for r in _rows(tmp_path / "b" / "train.csv")]
    assert ra == rb and len(ra) == 6 and ra[-1]["stage"] == "2"


def test_save_load_gives_identical_outputs(tmp_path):
    torch.manual_seed(0)
    cfg = _config()
    model = build_model(cfg.model).eval()
    opt = make_optimizer(model, cfg)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: 1.0)
    save_checkpoint(tmp_path / "m.pt", model, opt, sched, 7, cfg, [rng_state()])
    loaded = load_model(tmp_path / "m.pt").model
    b = synthetic_batch(cfg.model, 3)
    a, c = model.generate(b["bev"], b["target_pose"], 2), loaded.generate(b["bev"], b["target_pose"], 2)
    assert all(torch.equal(a[k], c[k]) for k in a)
    with pytest.raises(FileNotFoundError):
        load_model(tmp_path / "missing.pt")


def test_validation_hook_and_builtin_metrics(tmp_path):
    cfg = _config(stage1_steps=4, val_max_samples=3, val_batch_size=2)
    ds = SyntheticParkingDataset(8, cfg.model, seed=2, n_points=64)
    seen = {}

    def hook(result):
        seen.update(result)
        return {"my_metric": float(result["final_pose"].shape[0])}

    train(cfg, ds, ds, tmp_path, val_hook=hook)
    assert seen["final_pose"].shape == (3, 2, 3) and seen["waypoints"].shape[:3] == (3, 2, cfg.model.n_segments)
    assert seen["collision"].dtype == bool
    val = _rows(tmp_path / "val.csv")
    assert len(val) == 1 and float(val[0]["my_metric"]) == 3.0
    for key in ("val_loss", "val_pos_err", "val_heading_err_deg", "val_coll_rate", "val_reach_rate"):
        assert math.isfinite(float(val[0][key])), key


def test_shipped_configs_load_and_round_trip(tmp_path):
    cpu, paper = load_config("multipark_cpu"), load_config("multipark_paper")
    assert (cpu.model.bev_height, cpu.model.bev_width, cpu.model.bev_resolution) == (200, 160, 0.2)
    assert (paper.model.bev_height, paper.model.bev_width, paper.model.bev_resolution) == (800, 400, 0.05)
    assert paper.batch_size == 32 and paper.loss.rollout_top_k == paper.model.pad_index
    save_config(cpu, tmp_path / "c.yaml")
    assert load_config(tmp_path / "c.yaml").to_dict() == cpu.to_dict()
    (tmp_path / "bad.yaml").write_text("model:\n  d_modle: 32\n")
    with pytest.raises(ValueError, match="d_modle"):
        load_config(tmp_path / "bad.yaml")
    with pytest.raises(ValueError, match="outcome_modalities"):
        TrainConfig(loss=LossConfig(outcome_modalities="some"))


def test_lr_schedule_warms_up_and_restarts_for_stage2():
    cfg = _config(stage1_steps=100, stage2_steps=50, warmup_steps=10, lr=1e-3, stage2_lr=2e-4, min_lr_ratio=0.1)
    assert lr_multiplier(cfg, 0) == pytest.approx(0.1)
    assert lr_multiplier(cfg, 9) == pytest.approx(1.0)
    assert lr_multiplier(cfg, 99) == pytest.approx(0.1, abs=1e-3)
    assert lr_multiplier(cfg, 100) == pytest.approx(0.2)
    assert lr_multiplier(cfg, 149) == pytest.approx(0.02, abs=1e-3)


def test_too_small_a_dataset_is_refused(tmp_path):
    with pytest.raises(ValueError, match="fewer than one global batch"):
        train(_config(batch_size=8), SyntheticParkingDataset(4, tiny_config()), None, tmp_path)
