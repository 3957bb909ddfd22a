"""Camera mode for every baseline: trained from images through the shared encoder, planned by the camera planner."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from multipark.model import LossConfig, build_anchors, build_criterion, build_model, build_targets
from multipark.planner.camera_planner import CameraPipeline, CameraPlanner
from multipark.planner.camera_sensor import CameraSensor
from multipark.planner.selection import SelectionConfig
from multipark.training import TrainConfig
from multipark.training.step import compute_losses, train_step
from multipark.training.validation import validate
from tests.camera_helpers import write_tiny_rig
from tests.helpers import simple_scene
from tests.test_baselines import KINDS, _batch, _check_generate
from tests.test_camera_model import camera_config, images_for
from tests.test_camera_planner import _Poison, _RecordedSensor

torch.set_num_threads(1)

# every baseline kind (goalstatus has no OCC input, which camera mode does not switch off) and the
# output its criterion reads the path from
BASELINES = {"onlyreg": "ds", "parkinge2e": "token_logits", "parkingmlp": "path_poses", "transfuser": "path_points",
             "transparking": "x_logits"}


@pytest.fixture(scope="module")
def rig_file(tmp_path_factory):
    return write_tiny_rig(tmp_path_factory.mktemp("rig"))


def _camera_batch(cfg, n: int = 4) -> dict:
    batch = _batch(cfg, n)
    batch["images"] = images_for(cfg, n)
    return batch


def _trained_checkpoint(path, cfg, steps: int = 10) -> None:
    """A camera-mode checkpoint of ``cfg`` after a few optimizer steps on images (an untrained token
    decoder may end its sequence at once)."""
    torch.manual_seed(0)
    model, anchors = build_model(cfg), build_anchors(cfg)
    criterion = build_criterion(LossConfig(), cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    batch = _camera_batch(cfg)
    for _ in range(steps):
        train_step(model, criterion, anchors, opt, batch, 1)
    torch.save({"model": model.state_dict(), "config": TrainConfig(model=cfg).to_dict()}, path)


def _forward(model, criterion, anchors, batch: dict, **change) -> dict:
    """The model's forward on ``batch`` with the entries of ``change`` replaced, as the training step calls it."""
    batch = {**batch, **change}
    if hasattr(criterion, "model_inputs"):
        return model(batch["bev"], batch["target_pose"], **criterion.model_inputs(batch), images=batch["images"])
    return model(batch["bev"], batch["target_pose"], build_targets(batch, anchors).starts, images=batch["images"])


@pytest.mark.parametrize("name", sorted(BASELINES))
def test_a_camera_mode_baseline_trains_from_the_images_and_reads_no_occ_or_psd(name, rig_file):
    torch.manual_seed(0)
    cfg = camera_config(rig_file, **KINDS[name])
    model, anchors = build_model(cfg), build_anchors(cfg)
    criterion = build_criterion(LossConfig(rollout_top_k=1), cfg)
    batch = _camera_batch(cfg)
    total, terms = compute_losses(model, criterion, anchors, batch, stage=1)
    assert torch.isfinite(total) and {"loss_occ", "loss_psd"} <= set(terms) and set(terms) <= set(criterion.weight_dict)
    total.backward()
    assert [n for n, p in model.named_parameters() if p.grad is None] == []  # the image backbone among them
    assert any(float(p.grad.abs().sum()) > 0 for p in model.encoder.camera.parameters())
    with pytest.raises(ValueError, match="needs images"):
        compute_losses(model, criterion, anchors, {k: v for k, v in batch.items() if k != "images"}, stage=1)

    model.eval()
    with torch.no_grad():
        ref = _forward(model, criterion, anchors, batch)
        rasters = batch["bev"].clone()
        rasters[:, :2] = torch.rand_like(rasters[:, :2])  # OCC and PSD replaced: nothing changes
        same = _forward(model, criterion, anchors, batch, bev=rasters)
        other = _forward(model, criterion, anchors, batch, images=images_for(cfg, 4, seed=9))
    for k in ref:
        assert torch.equal(ref[k], same[k]), k
    for k in (BASELINES[name], "occ_logits"):
        assert not torch.allclose(ref[k], other[k]), k  # the path and the perception come from the images
    gen = model.generate(batch["bev"], batch["target_pose"], top_k=1, images=batch["images"])
    _check_generate(cfg, gen, 4)
    scene = model.encode(batch["bev"], batch["target_pose"], batch["images"])
    given = model.generate(batch["bev"], batch["target_pose"], top_k=1, scene=scene)
    assert all(torch.equal(gen[k], given[k]) for k in gen)  # a given scene is the one the images give
    items = [{k: v[i] for k, v in batch.items()} for i in range(4)]
    metrics = validate(model, criterion, anchors, items, torch.device("cpu"), batch_size=2)
    assert np.isfinite(metrics["val_loss"]) and np.isfinite(metrics["val_pos_err"])


@pytest.mark.parametrize("name", sorted(BASELINES))
def test_a_camera_mode_baseline_checkpoint_plans_from_an_observation(name, rig_file, tmp_path):
    path = tmp_path / f"{name}.pt"
    _trained_checkpoint(path, camera_config(rig_file, **KINDS[name]))
    # untrained: its paths may fail the safe test; the planner returns them here rather than give up
    planner = CameraPlanner(path, top_k=1, decoding="rollout", selection_config=SelectionConfig(refuse_unsafe=False))
    assert planner.name == f"{name}-camera" and planner.decoding == "rollout"
    scene = simple_scene()
    obs = CameraSensor(planner.model_config.camera_rig).observe(scene)
    plan = CameraPipeline(planner, _RecordedSensor(obs)).plan(_Poison())  # reading the scene would fail
    assert plan.ok and plan.scene_id == scene.id and plan.path.segments
    assert np.allclose(plan.path.segments[0].poses[0], scene.start)
    assert [p.ok for p in planner.plan_observations([obs, obs])] == [True, True]
