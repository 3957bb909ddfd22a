"""ONNX export and the ONNX Runtime back end: the same candidates as torch, for both decodings and input modes.

The exported encoder runs in float32; the shipped checkpoint's torch encoder runs under bfloat16
autocast (``encoder_bf16``, a torch CPU speed setting), so parity is measured against the torch
network with that switch off: the network the graphs hold.
"""

from __future__ import annotations

import copy
import json
import pickle
import sys

import numpy as np
import pytest
import torch

pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")

from multipark.cli.main import main  # noqa: E402
from multipark.export import export_onnx  # noqa: E402
from multipark.export.graphs import GatherIPM, ScatterLift  # noqa: E402
from multipark.export.ort_model import load_ort_model, onnx_export_for  # noqa: E402
from multipark.io.scene_io import write_scenes  # noqa: E402
from multipark.model import build_model  # noqa: E402
from multipark.model.load import load_model  # noqa: E402
from multipark.planner.camera_planner import CameraPlanner  # noqa: E402
from multipark.planner.camera_sensor import CameraSensor  # noqa: E402
from multipark.planner.factory import learned_planner  # noqa: E402
from multipark.planner.learned import DEFAULT_CHECKPOINT, LearnedPlanner  # noqa: E402
from multipark.scenes.generator import generate_scenes  # noqa: E402
from multipark.training import TrainConfig  # noqa: E402
from tests.camera_helpers import write_tiny_rig  # noqa: E402
from tests.helpers import simple_scene  # noqa: E402
from tests.test_model_batches import tiny_config  # noqa: E402

TOL = 1e-4


@pytest.fixture(scope="module")
def raster_export(tmp_path_factory):
    folder = tmp_path_factory.mktemp("onnx") / "default"
    export_onnx(DEFAULT_CHECKPOINT, folder)
    return folder


@pytest.fixture(scope="module")
def scenes():
    out = []
    for level, n in (("normal", 4), ("complex", 3), ("extreme", 3)):
        out += generate_scenes(level, "mixed", n, seed=11)
    return out


def _float32(planner):
    """The torch planner's network with its encoder in float32, as exported."""
    planner.model = copy.deepcopy(planner.model)
    planner.model.encoder.bev_encoder.bf16 = False
    if planner.beam is not None:
        planner.beam.model = planner.model
    return planner


def _pair(raster_export, **kw):
    torch_planner = _float32(LearnedPlanner(DEFAULT_CHECKPOINT, **kw))
    onnx_planner = LearnedPlanner(raster_export, runtime="onnx", **kw)
    return torch_planner, onnx_planner


def _same_path(a, b):
    """The same gears and pose counts; poses (integrated from the chunks) within 1e-3 m / rad."""
    assert [s.gear for s in a.segments] == [s.gear for s in b.segments]
    for sa, sb in zip(a.segments, b.segments):
        assert sa.poses.shape == sb.poses.shape
        assert np.abs(sa.poses - sb.poses).max() <= 1e-3


def _same_candidates(a, b, tol=TOL):
    """The same candidates in the same order: scores within ``tol``, paths as :func:`_same_path`."""
    assert len(a) == len(b)
    for ca, cb in zip(a, b):
        assert abs(ca.score - cb.score) <= tol
        _same_path(ca.path, cb.path)


def test_manifest_names_the_graphs_and_versions(raster_export):
    m = json.loads((raster_export / "manifest.json").read_text())
    assert m["opset"] >= 17 and m["torch"] == torch.__version__ and m["kind"] == "multipark"
    assert set(m["graphs"]) == {"encoder", "decoder_step"}
    assert [s["name"] for s in m["graphs"]["encoder"]["inputs"]] == ["bev", "target_pose"]
    assert [s["name"] for s in m["graphs"]["decoder_step"]["outputs"]][:5] == \
        ["logp", "score_logits", "valid_logits", "ds", "kappa"]
    assert m["graphs"]["decoder_step"]["inputs"][0]["shape"] == ["batch", "chains", 3]
    assert m["model"]["d_model"] == 64 and m["vehicle"]["wheelbase"] == 2.8
    for g in m["graphs"].values():
        assert (raster_export / g["file"]).is_file()


def test_decoder_step_matches_torch_for_any_batch_of_chains(raster_export):
    ref = load_model(DEFAULT_CHECKPOINT).model
    ref.encoder.bev_encoder.bf16 = False
    ort = load_ort_model(raster_export).model
    gen = torch.Generator().manual_seed(0)
    bev = (torch.rand(3, 3, 200, 160, generator=gen) > 0.85).float()
    target = torch.tensor([[6.0, -4.0, 1.6], [-3.0, 5.0, -1.5], [8.0, 1.0, 0.1]])
    with torch.no_grad():
        sa, sb = ref.encode(bev, target), ort.encode(bev, target)
        for k in ("memory", "memory_pos"):
            assert (sa[k] - sb[k]).abs().max() <= TOL, k
        for k in ("occ_logits", "psd_logits"):  # heatmap logits up to ~10: float32 rounding grows with them
            assert torch.allclose(sa[k], sb[k], rtol=1e-5, atol=TOL), k
        for s in (1, 5):
            starts = torch.randn(3, s, 3, generator=gen) * 3
            da, db = ref.decode(sa, starts), ort.decode(sb, starts)
            for k in ("ds", "kappa", "score_logits", "valid_logits"):
                assert da[k].shape == db[k].shape and (da[k] - db[k]).abs().max() <= TOL, k


def test_rollout_matches_torch_on_generated_scenes(raster_export, scenes):
    tp, op = _pair(raster_export, decoding="rollout", top_k=4)
    for s in scenes:
        f = tp.features(s)
        a = tp.model.generate(f["bev"], f["target_pose"], top_k=4)
        b = op.model.generate(f["bev"], f["target_pose"], top_k=4)
        assert torch.equal(a["gear"], b["gear"]) and torch.equal(a["branch_query"], b["branch_query"]), s.id
        for k in ("score", "ds", "kappa"):
            assert (a[k] - b[k]).abs().max() <= TOL, (s.id, k)
        assert (a["waypoints"] - b["waypoints"]).abs().max() <= 1e-3, s.id
    for s, pa, pb in zip(scenes, tp.plan_many(scenes), op.plan_many(scenes)):
        assert pa.ok == pb.ok, s.id
        if pa.ok:  # the same selected path, and the same other candidates in the same order
            _same_path(pa.path, pb.path)
            _same_candidates(pa.candidates, pb.candidates)


def test_beam_matches_torch_on_generated_scenes(raster_export, scenes):
    tp, op = _pair(raster_export, decoding="beam", top_k=4)
    assert op.decoding == "beam"
    pa_all, pb_all = tp.plan_many(scenes), op.plan_many(scenes)
    for s, pa, pb in zip(scenes, pa_all, pb_all):
        assert pa.ok == pb.ok, s.id
        if pa.ok:
            _same_path(pa.path, pb.path)
            _same_candidates(pa.candidates, pb.candidates)


def test_learned_planner_exports_on_first_use_into_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MULTIPARK_CACHE", str(tmp_path))
    folder = onnx_export_for(DEFAULT_CHECKPOINT)
    assert folder.parent == tmp_path / "onnx" and (folder / "manifest.json").is_file()
    stamp = (folder / "manifest.json").stat().st_mtime_ns
    planner = learned_planner(DEFAULT_CHECKPOINT, runtime="onnx", decoding="rollout")
    assert planner.runtime == "onnx" and (folder / "manifest.json").stat().st_mtime_ns == stamp  # reused
    assert planner.plan(simple_scene()).ok


def test_an_onnx_planner_pickles_for_worker_processes(raster_export):
    planner = LearnedPlanner(raster_export, runtime="onnx", decoding="rollout", top_k=1)
    copy_ = pickle.loads(pickle.dumps(planner))
    a, b = planner.plan(simple_scene()), copy_.plan(simple_scene())
    assert a.ok and np.array_equal(a.path.segments[-1].poses, b.path.segments[-1].poses)


def test_plan_verb_with_the_onnx_runtime_writes_the_same_plan_file(raster_export, tmp_path, capsys):
    scenes_file, out = tmp_path / "s.json", tmp_path / "p.json"
    write_scenes(scenes_file, [simple_scene()])
    assert main(["plan", str(scenes_file), "--out", str(out), "--checkpoint", str(raster_export), "--runtime",
                 "onnx", "--decoding", "rollout", "--no-progress"]) == 0
    data = json.loads(out.read_text())
    assert data["runtime"] == "onnx" and data["decoding"] == "rollout" and data["plans"][0]["ok"]


# ---------------------------------------------------------------- camera mode and ParkingE2E (tiny networks)
def _save(path, cfg):
    torch.manual_seed(0)
    model = build_model(cfg)
    torch.save({"model": model.state_dict(), "config": TrainConfig(model=cfg).to_dict()}, path)
    return path


@pytest.fixture(scope="module", params=["flat", "planes+skip", "lift", "pixels"])
def camera_ckpt(tmp_path_factory, request):
    """A camera checkpoint: the flat-floor IPM; two IPM planes, the heads' skips and their U-Net decoder; the
    depth lift; or the pixel IPM on two planes (their weights drawn at random, not at their neutral start, so that
    the graph's use of them shows)."""
    folder = tmp_path_factory.mktemp("onnx-camera")
    extra = {"flat": {}, "planes+skip": dict(camera_heights=(0.0, 0.7), camera_head_skip=True, camera_head_decoder=True),
             "lift": dict(camera_depth_bins=8, camera_lift_features=4),
             "pixels": dict(camera_heights=(0.0, 0.7), camera_pixel_ipm=True)}[request.param]
    cfg = tiny_config(input_mode="camera", camera_rig=str(write_tiny_rig(folder)), camera_channels=(8, 8, 16),
                      camera_features=8, n_segments=3, **extra)
    path = _save(folder / "camera.pt", cfg)
    if extra:
        state = torch.load(path)
        gen = torch.Generator().manual_seed(1)
        for k, v in state["model"].items():
            if any(p in k for p in (".planes.", "_skip.", ".head_decoder.", ".lift_out.", ".pixel_net.")):
                state["model"][k] = torch.randn(v.shape, generator=gen) * 0.3
        torch.save(state, path)
    return path


def test_gather_ipm_is_the_sparse_product(camera_ckpt):
    cam = load_model(camera_ckpt).model.encoder.camera
    gather = GatherIPM(cam.ipm)
    x = torch.randn(2, cam.ipm.cameras, 8, *cam.ipm.feature_shape)
    assert gather(x).shape == (2, 8 * cam.ipm.planes, *cam.ipm.bev_shape)
    assert torch.allclose(gather(x), cam.ipm(x), atol=1e-6)
    if cam.lift is not None:  # and the lift's scatter-add is its sparse sum
        with torch.no_grad():
            assert torch.allclose(ScatterLift(cam.lift)(x), cam.lift(x)["features"], atol=1e-5)
    if cam.pixel_ipm is not None:  # and the pixel IPM's gathers its sparse product
        px = torch.randn(2, cam.pixel_ipm.cameras, 3, *cam.pixel_ipm.feature_shape)
        assert torch.allclose(GatherIPM(cam.pixel_ipm)(px), cam.pixel_ipm(px), atol=1e-6)


def test_camera_mode_matches_torch(camera_ckpt, tmp_path):
    folder = tmp_path / "camera"
    manifest = export_onnx(camera_ckpt, folder)
    assert [s["name"] for s in manifest["graphs"]["encoder"]["inputs"]] == ["bev", "target_pose", "images"]
    assert manifest["rig"]["cameras"] and manifest["camera_names"]
    obs = CameraSensor(manifest["model"]["camera_rig"]).observe(simple_scene())
    for decoding in ("rollout", "beam"):
        tp = CameraPlanner(camera_ckpt, top_k=2, decoding=decoding)
        op = CameraPlanner(folder, top_k=2, decoding=decoding, runtime="onnx")
        assert op.camera_names == tp.camera_names
        x = tp.inputs(obs)
        sa = tp.model.encode(x["bev"], x["target_pose"], x["images"])
        sb = op.model.encode(x["bev"], x["target_pose"], x["images"])
        assert (sa["occ_logits"] - sb["occ_logits"]).abs().max() <= TOL
        if decoding == "rollout":
            a = tp.model.generate(x["bev"], x["target_pose"], top_k=2, images=x["images"])
            b = op.model.generate(x["bev"], x["target_pose"], top_k=2, images=x["images"])
            assert torch.equal(a["gear"], b["gear"])
            for k in ("score", "ds", "kappa"):
                assert (a[k] - b[k]).abs().max() <= TOL, k
        pa, pb = tp.plan_observation(obs), op.plan_observation(obs)
        assert pa.ok == pb.ok
        if pa.ok:
            _same_path(pa.path, pb.path)
            _same_candidates(pa.candidates, pb.candidates)


@pytest.mark.parametrize("kind, step", [("parkinge2e", "token_step"), ("transparking", "stream_step"),
                                        ("onlyreg", "decoder_step")])
def test_the_timed_baselines_match_torch(tmp_path, kind, step):
    extra = dict(n_lon=1, n_lat=1) if kind == "onlyreg" else dict(path_points=6, coord_bins=32)
    cfg = tiny_config(kind=kind, **extra)
    torch.manual_seed(0)
    model = build_model(cfg)
    for head in ("head", "head_x", "head_y"):  # sharper logits than an untrained head gives: real paths
        if hasattr(model, head):
            getattr(model, head).weight.data.mul_(30.0)
    ckpt = tmp_path / f"{kind}.pt"
    torch.save({"model": model.state_dict(), "config": TrainConfig(model=cfg).to_dict()}, ckpt)
    manifest = export_onnx(ckpt, tmp_path / kind)
    assert set(manifest["graphs"]) == {"encoder", step}
    ref, ort = load_model(ckpt).model, load_ort_model(tmp_path / kind).model
    gen = torch.Generator().manual_seed(2)
    bev = (torch.rand(2, 3, 32, 32, generator=gen) > 0.8).float()
    target = torch.tensor([[4.0, -2.0, 1.5], [3.0, 2.0, -1.4]])
    a, b = ref.generate(bev, target), ort.generate(bev, target)
    assert torch.equal(a["gear"], b["gear"]) and (a["log_score"] - b["log_score"]).abs().max() <= TOL
    for k in ("ds", "kappa", "score"):
        assert (a[k] - b[k]).abs().max() <= TOL, k
    assert int(a["num_segments"].sum()) > 0
    pa = LearnedPlanner(ckpt, top_k=1, decoding="rollout").plan(simple_scene())  # the planner, either runtime
    pb = LearnedPlanner(tmp_path / kind, top_k=1, decoding="rollout", runtime="onnx").plan(simple_scene())
    assert pa.ok == pb.ok and (not pa.ok or pa.path.segments[-1].poses.shape == pb.path.segments[-1].poses.shape)
    if kind == "parkinge2e":
        seq = torch.tensor([[ref.tokenizer.bos, 3, 7, 9]])
        with torch.no_grad():
            logits = ref.token_logits(ref.encode(bev[:1], target[:1]), seq)[:, -1]
        sb = ort.encode(bev[:1], target[:1])
        got = ort.graphs.run("token_step", {"tokens": seq.numpy(), "memory": sb["memory"].numpy(),
                                            "memory_pos": sb["memory_pos"].numpy()})["logits"]
        assert np.abs(logits.numpy() - got).max() <= TOL


# ---------------------------------------------------------------- the export verb's errors
def test_export_verb_writes_the_folder(tmp_path, capsys):
    out = tmp_path / "new" / "folder"
    assert main(["export", "--checkpoint", str(DEFAULT_CHECKPOINT), "--format", "onnx", "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == {"encoder.onnx", "decoder_step.onnx", "manifest.json"}
    assert "exported multipark" in capsys.readouterr().out


def test_export_verb_errors_are_one_line(tmp_path, capsys, monkeypatch):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    cases = [(["--checkpoint", str(tmp_path / "none.pt"), "--out", str(tmp_path / "o")], "no such checkpoint"),
             (["--out", str(blocker)], "not a directory"),
             (["--out", str(blocker / "below")], "not writable"),
             (["--out", str(tmp_path / "o"), "--opset", "13"], "at least 17")]
    for argv, words in cases:
        assert main(["export", *argv]) == 2
        err = capsys.readouterr().err
        assert words in err and err.count("\n") == 1, err
    monkeypatch.setitem(sys.modules, "onnx", None)  # as if not installed
    assert main(["export", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "pip install multipark[onnx]" in err and err.count("\n") == 1


def test_an_unknown_runtime_is_refused():
    with pytest.raises(ValueError, match="runtime"):
        LearnedPlanner(DEFAULT_CHECKPOINT, runtime="tensorrt")
