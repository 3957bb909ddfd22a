"""Obstacle kinds per OCC cell, and the OCC loss weighted by them (``loss.occ_kind_weight``)."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
import torch

from multipark.bev.config import BEVConfig
from multipark.bev.raster import render_bev
from multipark.dataset.obstacle_kinds import CAR, FREE, kind_raster
from multipark.model import LossConfig
from multipark.model.criterion import MultiParkCriterion, kind_weights
from multipark.scenes.generator import generate_scenes
from multipark.scenes.model import OBSTACLE_KINDS
from multipark.training import NoiseConfig, TrainConfig, train
from multipark.training.datasets import prepare_data
from tests.test_model_batches import tiny_config


@pytest.mark.parametrize("fill", ["centre", "cover"])
def test_the_kinds_fill_exactly_the_occ_truth(fill):
    bev = BEVConfig(occ_fill=fill)
    seen = set()
    for scene in generate_scenes("extreme", "mixed", 4, 2024):
        kinds = kind_raster(scene, scene.start, bev)
        occ = render_bev(scene, scene.start, bev, with_esdf=False)["occ"]
        assert np.array_equal(kinds != FREE, occ > 0.5)
        seen |= {OBSTACLE_KINDS[c - 1] for c in np.unique(kinds) if c != FREE}
    assert "car" in seen and len(seen) >= 3  # cars and other kinds, each coded


def test_other_kinds_weigh_more_than_cars_and_free_cells():
    kinds = torch.tensor([[[FREE, CAR, CAR + 1, OBSTACLE_KINDS.index("box") + 1]]])
    assert kind_weights(kinds, 3.0).tolist() == [[[1.0, 1.0, 3.0, 3.0]]]


def test_a_kind_weighted_run_trains_and_a_missed_wall_costs_more(tmp_path):
    recipe = tmp_path / "recipe.yaml"
    recipe.write_text("dataset:\n  scenes: 2\n  seed: 5\n  shard_size: 2\n  difficulty_mix: {complex: 1.0}\n"
                      "  type_mix: {perpendicular: 1.0}\n  along_starts: 0\n")
    cfg = TrainConfig(model=tiny_config(), loss=LossConfig(rollout_top_k=1, occ_kind_weight=4.0), noise=NoiseConfig(),
                      batch_size=2, stage1_steps=2, stage2_steps=0, warmup_steps=0, log_every=1, val_every=0,
                      ckpt_every=100, progress=False, num_threads=1,
                      data=dict(train_dir=str(tmp_path / "train"), train_dataset=str(recipe),
                                val_dir=str(tmp_path / "val"), val_scenes=1, workers=1, max_points=64))
    train_set, val_set = prepare_data(cfg, report=False)
    item = train_set[0]
    assert item["occ_kinds"].shape == item["occ_gt"].shape
    assert torch.equal(item["occ_kinds"] != FREE, item["occ_gt"] > 0.5)
    train(cfg, train_set, val_set, tmp_path / "run")
    with open(tmp_path / "run" / "train.csv", newline="") as f:
        assert all(math.isfinite(float(r["loss_occ"])) for r in csv.DictReader(f))
    # the criterion: the same miss costs 4 times as much on a wall cell as on a car cell
    crit = MultiParkCriterion(cfg.loss, cfg.model, np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]]))
    logits = torch.full((1, 2, 2), -3.0)
    target = torch.tensor([[[1.0, 0.0], [0.0, 0.0]]])
    out = {"occ_logits": logits, "psd_logits": logits}
    batch = {"occ_gt": target, "psd_gt": target}
    car = crit.heatmap_losses(out, {**batch, "occ_kinds": torch.tensor([[[CAR, 0], [0, 0]]])})["loss_occ"]
    wall = crit.heatmap_losses(out, {**batch, "occ_kinds": torch.tensor([[[OBSTACLE_KINDS.index("wall") + 1, 0],
                                                                         [0, 0]]])})["loss_occ"]
    free = torch.nn.functional.softplus(torch.tensor(-3.0))  # the loss of each correctly free cell
    assert torch.isclose((wall * 4 - 3 * free), 4 * (car * 4 - 3 * free))
    with pytest.raises(ValueError, match="occ_kinds"):
        crit.heatmap_losses(out, batch)
