"""Length-grouped batches (multipark/training/batching.py) and their use by the training loop."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from multipark.training.batching import length_grouped_batches


def _lengths(n: int, seed: int = 0) -> list[int]:
    return np.random.default_rng(seed).integers(1, 13, n).tolist()


def test_batches_cover_the_epoch_once_across_ranks():
    lengths = _lengths(1003)
    per_rank = [length_grouped_batches(lengths, 8, 2, r, seed=3, epoch=1, window=10) for r in (0, 1)]
    assert len(per_rank[0]) == len(per_rank[1]) == 1003 // 16
    seen = [i for batches in per_rank for b in batches for i in b]
    assert all(len(b) == 8 for batches in per_rank for b in batches)
    assert len(seen) == len(set(seen)) == 1003 // 16 * 16


def test_grouping_cuts_padding_and_stays_random():
    lengths = _lengths(4000)
    grouped = length_grouped_batches(lengths, 8, 1, 0, seed=0, epoch=0, window=50)
    random = length_grouped_batches(lengths, 8, 1, 0, seed=0, epoch=0, window=1)  # windows of one batch
    pad = lambda batches: np.mean([max(lengths[i] for i in b) for b in batches])  # noqa: E731
    assert pad(grouped) < 0.7 * pad(random)
    # deterministic per (seed, epoch), different between epochs
    assert grouped == length_grouped_batches(lengths, 8, 1, 0, seed=0, epoch=0, window=50)
    assert grouped != length_grouped_batches(lengths, 8, 1, 0, seed=0, epoch=1, window=50)
    # the two ranks of a global batch see about the same lengths
    r0 = length_grouped_batches(lengths, 8, 2, 0, seed=0, epoch=0, window=50)
    r1 = length_grouped_batches(lengths, 8, 2, 1, seed=0, epoch=0, window=50)
    gap = np.mean([abs(max(lengths[i] for i in a) - max(lengths[i] for i in b)) for a, b in zip(r0, r1)])
    assert gap < 1.0


def test_window_must_be_positive():
    with pytest.raises(ValueError, match="window"):
        length_grouped_batches([1, 2, 3], 1, 1, 0, 0, 0, 0)


def test_epoch_loader_groups_by_length_when_configured():
    from multipark.training import SyntheticParkingDataset, TrainConfig
    from multipark.training.distributed import DistInfo
    from multipark.training.train_loop import epoch_loader
    from tests.test_model_batches import tiny_config

    class Counted(SyntheticParkingDataset):
        def segment_counts(self) -> list[int]:
            return [int((self[i]["gt_gear"] != 0).sum()) for i in range(len(self))]

    cfg = TrainConfig(model=tiny_config(), batch_size=2, length_grouping=4, stage1_steps=1, stage2_steps=0)
    ds = Counted(12, cfg.model, seed=1, n_points=16)
    info = DistInfo(rank=0, world_size=1, local_rank=0, device=torch.device("cpu"), owns_group=False)
    loader = epoch_loader(ds, cfg, epoch=2, skip=1, info=info)
    expected = length_grouped_batches(ds.segment_counts(), 2, 1, 0, cfg.seed, 2, 4)[1:]
    assert list(loader.batch_sampler) == expected
    batch = next(iter(loader))
    assert batch["gt_gear"].shape[0] == 2
