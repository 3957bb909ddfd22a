"""Stage 2 on the multi-move samples only (multipark/training/stage2_focus.py)."""

from __future__ import annotations

import pytest
import torch

from multipark.training import NoiseConfig, SyntheticParkingDataset, TrainConfig, train
from multipark.training.checkpoint import load_checkpoint
from multipark.training.stage1_share import shares_stage1
from multipark.training.stage2_focus import SegmentSubset, stage_dataset
from tests.test_model_batches import tiny_config


class _Recording(torch.utils.data.Dataset):
    """A dataset that notes which items were read, in order."""

    def __init__(self, inner):
        self.inner, self.read = inner, []

    def __len__(self):
        return len(self.inner)

    def __getitem__(self, i):
        self.read.append(i)
        return self.inner[i]

    def segment_counts(self):
        return self.inner.segment_counts()


def _config(**kw) -> TrainConfig:
    base = dict(model=tiny_config(dropout=0.1), noise=NoiseConfig(), batch_size=4, stage1_steps=3, stage2_steps=4,
                lr=3e-3, stage2_lr=1e-3, warmup_steps=1, weight_decay=0.0, log_every=1, val_every=0,
                ckpt_every=1000, progress=False, num_threads=1)
    base.update(kw)
    return TrainConfig(**base)


def test_the_subset_holds_exactly_the_long_samples():
    ds = SyntheticParkingDataset(30, tiny_config(), seed=3, n_points=64)
    counts = ds.segment_counts()
    assert set(counts) == {1, 2, 3}  # the synthetic manoeuvres: 1-3 segments
    sub = SegmentSubset(ds, 2)
    assert sub.indices == [i for i, n in enumerate(counts) if n >= 2] and len(sub) < len(ds)
    assert sub.segment_counts() == [counts[i] for i in sub.indices]
    assert torch.equal(sub[0]["bev"], ds[sub.indices[0]]["bev"])
    assert stage_dataset(ds, 2, 1) is ds and stage_dataset(ds, 0, 2) is ds
    with pytest.raises(ValueError, match="no training sample has that many segments"):
        SegmentSubset(ds, 4)
    with pytest.raises(ValueError, match="segment_counts"):
        SegmentSubset([1, 2, 3], 1)


def test_stage2_reads_only_the_long_samples_and_stage1_is_unchanged(tmp_path):
    inner = SyntheticParkingDataset(24, tiny_config(), seed=3, n_points=64)
    long = {i for i, n in enumerate(inner.segment_counts()) if n >= 3}
    plain, focused = _Recording(inner), _Recording(inner)
    train(_config(), plain, None, tmp_path / "plain")
    train(_config(stage2_min_segments=3), focused, None, tmp_path / "focused")
    n1 = 3 * 4  # stage-1 reads: 3 steps of batch 4
    assert focused.read[:n1] == plain.read[:n1]  # stage 1 takes the same batches
    assert len(focused.read) == len(plain.read) == n1 + 4 * 4
    assert set(focused.read[n1:]) <= long  # stage 2 reads the 3-segment samples only
    assert not set(plain.read[n1:]) <= long  # (without the option it reads others too)


@pytest.mark.parametrize("kw, stop", [
    ({"stage2_min_segments": 2}, 5),  # stopped inside stage 2
    ({"stage2_min_segments": 2, "length_grouping": 2}, 5),
    ({"stage2_min_segments": 3}, 3),  # stopped at the stage switch; the 3-segment subset wraps within stage 2
    ({"stage2_min_segments": 3, "stage1_steps": 0}, 2),  # stage 2 from step 0
])
def test_a_focused_run_resumed_ends_as_the_run_trained_whole(tmp_path, kw, stop):
    ds = SyntheticParkingDataset(24, tiny_config(), seed=3, n_points=64)
    if kw["stage2_min_segments"] == 3:
        assert sum(n >= 3 for n in ds.segment_counts()) < 4 * 4  # fewer samples than stage 2 reads: it wraps
    whole = train(_config(**kw), ds, None, tmp_path / "whole")
    half = train(_config(stop_at_step=stop, **kw), ds, None, tmp_path / "half")
    assert load_checkpoint(half)["step"] == stop
    resumed = train(_config(**kw), ds, None, tmp_path / "half", resume=True)
    a, b = load_checkpoint(whole), load_checkpoint(resumed)
    assert a["step"] == b["step"] == _config(**kw).total_steps
    for k, p in a["model"].items():
        assert torch.equal(p, b["model"][k]), k


def test_a_subset_too_small_is_refused_before_stage1_runs(tmp_path):
    ds = SyntheticParkingDataset(24, tiny_config(), seed=3, n_points=64)
    with pytest.raises(ValueError, match="no training sample has that many segments"):
        train(_config(stage2_min_segments=9), ds, None, tmp_path / "run")
    assert not (tmp_path / "run" / "last.pt").exists()  # nothing trained


def test_the_option_is_a_stage2_field_and_absent_from_old_configs():
    plain, focused = _config(), _config(stage2_min_segments=3)
    assert "stage2_min_segments" not in plain.to_dict()  # fingerprints of configs without it are unchanged
    assert focused.to_dict()["stage2_min_segments"] == 3
    assert TrainConfig.from_dict(focused.to_dict()).stage2_min_segments == 3
    assert shares_stage1(plain, focused)  # one stage 1 serves both
    with pytest.raises(ValueError, match="stage2_min_segments must be >= 0"):
        _config(stage2_min_segments=-1)
