"""End to end on a tiny config: dataset → train both stages → export → plan → evaluate."""

import json

import pytest
import yaml

from multipark.cli.main import main

TINY_DATASET = {"dataset": {"scenes": 4, "seed": 5, "shard_size": 2, "difficulty_mix": {"normal": 1.0},
                            "type_mix": {"perpendicular": 1.0}, "expert_time_limit": 3.0}}


def test_train_then_plan_then_evaluate(tmp_path, capsys):
    (tmp_path / "ds.yaml").write_text(yaml.safe_dump(TINY_DATASET))
    cfg = {
        "data": {"train_dir": str(tmp_path / "train"), "train_dataset": str(tmp_path / "ds.yaml"),
                 "val_dir": str(tmp_path / "val"), "val_scenes": 2, "workers": 1, "max_points": 64},
        "model": {"encoder_channels": [4, 8, 8], "d_model": 16, "n_heads": 2, "n_dec_layers": 1, "ffn_dim": 32},
        "batch_size": 2, "stage1_steps": 3, "stage2_steps": 2, "warmup_steps": 1, "val_every": 0,
        "val_max_samples": 2, "ckpt_every": 2, "log_every": 1, "progress": False, "num_threads": 1,
        "loss": {"rollout_top_k": 1},
    }
    (tmp_path / "train.yaml").write_text(yaml.safe_dump(cfg))
    weights = tmp_path / "w.pt"
    code = main(["train", "--config", str(tmp_path / "train.yaml"), "--out", str(tmp_path / "run"),
                 "--export", str(weights)])
    assert code == 0
    assert (tmp_path / "run" / "final.pt").exists() and weights.exists()
    assert (tmp_path / "run" / "stage1.pt").exists()  # the teacher-forcing-only model is kept
    assert weights.stat().st_size < (tmp_path / "run" / "final.pt").stat().st_size  # no optimizer state

    scenes = tmp_path / "scenes.json"
    assert main(["scenes", "--difficulty", "normal", "--count", "2", "--seed", "9", "--out", str(scenes)]) == 0
    plans = tmp_path / "plans.json"
    assert main(["plan", str(scenes), "--checkpoint", str(weights), "--out", str(plans), "--no-progress"]) == 0
    pf = json.loads(plans.read_text())
    assert pf["planner"] == "multipark" and len(pf["plans"]) == 2
    starts = {s["id"]: s["start"] for s in json.loads(scenes.read_text())["scenes"]}
    planned = [p for p in pf["plans"] if p["ok"]]
    assert planned, [p.get("error") for p in pf["plans"]]
    for p in planned:
        assert p["path"]["segments"][0]["poses"][0] == starts[p["scene_id"]]  # world frame, from the start
    assert main(["evaluate", str(scenes), str(plans), "--no-progress"]) == 0
    assert pf["decoding"] == "beam"  # the default for a MultiPark checkpoint
    rolled = tmp_path / "rolled.json"
    assert main(["plan", str(scenes), "--checkpoint", str(weights), "--out", str(rolled), "--no-progress",
                 "--decoding", "rollout", "--top-k", "1"]) == 0
    pr = json.loads(rolled.read_text())
    assert pr["decoding"] == "rollout" and all(len(p["candidates"]) <= 1 for p in pr["plans"] if p["ok"])
    capsys.readouterr()
    code = main(["plan", str(scenes), "--checkpoint", str(weights), "--out", str(rolled), "--beam-branch", "20"])
    err = capsys.readouterr().err  # more queries than the model has per gear
    assert code == 2 and "--decoding" in err and len(err.strip().splitlines()) == 1
    with pytest.raises(SystemExit) as e:  # past any model's queries: refused by the argument parser
        main(["plan", str(scenes), "--out", str(rolled), "--beam-branch", "99"])
    assert e.value.code == 2 and "at most 64" in capsys.readouterr().err


def test_plan_refuses_missing_checkpoint(tmp_path, capsys):
    scenes = tmp_path / "scenes.json"
    assert main(["scenes", "--difficulty", "normal", "--count", "1", "--out", str(scenes)]) == 0
    code = main(["plan", str(scenes), "--checkpoint", str(tmp_path / "nope.pt"), "--out", str(tmp_path / "p.json")])
    err = capsys.readouterr().err
    assert code == 2 and "nope.pt" in err and len(err.strip().splitlines()) == 1


def test_train_starts_data_parallel_processes(tmp_path, capsys):
    (tmp_path / "ds.yaml").write_text(yaml.safe_dump(TINY_DATASET))
    cfg = {
        "data": {"train_dir": str(tmp_path / "train"), "train_dataset": str(tmp_path / "ds.yaml"),
                 "val_scenes": 0, "workers": 1, "max_points": 64},
        "model": {"encoder_channels": [4, 8, 8], "d_model": 16, "n_heads": 2, "n_dec_layers": 1, "ffn_dim": 32},
        "batch_size": 1, "processes": 2, "stage1_steps": 2, "stage2_steps": 1, "warmup_steps": 1, "val_every": 0,
        "ckpt_every": 2, "log_every": 1, "progress": False, "num_threads": 1, "loss": {"rollout_top_k": 1},
    }
    (tmp_path / "train.yaml").write_text(yaml.safe_dump(cfg))
    weights = tmp_path / "run" / "w.pt"  # inside the run folder, which the run creates
    code = main(["train", "--config", str(tmp_path / "train.yaml"), "--out", str(tmp_path / "run"),
                 "--export", str(weights)])
    assert code == 0 and weights.exists()
    assert "starting 2 data-parallel training processes" in capsys.readouterr().out
    import torch

    ckpt = torch.load(tmp_path / "run" / "final.pt", weights_only=True)
    assert len(ckpt["rng"]) == 2  # one RNG state per process: it ran as two
    # the finished run cannot be restarted without --resume
    code = main(["train", "--config", str(tmp_path / "train.yaml"), "--out", str(tmp_path / "run")])
    assert code == 2
