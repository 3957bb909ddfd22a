"""Baselines on the MultiPark scene encoder: shapes, training, generate() for the planner, configs, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from multipark.cli.main import main
from multipark.cli.plan_cmd import METHODS as CLI_METHODS
from multipark.io.errors import InputError
from multipark.model import LossConfig, build_anchors, build_criterion, build_model, rollout_paths
from multipark.model.baselines.coord_tokens import CoordTokenizer
from multipark.model.baselines.waypoint_path import gt_path, points_to_chunks
from multipark.model.config import METHODS
from multipark.model.load import load_model
from multipark.planner.learned import LearnedPlanner
from multipark.training import NoiseConfig, SyntheticParkingDataset, TrainConfig, load_config, train
from multipark.training.collate import collate
from multipark.training.step import compute_losses, train_step
from tests.helpers import scene_dict
from tests.test_model_batches import tiny_config

torch.set_num_threads(1)

KINDS = {
    "parkinge2e": dict(kind="parkinge2e", path_points=10, coord_bins=32),
    "onlyreg": dict(kind="onlyreg", n_lon=1, n_lat=1),
    "parkingmlp": dict(kind="parkingmlp", path_points=10, n_paths=3),
    "goalstatus": dict(use_occ=False),
    "transfuser": dict(kind="transfuser", path_points=10),
    "transparking": dict(kind="transparking", path_points=10, coord_bins=32),
}
GENERATE_KEYS = ("gear", "ds", "kappa", "waypoints", "final_pose", "num_segments", "score", "segment_mask",
                 "log_score")


def _batch(cfg, n: int = 4) -> dict:
    ds = SyntheticParkingDataset(n, cfg, seed=1, n_points=64)
    return collate([ds[i] for i in range(n)])


def _check_generate(cfg, out: dict, b: int) -> None:
    for key in GENERATE_KEYS:
        assert key in out, key
    k, ns, n_p = out["gear"].shape[1], cfg.n_segments, cfg.n_pieces
    assert out["gear"].shape == (b, k, ns) and out["ds"].shape == (b, k, ns)
    assert out["kappa"].shape == (b, k, ns, n_p) and out["waypoints"].shape == (b, k, ns, n_p + 1, 3)
    assert out["final_pose"].shape == (b, k, 3) and out["score"].shape == (b, k)
    assert torch.allclose(out["score"].sum(-1), torch.ones(b), atol=1e-5)
    assert torch.all(out["score"][:, :-1] >= out["score"][:, 1:])  # best first
    for i in range(b):
        for c, cand in enumerate(rollout_paths(out, i)):
            segs = cand.path.segments
            assert len(segs) == int(out["num_segments"][i, c])
            assert all(s.gear * t.gear == -1 for s, t in zip(segs, segs[1:]))  # gears alternate
            assert all(np.allclose(s.poses[-1], t.poses[0]) for s, t in zip(segs, segs[1:]))  # segments join
            if segs:
                assert np.allclose(segs[0].poses[0], 0.0)
                assert np.allclose(segs[-1].poses[-1][:2], out["final_pose"][i, c, :2].numpy(), atol=0.1)


@pytest.mark.parametrize("name", sorted(KINDS))
def test_shapes_end_to_end_and_generate_for_the_planner(name):
    torch.manual_seed(0)
    cfg = tiny_config(**KINDS[name])
    model = build_model(cfg)
    criterion = build_criterion(LossConfig(rollout_top_k=1), cfg)
    batch = _batch(cfg)
    for stage in (1, 2):
        total, terms = compute_losses(model, criterion, build_anchors(cfg), batch, stage)
        assert total.dim() == 0 and torch.isfinite(total) and "loss_occ" in terms
        assert set(terms) <= set(criterion.weight_dict)
    model.eval()
    _check_generate(cfg, model.generate(batch["bev"], batch["target_pose"], top_k=1), 4)


@pytest.mark.parametrize("name", ["parkinge2e", "onlyreg", "parkingmlp", "transfuser", "transparking"])
def test_a_few_training_steps_lower_the_loss(name):
    torch.manual_seed(0)
    cfg = tiny_config(**KINDS[name])
    model, criterion, anchors = build_model(cfg), build_criterion(LossConfig(), cfg), build_anchors(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    batch = _batch(cfg)
    loss = [train_step(model, criterion, anchors, opt, batch, 1)["loss"] for _ in range(30)]
    assert sum(loss[-3:]) / 3 < 0.6 * sum(loss[:3]) / 3, loss


def test_goalstatus_ignores_the_occ_input():
    torch.manual_seed(0)
    cfg = tiny_config(**KINDS["goalstatus"])
    model = build_model(cfg).eval()
    batch = _batch(cfg, 2)
    bev = batch["bev"].clone()
    bev[:, 0] = torch.rand_like(bev[:, 0])
    a = model.generate(batch["bev"], batch["target_pose"])
    b = model.generate(bev, batch["target_pose"])
    assert torch.equal(a["waypoints"], b["waypoints"])


def test_waypoint_adapter_splits_by_motion_direction():
    fwd = np.stack([np.linspace(0.5, 4.0, 8), np.zeros(8)], axis=1)
    back = np.stack([4.0 - np.linspace(0.5, 2.0, 4), -0.1 * np.linspace(0.5, 2.0, 4) ** 2], axis=1)
    chunks = points_to_chunks(np.concatenate([fwd, back]), n_segments=8, n_pieces=8)
    assert [g for g, _, _ in chunks] == [1, -1]
    assert abs(chunks[0][1] * 8 - 4.0) < 1e-4 and np.allclose(chunks[0][2], 0.0, atol=0.01)  # a fit: nearly straight
    assert chunks[1][1] * 8 > 1.9
    assert chunks[1][2].shape == (8,)
    assert points_to_chunks(np.concatenate([-fwd, -fwd[-1:]]), 8, 8)[0][0] == -1  # reversing first
    assert points_to_chunks(np.zeros((3, 2)), 8, 8) == []  # no motion, no segment
    assert len(points_to_chunks(np.array([[1.0, 0], [0, 0], [1, 0], [0, 0]]), 2, 4)) == 2  # at most N_s


def test_interactive_attention_sees_both_streams_up_to_its_step():
    from multipark.model.baselines.trans_parking import interactive_mask

    m = interactive_mask(3, torch.device("cpu")) == 0
    assert m[1, 4] and m[4, 1] and m[4, 0] and not m[0, 4] and not m[3, 1] and m[5, 2]


def test_gt_path_keeps_cusps_and_ends_and_tokens_round_trip():
    cfg = tiny_config()
    batch = _batch(cfg)
    path = gt_path(batch, 10)
    assert path.shape == (4, 11, 3) and torch.allclose(path[:, 0], torch.zeros(4, 3))
    for i in range(4):
        real = batch["gt_gear"][i] != 0
        ends = batch["gt_waypoints"][i, real, -1]
        for end in ends:  # every segment end (cusp) is a path point
            assert torch.linalg.norm(path[i, :, :2] - end[:2], dim=-1).min() < 1e-5
        assert torch.allclose(path[i, -1, :2], ends[-1, :2], atol=1e-5)
    tok = CoordTokenizer(tiny_config(coord_bins=32))
    seq = tok.encode(path[:, 1:, :2])
    assert seq.shape == (4, 22) and (seq[:, 0] == tok.bos).all() and (seq[:, -1] == tok.eos).all()
    back = tok.decode(seq)
    assert all(torch.allclose(p, path[i, 1:, :2], atol=0.26) for i, p in enumerate(back))  # half a 0.5 m bin


def test_trained_checkpoint_plans_with_its_kind(tmp_path, capsys):
    cfg = TrainConfig(model=tiny_config(**KINDS["parkinge2e"]), loss=LossConfig(rollout_top_k=1),
                      noise=NoiseConfig(enabled=False), batch_size=2, stage1_steps=3, stage2_steps=1,
                      warmup_steps=1, log_every=1, val_every=0, ckpt_every=100, progress=False, num_threads=1,
                      val_max_samples=2, val_batch_size=2)
    ds = SyntheticParkingDataset(4, cfg.model, seed=1, n_points=64)
    final = train(cfg, ds, ds, tmp_path / "run")
    loaded = load_model(final)
    assert type(loaded.model).__name__ == "ParkingE2E" and loaded.config.kind == "parkinge2e"
    planner = LearnedPlanner(final)
    assert planner.name == "parkinge2e"
    (tmp_path / "s.json").write_text(json.dumps({"version": 1,
                                                 "scenes": [scene_dict()]}))
    out = tmp_path / "p.json"
    assert main(["plan", str(tmp_path / "s.json"), "--out", str(out), "--checkpoint", str(final),
                 "--method", "parkinge2e", "--no-progress"]) == 0
    assert json.loads(out.read_text())["planner"] == "parkinge2e"
    with pytest.raises(InputError, match="holds a parkinge2e model"):
        import argparse

        from multipark.cli import plan_cmd
        plan_cmd.run(argparse.Namespace(scenes=str(tmp_path / "s.json"), out=str(out), checkpoint=str(final),
                                        method="multipark", top_k=1, selection="safety", threads=1,
                                        no_progress=True, decoding="auto", beam_width=16, beam_branch=4,
                                        beam_segments=12, clear_first=False, perception_errors=None,
                                        perception_seed=0, camera_seed=0))
    assert json.loads(out.read_text())["decoding"] == "rollout"  # auto: a baseline decodes its own way
    capsys.readouterr()
    code = main(["plan", str(tmp_path / "s.json"), "--out", str(out), "--checkpoint", str(final), "--decoding", "beam"])
    err = capsys.readouterr().err
    assert code == 2 and "segment-query" in err and "--decoding rollout" in err


def test_configs_share_the_multipark_budget():
    assert CLI_METHODS == METHODS
    base = load_config("multipark_cpu")
    for name in METHODS[1:]:
        cfg = load_config(f"{name}_cpu")
        assert cfg.model.method == name
        a, b = cfg.to_dict(), base.to_dict()
        for key in ("data", "stage1_steps", "stage2_steps", "batch_size", "lr", "stage2_lr", "weight_decay",
                    "betas", "warmup_steps", "min_lr_ratio", "grad_clip", "seed", "noise"):
            assert a[key] == b[key], (name, key)


def test_configs_without_the_kind_fields_still_load_as_multipark():
    d = TrainConfig(model=tiny_config()).to_dict()
    for key in ("kind", "path_points", "coord_bins", "n_paths"):
        del d["model"][key]
    cfg = TrainConfig.from_dict(d)
    assert cfg.model.kind == "multipark" and type(build_model(cfg.model)).__name__ == "MultiPark"
    with pytest.raises(ValueError, match="kind"):
        tiny_config(kind="foo")


@pytest.mark.parametrize("name", ["parkinge2e", "onlyreg", "parkingmlp", "transfuser", "transparking"])
def test_every_parameter_is_trained(name):
    """(DistributedDataParallel needs every parameter in the graph.)"""
    cfg = tiny_config(**KINDS[name])
    model = build_model(cfg)
    total, _ = compute_losses(model, build_criterion(LossConfig(rollout_top_k=1), cfg), build_anchors(cfg),
                              _batch(cfg, 2), stage=1)
    total.backward()
    assert [n for n, p in model.named_parameters() if p.grad is None] == []
