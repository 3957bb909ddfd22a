"""Raster mode with test-time perception errors, and `multipark plan` in both input modes."""

from __future__ import annotations

import json

import numpy as np
import torch

from multipark.cli.main import main
from multipark.planner.learned import LearnedPlanner
from multipark.training.perception_noise import NoiseConfig, load_noise_config
from tests.camera_helpers import write_tiny_rig
from tests.helpers import assert_one_line_error, simple_scene, write_scene_and_plans
from tests.test_camera_planner import _save
from tests.test_model_batches import tiny_config


def test_the_packaged_preset_loads_and_bad_files_name_themselves(tmp_path):
    cfg = load_noise_config("perception_errors")
    assert cfg.enabled and cfg.drop_prob == 1.0 and cfg.shift_max_px == 2
    bad = tmp_path / "bad.yaml"
    bad.write_text("drop_prob: 3.0\n")
    try:
        load_noise_config(str(bad))
    except Exception as e:  # InputError naming the file
        assert "bad.yaml" in str(e) and "drop_prob" in str(e)
    else:
        raise AssertionError("an out-of-range probability was accepted")


def test_the_raster_planner_sees_corrupted_rasters_drawn_per_scene(tmp_path):
    ckpt = tmp_path / "raster.pt"
    _save(ckpt, tiny_config())
    scene = simple_scene()
    exact = LearnedPlanner(ckpt).features(scene)["bev"]
    errors = NoiseConfig(drop_prob=1.0, drop_blob_prob=1.0, shift_prob=0.0, slot_jitter_prob=0.0, psd_drop_prob=0.0)
    noisy = LearnedPlanner(ckpt, perception_errors=errors).features(scene)["bev"]
    assert exact[0, 0].sum() > 0 and noisy[0, 0].sum() == 0  # every obstacle blob dropped
    assert torch.equal(noisy[0, 1:], exact[0, 1:])  # markings and target untouched
    shifted = NoiseConfig(drop_prob=0.0, shift_prob=1.0, shift_max_px=2, slot_jitter_prob=0.0, psd_drop_prob=0.0)
    a = LearnedPlanner(ckpt, perception_errors=shifted, perception_seed=1).features(scene)["bev"]
    b = LearnedPlanner(ckpt, perception_errors=shifted, perception_seed=1).features(scene)["bev"]
    assert torch.equal(a, b)  # deterministic per (seed, scene)
    seeds = [LearnedPlanner(ckpt, perception_errors=shifted, perception_seed=s).features(scene)["bev"]
             for s in range(6)]
    assert any(not torch.equal(x[0, 0], exact[0, 0]) for x in seeds)  # obstacles do move
    assert all(torch.equal(x[0, 2], exact[0, 2]) for x in seeds)  # the target does not


def test_plan_cli_with_perception_errors_and_with_a_camera_checkpoint(tmp_path, capsys):
    scenes, _ = write_scene_and_plans(tmp_path)
    raster = tmp_path / "raster.pt"
    _save(raster, tiny_config())
    out = tmp_path / "plans.json"
    assert main(["plan", str(scenes), "--checkpoint", str(raster), "--out", str(out), "--no-progress",
                 "--perception-errors", "--perception-seed", "4"]) == 0
    pf = json.loads(out.read_text())
    assert pf["perception_errors"]["seed"] == 4 and pf["perception_errors"]["drop_prob"] == 1.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("shift_max_px: -1\n")
    capsys.readouterr()
    code = main(["plan", str(scenes), "--checkpoint", str(raster), "--out", str(out), "--perception-errors", str(bad)])
    assert "bad.yaml" in assert_one_line_error(code, capsys.readouterr().err)
    cam = tmp_path / "camera.pt"
    _save(cam, tiny_config(input_mode="camera", camera_rig=str(write_tiny_rig(tmp_path)), camera_channels=(8, 8, 16),
                           camera_features=8, n_segments=3))
    assert main(["plan", str(scenes), "--checkpoint", str(cam), "--out", str(out), "--no-progress",
                 "--camera-seed", "2", "--keep-unsafe", "--occ-threshold", "0.4"]) == 0  # untrained: may be unsafe
    pf = json.loads(out.read_text())
    assert pf["planner"] == "multipark-camera" and pf["camera"]["seed"] == 2 and pf["camera"]["occ_threshold"] == 0.4
    from multipark.planner.learned import BEAM_TOP_K

    assert pf["decoding"] == "beam" and pf["top_k"] == BEAM_TOP_K == 15  # the beam's default branching, recorded
    assert any(p["ok"] for p in pf["plans"])
    assert all(np.allclose(p["path"]["segments"][0]["poses"][0], simple_scene(p["scene_id"]).start)
               for p in pf["plans"] if p["ok"])
    capsys.readouterr()
    code = main(["plan", str(scenes), "--checkpoint", str(cam), "--out", str(out), "--perception-errors"])
    assert "camera" in assert_one_line_error(code, capsys.readouterr().err)
    code = main(["plan", str(scenes), "--checkpoint", str(raster), "--out", str(out), "--occ-threshold", "0.4"])
    assert "--occ-threshold" in assert_one_line_error(code, capsys.readouterr().err)
    code = main(["plan", str(scenes), "--checkpoint", str(cam), "--out", str(out), "--occ-threshold", "2"])
    assert "OCC threshold" in assert_one_line_error(code, capsys.readouterr().err)
