"""Runs that differ in stage-2 fields only share one stage 1 (multipark/training/stage1_share.py)."""

from __future__ import annotations

import pytest
import torch

from multipark.io.errors import InputError
from multipark.model import LossConfig
from multipark.training import NoiseConfig, SyntheticParkingDataset, TrainConfig, train
from multipark.training.checkpoint import load_checkpoint
from multipark.training.stage1_share import shared_stage1_step, shares_stage1, start_from_stage1
from tests.test_model_batches import tiny_config


def _config(**loss) -> TrainConfig:
    return TrainConfig(model=tiny_config(dropout=0.1), loss=LossConfig(rollout_top_k=2, **loss), noise=NoiseConfig(),
                       batch_size=4, stage1_steps=4, stage2_steps=3, lr=3e-3, stage2_lr=1e-3, warmup_steps=2,
                       weight_decay=0.0, log_every=1, val_every=0, ckpt_every=1000, progress=False, num_threads=1)


def test_a_run_started_from_a_shared_stage1_ends_as_the_run_trained_whole(tmp_path):
    ds = SyntheticParkingDataset(12, tiny_config(), seed=3, n_points=64)
    train(_config(), ds, None, tmp_path / "source")  # outcome on every modality
    variant = _config(outcome_modalities="winner", w_endpoint=0.0)
    whole = train(variant, ds, None, tmp_path / "whole")
    assert start_from_stage1(tmp_path / "source", variant, tmp_path / "shared", name="source") == 4
    assert shared_stage1_step(tmp_path / "shared") == 4 and shared_stage1_step(tmp_path / "whole") == 0
    shared = train(variant, ds, None, tmp_path / "shared", resume=True)
    a, b = load_checkpoint(whole), load_checkpoint(shared)
    assert a["step"] == b["step"] == 7 and b["config"] == variant.to_dict()
    for name, p in a["model"].items():
        assert torch.equal(p, b["model"][name]), name
    # the stage-2 weights differ from the source's: the variant's own stage 2 ran
    source = load_checkpoint(tmp_path / "source" / "final.pt")
    assert any(not torch.equal(p, source["model"][k]) for k, p in b["model"].items())
    steps = [int(line.split(",")[0]) for line in (tmp_path / "shared" / "train.csv").read_text().splitlines()[1:]]
    assert steps == list(range(1, 8))


def test_only_stage2_fields_may_differ():
    base = _config()
    assert shares_stage1(base, _config(imitation_weight=0.0))
    assert shares_stage1(base, _config(outcome_modalities="none"))
    assert not shares_stage1(base, _config(w_waypoint=2.0))  # a stage-1 loss weight
    longer = _config()
    longer.stage1_steps = 5
    assert not shares_stage1(base, longer)
    no_stage2 = _config()
    no_stage2.stage2_steps = 0
    assert not shares_stage1(base, no_stage2)


def test_a_source_with_another_stage1_is_refused(tmp_path):
    ds = SyntheticParkingDataset(12, tiny_config(), seed=3, n_points=64)
    train(_config(), ds, None, tmp_path / "source")
    with pytest.raises(InputError, match="loss.w_waypoint"):
        start_from_stage1(tmp_path / "source", _config(w_waypoint=2.0), tmp_path / "other")
    with pytest.raises(InputError, match="stage1.pt"):
        start_from_stage1(tmp_path / "nothing", _config(), tmp_path / "other2")


def test_the_variant_takes_its_own_stage2_learning_rate_from_the_first_step(tmp_path):
    ds = SyntheticParkingDataset(12, tiny_config(), seed=3, n_points=64)
    train(_config(), ds, None, tmp_path / "source")  # stage2_lr 1e-3
    variant = _config()
    variant.stage2_lr = 2e-4
    whole = train(variant, ds, None, tmp_path / "whole")
    start_from_stage1(tmp_path / "source", variant, tmp_path / "shared")
    shared = train(variant, ds, None, tmp_path / "shared", resume=True)
    a, b = load_checkpoint(whole), load_checkpoint(shared)
    for name, p in a["model"].items():
        assert torch.equal(p, b["model"][name]), name
    lrs = [line.split(",")[2] for line in (tmp_path / "shared" / "train.csv").read_text().splitlines()[1:]]
    assert lrs == [line.split(",")[2] for line in (tmp_path / "whole" / "train.csv").read_text().splitlines()[1:]]
