"""Built items on disk (ItemStore): exact, shared between readers and processes, keyed by what they depend on."""

from __future__ import annotations

import multiprocessing

import numpy as np
import pytest
import torch

from multipark.dataset.config import DatasetConfig
from multipark.dataset.engine import build_dataset
from multipark.dataset.item_store import ItemStore
from multipark.dataset.torch_dataset import ItemCache, ShardDataset

CFG = DatasetConfig(scenes=3, seed=5, shard_size=2, difficulty_mix={"normal": 1.0}, type_mix={"perpendicular": 1.0},
                    along_starts=1)
OPTS = dict(max_segments=8, pieces=16, max_points=256)


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds") / "d"
    build_dataset(root, CFG, workers=1, progress=False)
    return root


def _equal(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in b:
        assert a[k].dtype == b[k].dtype and torch.equal(a[k], b[k]), k


def test_stored_items_equal_rebuilt_ones_and_copies_are_independent(root, tmp_path):
    fresh = ShardDataset(root, **OPTS)
    stored = ShardDataset(root, **OPTS, cache=True, cache_dir=tmp_path)
    assert isinstance(stored._cache, ItemStore)
    for i in range(len(fresh)):
        _equal(stored[i], fresh[i])  # built and written
        _equal(stored[i], fresh[i])  # read back
    item = stored[0]
    item["bev"].zero_()
    item["gt_waypoints"].zero_()
    _equal(stored[0], fresh[0])


def test_a_second_reader_finds_the_items_the_first_one_built(root, tmp_path):
    first = ShardDataset(root, **OPTS, cache=True, cache_dir=tmp_path)
    first[1]
    second = ShardDataset(root, **OPTS, cache=True, cache_dir=tmp_path)
    assert second._cache.has(1) and not second._cache.has(0)
    second._build = None  # a read that built the item again would fail here
    _equal(second[1], ShardDataset(root, **OPTS)[1])


def _build_in_child(root, folder, index):
    ShardDataset(root, **OPTS, cache=True, cache_dir=folder)[index]


def test_items_built_in_another_process_are_read_here(root, tmp_path):
    here = ShardDataset(root, **OPTS, cache=True, cache_dir=tmp_path)
    ctx = multiprocessing.get_context("spawn")
    p = ctx.Process(target=_build_in_child, args=(root, tmp_path, 2))
    p.start()
    p.join(120)
    assert p.exitcode == 0
    assert here._cache.has(2)
    _equal(here[2], ShardDataset(root, **OPTS)[2])


def test_other_options_use_another_store(root, tmp_path):
    a = ShardDataset(root, **OPTS, cache=True, cache_dir=tmp_path)
    b = ShardDataset(root, **{**OPTS, "max_points": 128}, cache=True, cache_dir=tmp_path)
    c = ShardDataset(root, **OPTS, cache=True, cache_dir=tmp_path, limit=2)
    assert len({a._cache.folder, b._cache.folder, c._cache.folder}) == 3
    a[0]
    assert not b._cache.has(0) and not c._cache.has(0)


def test_an_unwritable_folder_falls_back_to_memory(root, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    ds = ShardDataset(root, **OPTS, cache=True, cache_dir=blocker / "items")
    assert isinstance(ds._cache, ItemCache)
    _equal(ds[0], ShardDataset(root, **OPTS)[0])


def test_a_raster_that_is_not_binary_is_kept_in_memory(tmp_path):
    store = ItemStore(tmp_path / "s", 2)
    item = {"bev": torch.full((3, 4, 4), 0.5), "occ_gt": torch.zeros(4, 4), "psd_gt": torch.zeros(4, 4),
            "gt_ds": torch.arange(3.0)}
    store.put(0, item)
    assert store.has(0) and not store.has(1)
    _equal(store.get(0), item)
    binary = {**item, "bev": torch.from_numpy((np.arange(48).reshape(3, 4, 4) % 3 == 0).astype(np.float32))}
    binary["occ_gt"], binary["psd_gt"] = binary["bev"][0].clone(), binary["bev"][1].clone()
    store.put(1, binary)
    _equal(store.get(1), binary)
