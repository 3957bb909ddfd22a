"""Camera-mode planning without an oracle: the planner sees observations (images, rig, start, picked slot), never the scene."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from multipark.bev.raster import BEVExtentWarning
from multipark.camera.jpeg import jpeg_round_trip
from multipark.camera.renderer import Renderer
from multipark.data.features import build_features
from multipark.io.errors import InputError
from multipark.model import build_model
from multipark.planner.camera_planner import CAMERA_OCC_THRESHOLD, CameraPipeline, CameraPlanner
from multipark.planner.camera_sensor import CameraSensor
from multipark.planner.factory import learned_planner
from multipark.planner.learned import LearnedPlanner
from multipark.planner.observation import OBSERVATION_FIELDS, CameraObservation
from multipark.planner.selection import SelectionConfig
from multipark.training import TrainConfig
from tests.camera_helpers import write_tiny_rig
from tests.helpers import simple_scene
from tests.test_model_batches import tiny_config

KEEP_UNSAFE = SelectionConfig(refuse_unsafe=False)  # the tiny untrained network's paths may fail the safe test


def _save(path, model_config) -> None:
    torch.manual_seed(0)
    model = build_model(model_config)
    torch.save({"model": model.state_dict(), "config": TrainConfig(model=model_config).to_dict()}, path)


@pytest.fixture(scope="module")
def camera_ckpt(tmp_path_factory):
    folder = tmp_path_factory.mktemp("camera-planner")
    cfg = tiny_config(input_mode="camera", camera_rig=str(write_tiny_rig(folder)), camera_channels=(8, 8, 16),
                      camera_features=8, n_segments=3)
    path = folder / "camera.pt"
    _save(path, cfg)
    return path


class _Poison:
    """A scene stand-in that fails on any attribute read: whoever reads it after the sensor is an oracle."""

    def __getattr__(self, name):
        raise AssertionError(f"the planner read scene.{name}")


class _RecordedSensor:
    """Returns a prepared observation for any 'scene' without looking at it."""

    def __init__(self, obs: CameraObservation):
        self.obs = obs

    def observe(self, scene) -> CameraObservation:
        return self.obs


def test_observations_carry_no_scene_geometry():
    names = {f.name for f in dataclasses.fields(CameraObservation)}
    assert names == set(OBSERVATION_FIELDS)
    assert not names & {"obstacles", "slots", "bounds", "bev", "occ", "psd"}


def test_the_sensor_renders_deterministic_images_of_the_rig(tmp_path):
    sensor = CameraSensor(write_tiny_rig(tmp_path), seed=3)
    scene = simple_scene()
    a, b = sensor.observe(scene), sensor.observe(scene)
    assert a.images.shape == (4, 3, 24, 40) and a.images.dtype == np.uint8
    assert np.array_equal(a.images, b.images) and a.camera_names == sensor.rig.names
    assert not np.array_equal(a.images, CameraSensor(sensor.rig, seed=4).observe(scene).images)
    assert np.array_equal(a.start, scene.start) and np.array_equal(a.target_corners, scene.target.corners)
    # the images are the rendering after the JPEG round trip the training images took
    rendered = Renderer(sensor.rig).render(scene, sensor.rng(scene.id))
    expected = np.stack([jpeg_round_trip(rendered[n]).transpose(2, 0, 1) for n in sensor.rig.names])
    assert np.array_equal(a.images, expected)
    raw = CameraSensor(sensor.rig, seed=3, quality=None).observe(scene).images
    assert not np.array_equal(raw, a.images)


def test_camera_planner_plans_from_the_observation_alone(camera_ckpt):
    planner = CameraPlanner(camera_ckpt, top_k=2, selection_config=KEEP_UNSAFE)
    scene = simple_scene()
    obs = CameraSensor(planner.model_config.camera_rig).observe(scene)
    # the pipeline hands the planner only what the sensor returned: reading the scene fails
    pipeline = CameraPipeline(planner, _RecordedSensor(obs))
    plan = pipeline.plan(_Poison())
    assert plan.ok and plan.scene_id == scene.id and plan.path.segments
    assert np.allclose(plan.path.segments[0].poses[0], scene.start)
    # and the plan is the one the planner makes of the observation itself
    direct = planner.plan_observation(obs)
    assert np.array_equal(direct.path.segments[0].poses, plan.path.segments[0].poses)


def test_camera_inputs_are_the_pick_and_the_images(camera_ckpt):
    planner = CameraPlanner(camera_ckpt)
    scene = simple_scene()
    obs = CameraSensor(planner.model_config.camera_rig).observe(scene)
    x = planner.inputs(obs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BEVExtentWarning)
        exact = build_features(scene, None, planner.bev, max_points=1)
    assert torch.equal(x["bev"][0, :2], torch.zeros_like(x["bev"][0, :2]))  # no OCC / PSD input
    assert np.array_equal(x["bev"][0, 2].numpy(), exact["bev"][2])  # the picked slot, as in training
    assert np.allclose(x["target_pose"][0].numpy(), exact["target_pose"], atol=1e-6)
    assert torch.equal(x["images"][0], torch.from_numpy(obs.images))


def test_the_selection_tests_the_networks_own_occupancy(camera_ckpt, monkeypatch):
    planner = CameraPlanner(camera_ckpt, top_k=2)
    obs = CameraSensor(planner.model_config.camera_rig).observe(simple_scene())
    head = planner.model.encoder.bev_encoder.occ_head.out
    import multipark.planner.camera_planner as cp

    seen = []
    real = cp.CandidateSelector

    def recording(occ, *args, **kw):
        seen.append(np.array(occ))
        return real(occ, *args, **kw)

    monkeypatch.setattr(cp, "CandidateSelector", recording)
    head.bias.data.fill_(0.0)
    x = planner.inputs(obs)
    planner.candidates([x])
    logits = planner.model.encode(x["bev"], x["target_pose"], x["images"])["occ_logits"][0]
    assert np.array_equal(seen[-1], (torch.sigmoid(logits) >= planner.occ_threshold).float().numpy())  # the network's, thresholded
    for bias, expected in ((20.0, 1.0), (-20.0, 0.0)):  # the OCC head says: everything occupied / all free
        head.bias.data.fill_(bias)
        cands, occ = planner.candidates([planner.inputs(obs)])
        assert np.all(occ[0] == expected) and cands[0]
    # everything perceived occupied: no candidate can be safe under the planner's own selection
    head.bias.data.fill_(20.0)
    from multipark.planner.selection import CandidateSelector

    _, occ = planner.candidates([planner.inputs(obs)])
    sel = CandidateSelector(occ[0], planner.bev, planner.vehicle, planner.selection_config)
    cands, _ = planner.candidates([planner.inputs(obs)])
    assert not any(sel.path_safe(c.path) for c in cands[0])
    head.bias.data.fill_(-20.0)
    cands, occ = planner.candidates([planner.inputs(obs)])
    sel = CandidateSelector(occ[0], planner.bev, planner.vehicle, planner.selection_config)
    assert sel.path_safe(cands[0][0].path)  # all free: the best candidate is safe


def test_the_occ_threshold_sets_what_the_planner_counts_occupied(camera_ckpt, tmp_path):
    obs = CameraSensor(CameraPlanner(camera_ckpt).model_config.camera_rig).observe(simple_scene())
    low = learned_planner(camera_ckpt, occ_threshold=0.2).planner
    high = learned_planner(camera_ckpt, occ_threshold=0.8).planner
    assert (low.occ_threshold, high.occ_threshold) == (0.2, 0.8)
    assert CameraPlanner(camera_ckpt).occ_threshold == CAMERA_OCC_THRESHOLD  # the default
    x = low.inputs(obs)
    logits = low.model.encode(x["bev"], x["target_pose"], x["images"])["occ_logits"][0]
    p = torch.sigmoid(logits).detach().numpy()
    _, occ_low = low.candidates([x])
    _, occ_high = high.candidates([high.inputs(obs)])
    assert np.array_equal(occ_low[0], (p >= 0.2).astype(np.float32))
    assert np.array_equal(occ_high[0], (p >= 0.8).astype(np.float32))
    assert occ_low[0].sum() >= occ_high[0].sum()
    for bad in (0.0, 1.5, -0.1):
        with pytest.raises(InputError, match="OCC threshold"):
            CameraPlanner(camera_ckpt, occ_threshold=bad)
    raster = tmp_path / "raster.pt"
    _save(raster, tiny_config())
    with pytest.raises(InputError, match="OCC threshold"):  # a raster planner reads its OCC as input
        learned_planner(raster, occ_threshold=0.3)


def test_the_factory_picks_the_mode_and_the_raster_planner_refuses_camera_checkpoints(camera_ckpt, tmp_path):
    assert isinstance(learned_planner(camera_ckpt), CameraPipeline)
    with pytest.raises(InputError, match="camera-mode"):
        LearnedPlanner(camera_ckpt)
    raster = tmp_path / "raster.pt"
    _save(raster, tiny_config())
    assert isinstance(learned_planner(raster), LearnedPlanner)
    with pytest.raises(InputError, match="not a camera-mode checkpoint"):
        CameraPlanner(raster)


def test_the_pipeline_pickles_for_worker_processes(camera_ckpt):
    import pickle

    pipeline = learned_planner(camera_ckpt, top_k=2, selection_config=KEEP_UNSAFE)
    scene = simple_scene()
    before = pipeline.plan(scene)
    after = pickle.loads(pickle.dumps(pipeline)).plan(scene)
    assert after.ok == before.ok and np.array_equal(after.path.segments[0].poses, before.path.segments[0].poses)


def test_the_cards_score_a_camera_pipeline_and_record_its_settings(camera_ckpt, tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("model_card", Path(__file__).parents[1] / "scripts" / "model_card.py")
    card = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(card)
    pipeline = learned_planner(camera_ckpt, top_k=2)
    assert pipeline.selection == pipeline.planner.selection == "safety"
    result = card.score(pipeline, [simple_scene()], "camera-one", tmp_path, workers=1)
    assert result["card_planner"] == {"top_k": 2, "decoding": pipeline.decoding, "selection": "safety"}
    assert (tmp_path / "camera-one.json").exists() and len(result["scenes"]) == 1
