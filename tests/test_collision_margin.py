"""The stage-2 collision loss may keep a margin to obstacles (loss.collision_margin)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from multipark.model import LossConfig
from multipark.model.criterion import MultiParkCriterion, grown_outline
from multipark.training import TrainConfig
from multipark.training.stage1_share import shares_stage1
from multipark.vehicle import Vehicle
from tests.test_model_batches import tiny_config


def test_the_grown_outline_is_the_body_rectangle_grown_on_every_side():
    body = Vehicle().body_outline()
    grown = grown_outline(body, 0.15)
    assert grown.shape == (4, 2)
    np.testing.assert_allclose(grown.min(0), body.min(0) - 0.15, atol=1e-9)
    np.testing.assert_allclose(grown.max(0), body.max(0) + 0.15, atol=1e-9)


def test_a_point_within_the_margin_is_penalised_only_with_a_margin():
    body = Vehicle().body_outline()
    plain = MultiParkCriterion(LossConfig(), tiny_config(), body)
    margin = MultiParkCriterion(LossConfig(collision_margin=0.15), tiny_config(), body)
    assert plain.outcome_esdf is plain.esdf and margin.outcome_esdf is not margin.esdf
    front = float(body[:, 0].max())
    near = torch.tensor([[front + 0.08, 0.0]])  # 8 cm in front of the bumper: outside the body
    inside = torch.tensor([[front - 0.3, 0.0]])
    assert float(plain.outcome_esdf(near)) == 0.0 and float(margin.outcome_esdf(near)) < -0.03
    assert float(margin.outcome_esdf(inside)) < float(plain.outcome_esdf(inside)) < 0.0  # deeper with the margin
    assert float(margin.esdf(near)) == 0.0  # validation's collision figures keep the body itself


def test_the_margin_is_a_stage2_field_absent_from_configs_without_it():
    plain = TrainConfig(model=tiny_config())
    with_margin = TrainConfig(model=tiny_config(), loss=LossConfig(collision_margin=0.1))
    assert "collision_margin" not in plain.to_dict()["loss"]
    assert TrainConfig.from_dict(with_margin.to_dict()).loss.collision_margin == 0.1
    assert shares_stage1(plain, with_margin)
    with pytest.raises(ValueError, match="collision_margin"):
        LossConfig(collision_margin=-0.1)


def test_the_margin_changes_the_stage2_collision_loss_only(tmp_path):
    """Same data, weights and seeds: stage-1 losses are equal with and without the margin; the stage-2
    collision loss is larger with it."""
    import csv

    from multipark.training import NoiseConfig, SyntheticParkingDataset, train

    ds = SyntheticParkingDataset(12, tiny_config(), seed=3, n_points=64)

    def run(margin: float, name: str) -> list[dict]:
        cfg = TrainConfig(model=tiny_config(), loss=LossConfig(rollout_top_k=2, collision_margin=margin),
                          noise=NoiseConfig(enabled=False), batch_size=4, stage1_steps=2, stage2_steps=2,
                          warmup_steps=1, log_every=1, val_every=0, ckpt_every=1000, progress=False, num_threads=1)
        train(cfg, ds, None, tmp_path / name)
        with (tmp_path / name / "train.csv").open() as f:
            return list(csv.DictReader(f))

    plain, grown = run(0.0, "plain"), run(0.5, "grown")
    assert [r["loss"] for r in plain[:2]] == [r["loss"] for r in grown[:2]]  # stage 1 reads no margin
    assert float(grown[2]["loss_collision"]) > float(plain[2]["loss_collision"])  # the first stage-2 step
