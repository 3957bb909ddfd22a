"""The dataset engine: shards, resume, reproducibility, invalid shards, config bounds, the torch Dataset."""

import gzip
import json

import numpy as np
import pytest
import torch

from multipark.dataset.config import LIMITS, DatasetConfig
from multipark.dataset.engine import build_dataset, dataset_scene
from multipark.dataset.shards import read_dataset_shard, read_shard, shard_bytes, shard_path, timing_path
from multipark.dataset.stats import dataset_stats, summarize
from multipark.dataset.torch_dataset import ShardDataset
from multipark.io.errors import InputError

CFG = DatasetConfig(scenes=4, seed=3, shard_size=2, difficulty_mix={"normal": 1.0}, type_mix={"perpendicular": 1.0},
                    along_starts=1)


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


def test_shards_hold_no_timings(built):
    root, _ = built
    for k in range(2):
        shard = read_shard(root, k)
        assert "expert_seconds" not in shard["stats"] and shard["stats"]["time_capped"] == []
        timing = json.loads(timing_path(root, k).read_text())
        assert timing["shard"] == k and len(timing["scene_seconds"]) == 2 and timing["expert_seconds"] > 0
    assert dataset_stats(root)["expert_seconds"] > 0 and dataset_stats(root)["time_capped"] == 0


def test_resume_regenerates_only_missing_shards(built):
    root, _ = built
    before = shard_path(root, 1).read_bytes()
    kept = shard_path(root, 0).stat().st_mtime_ns
    shard_path(root, 1).unlink()
    summary = build_dataset(root, CFG, workers=1, progress=False)
    assert summary == {**summary, "shards_written": 1, "shards_present": 1, "shards_replaced": 0}
    assert shard_path(root, 0).stat().st_mtime_ns == kept
    assert shard_path(root, 1).read_bytes() == before  # the same config, the same shard, byte for byte


def test_the_same_config_gives_byte_identical_shards(tmp_path):
    cfg = DatasetConfig(scenes=3, seed=11, shard_size=2, difficulty_mix={"complex": 1.0},
                        type_mix={"parallel": 1.0, "angled": 1.0}, along_starts=2)
    build_dataset(tmp_path / "a", cfg, workers=1, progress=False)
    build_dataset(tmp_path / "b", cfg, workers=2, progress=False)  # other processes, results out of order
    for k in range(cfg.num_shards):
        a, b = shard_path(tmp_path / "a", k).read_bytes(), shard_path(tmp_path / "b", k).read_bytes()
        assert a == b, f"shard {k} differs"
    assert (tmp_path / "a" / "dataset.json").read_bytes() == (tmp_path / "b" / "dataset.json").read_bytes()
    assert dataset_stats(tmp_path / "a")["solved"] >= 1


def test_scenes_where_the_time_cap_fired_are_counted(tmp_path):
    cfg = DatasetConfig(scenes=2, seed=3, shard_size=2, difficulty_mix={"normal": 1.0},
                        type_mix={"perpendicular": 1.0}, expert_time_limit=1e-6)
    build_dataset(tmp_path / "d", cfg, workers=1, progress=False)
    s = dataset_stats(tmp_path / "d")
    assert s["time_capped"] == 2 and s["dropped"] == 2
    assert list(s["drop_reasons"]) == ["time limit of 1e-06 s reached"]
    assert "time cap fired for 2 scenes" in summarize(tmp_path / "d")


def _write_raw(path, obj) -> None:
    path.write_bytes(gzip.compress(json.dumps(obj).encode()))


def test_invalid_shards_are_reported_and_regenerated(built, tmp_path, capsys):
    root, _ = built
    good = [shard_path(root, k).read_bytes() for k in range(2)]
    shard0 = read_shard(root, 0)
    cases = [
        (lambda p: _write_raw(p, {"version": 1}), "field 'shard'"),  # a valid gzip of almost nothing
        (lambda p: p.write_bytes(shard_bytes(shard0)), "holds shard 0, expected 1"),  # another index
        (lambda p: p.write_bytes(shard_bytes({**read_shard(root, 1), "digest": "0123456789abcdef"})),
         "another dataset's config"),
        (lambda p: p.write_bytes(shard_bytes({k: v for k, v in read_shard(root, 1).items() if k != "stats"})),
         "field 'stats'"),
        (lambda p: p.write_bytes(shard_bytes({**read_shard(root, 1), "scenes": read_shard(root, 1)["scenes"][:1]})),
         "holds 1 scenes, expected 2"),
        (lambda p: p.write_bytes(b"not a gzip file"), "damaged shard"),
    ]
    for damage, reason in cases:
        damage(shard_path(root, 1))
        with pytest.raises(InputError, match=reason):
            read_dataset_shard(root, 1)
        stats = dataset_stats(root)  # no traceback: the shard is left out and named
        assert stats["shards"] == 1 and len(stats["bad_shards"]) == 1 and reason.split("'")[0] in stats["bad_shards"][0]
        assert "invalid shard" in summarize(root) and "shard-00001.json.gz" in summarize(root)
        with pytest.raises(InputError, match=reason):
            ShardDataset(root)
        lines = []
        summary = build_dataset(root, CFG, workers=1, progress=False, report=lines.append)
        assert summary["shards_written"] == 1 and summary["shards_replaced"] == 1
        assert len(lines) == 1 and "\n" not in lines[0] and "shard-00001.json.gz" in lines[0] and "regenerating" in lines[0]
        assert [shard_path(root, k).read_bytes() for k in range(2)] == good  # regenerated, the same bytes
    _write_raw(shard_path(root, 1), {"version": 1})
    build_dataset(root, CFG, workers=1, progress=False)  # the default report: one line on stderr
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "shard-00001.json.gz" in err[0]
    assert shard_path(root, 1).read_bytes() == good[1]


@pytest.mark.parametrize("field, value", [("pieces", 10 ** 9), ("scenes", 10 ** 21), ("shard_size", 10 ** 6),
                                          ("expert_max_expansions", 10 ** 12), ("along_starts", 10 ** 6),
                                          ("max_segments", 1000), ("expert_time_limit", 1e9), ("seed", 2 ** 40)])
def test_config_bounds(tmp_path, field, value):
    path = tmp_path / "d.yaml"
    path.write_text(f"dataset:\n  {field}: {value}\n")
    with pytest.raises(InputError) as e:
        DatasetConfig.from_yaml(str(path))
    line = str(e.value)
    assert "\n" not in line and str(path) in line and f"field '{field}'" in line and "at most" in line
    limit = LIMITS[field][0]
    assert DatasetConfig(**{field: limit}).to_dict()[field] == limit  # the bound itself is allowed


def test_config_refuses_non_integers():
    for field in ("scenes", "pieces", "expert_max_expansions"):
        with pytest.raises(InputError, match=field):
            DatasetConfig(**{field: 2.5})


def test_foreign_directory_refused(built, tmp_path):
    root, _ = built
    other = DatasetConfig(**{**CFG.to_dict(), "seed": 4})
    with pytest.raises(InputError, match="another config"):
        build_dataset(root, other, progress=False)
    with pytest.raises(InputError, match="differs in expert_max_expansions"):
        build_dataset(root, DatasetConfig(**{**CFG.to_dict(), "expert_max_expansions": 5000}), progress=False)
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


def test_cached_items_equal_rebuilt_ones_and_are_not_shared(built):
    root, _ = built
    fresh = ShardDataset(root, max_segments=8, pieces=16, max_points=256)
    cached = ShardDataset(root, max_segments=8, pieces=16, max_points=256, cache=True)
    for i in range(len(fresh)):
        first, again, ref = cached[i], cached[i], fresh[i]  # built, then from the cache
        for item in (first, again):
            assert item.keys() == ref.keys()
            for k in ref:
                assert item[k].dtype == ref[k].dtype and torch.equal(item[k], ref[k]), k
    item = cached[0]
    item["bev"].zero_()
    item["gt_waypoints"].zero_()  # a caller (noise, collate) changing its copy leaves the cache intact
    assert torch.equal(cached[0]["bev"], fresh[0]["bev"])
    assert torch.equal(cached[0]["gt_waypoints"], fresh[0]["gt_waypoints"])


def test_far_starts_reach_farther_and_leave_other_recipes_unchanged():
    base = dict(scenes=120, seed=7, difficulty_mix={"complex": 1.0}, type_mix={"perpendicular": 1.0})
    near, far = DatasetConfig(**base), DatasetConfig(**base, far_start_share=1.0, far_start_along=14.0)
    assert DatasetConfig(**base, far_start_share=0.0, far_start_along=20.0).digest() == near.digest()
    assert far.digest() != near.digest()

    def distances(cfg):
        scenes = [dataset_scene(cfg, i) for i in range(0, 120, 3)]
        return np.array([np.linalg.norm(s.start[:2] - s.target.pose[:2]) for s in scenes])

    d_near, d_far = distances(near), distances(far)
    assert np.percentile(d_far, 75) > np.percentile(d_near, 75) + 1.0
    assert d_far.max() > d_near.max()
    for field, value in (("far_start_share", 1.5), ("far_start_share", -0.1), ("far_start_along", 0.0),
                         ("far_start_along", 1e6)):
        with pytest.raises(InputError, match=field):
            DatasetConfig(**{field: value})
