"""The dataset engine: shards, resume, refusal of a foreign directory, the torch Dataset."""

import json

import numpy as np
import pytest
import torch

from multipark.dataset.config import DatasetConfig
from multipark.dataset.engine import build_dataset, dataset_scene
from multipark.dataset.shards import read_shard, shard_path
from multipark.dataset.stats import dataset_stats
from multipark.dataset.torch_dataset import ShardDataset
from multipark.io.errors import InputError

CFG = DatasetConfig(scenes=4, seed=3, shard_size=2, difficulty_mix={"normal": 1.0}, type_mix={"perpendicular": 1.0},
                    expert_time_limit=3.0, along_starts=1)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds") / "d"
    summary = build_dataset(root, CFG, workers=1, progress=False)
    return root, summary


def test_build_writes_shards_and_stats(built):
    root, summary = built
    assert summary["shards_written"] == 2
    s = dataset_stats(root)
    assert s["scenes"] == 4 and s["solved"] + s["dropped"] == 4
    assert s["solved"] >= 3  # normal perpendicular scenes are easy for the expert
    assert s["samples"] >= s["solved"] and s["kinds"]["full"] == s["solved"]
    shard = read_shard(root, 0)
    assert [sc["id"] for sc in shard["scenes"]] == [dataset_scene(CFG, i).id for i in range(2)]


def test_resume_regenerates_only_missing_shards(built):
    root, _ = built
    before = shard_path(root, 1).read_bytes()
    kept = shard_path(root, 0).stat().st_mtime_ns
    shard_path(root, 1).unlink()
    summary = build_dataset(root, CFG, workers=1, progress=False)
    assert summary == {**summary, "shards_written": 1, "shards_present": 1}
    assert shard_path(root, 0).stat().st_mtime_ns == kept
    a, b = json.loads(__import__("gzip").decompress(before)), read_shard(root, 1)
    assert a["scenes"] == b["scenes"]  # the same scenes; the expert's time budgets may vary its solutions
    assert b["stats"]["solved"] >= 1 and b["samples"]


def test_foreign_directory_refused(built, tmp_path):
    root, _ = built
    other = DatasetConfig(**{**CFG.to_dict(), "seed": 4})
    with pytest.raises(InputError, match="another config"):
        build_dataset(root, other, progress=False)
    (tmp_path / "junk.txt").write_text("x")
    with pytest.raises(InputError, match="not empty"):
        build_dataset(tmp_path, CFG, progress=False)
    with pytest.raises(InputError, match="reserved"):
        build_dataset(tmp_path / "new", DatasetConfig(**{**CFG.to_dict(), "seed": 1001}), progress=False)


def test_torch_dataset_items_follow_the_batch_contract(built):
    root, _ = built
    ds = ShardDataset(root, max_segments=8, pieces=16, max_points=256)
    assert len(ds) >= 3
    item = ds[0]
    assert item["bev"].shape == (3, 200, 160) and item["bev"].dtype == torch.float32
    assert item["target_pose"].shape == (3,)
    assert item["gt_gear"].shape == (8,) and item["gt_gear"].dtype == torch.int64
    assert item["gt_kappa"].shape == (8, 16) and item["gt_waypoints"].shape == (8, 17, 3)
    assert item["obstacle_points"].shape == (256, 2) and item["obstacle_mask"].dtype == torch.bool
    g = item["gt_gear"].numpy()
    n = int((g != 0).sum())
    assert n >= 1 and np.all(g[n:] == 0) and np.all(g[:n - 1] * g[1:n] == -1)  # alternating, then padding
    assert torch.allclose(item["gt_start"][0], torch.zeros(3), atol=1e-5)  # the ego frame starts at the start
    w = item["gt_waypoints"]
    for j in range(1, n):  # segments join
        assert torch.allclose(w[j, 0, :2], w[j - 1, -1, :2], atol=1e-4)
    # the last waypoint of the last segment is the target pose (the expert parks exactly)
    assert torch.allclose(w[n - 1, -1, :2], item["target_pose"][:2], atol=0.05)
