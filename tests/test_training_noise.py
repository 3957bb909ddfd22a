"""Perception noise on input rasters, and collation."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import ndimage

from multipark.training import NoiseConfig, PerceptionNoise, collate
from multipark.training.perception_noise import connected_blobs, shift
from tests.test_model_batches import synthetic_batch, tiny_config


def _blob_batch():
    occ = torch.zeros(2, 20, 20)
    occ[:, 2:5, 2:6] = 1.0  # blob 1
    occ[:, 10:12, 3:15] = 1.0  # blob 2
    occ[:, 15:18, 15:18] = 1.0  # blob 3
    psd = torch.zeros(2, 20, 20)
    psd[:, 8, 8] = 1.0
    tgt = torch.zeros(2, 20, 20)
    tgt[:, 9, 9] = 1.0
    bev = torch.stack([occ, psd, tgt], dim=1)
    return {"bev": bev, "occ_gt": occ.clone(), "psd_gt": psd.clone()}


def test_disabled_noise_is_the_identity():
    b = _blob_batch()
    assert PerceptionNoise(NoiseConfig(enabled=False))(b) is b


def test_dropping_erases_whole_blobs_and_leaves_targets_clean():
    b = _blob_batch()
    noise = PerceptionNoise(NoiseConfig(drop_prob=1.0, drop_blob_prob=0.5, shift_prob=0.0, slot_jitter_prob=0.0))
    labels = connected_blobs(b["bev"][:, 0] > 0.5)
    assert labels.max() == 3
    changed = False
    for seed in range(10):
        out = noise(b, torch.Generator().manual_seed(seed))
        occ = out["bev"][:, 0]
        for k in range(2):
            for lab in (1, 2, 3):
                vals = occ[k][labels[k] == lab]
                assert torch.all(vals == vals[0])  # a blob is kept or erased as a whole
        changed |= not torch.equal(occ, b["bev"][:, 0])
        assert torch.equal(out["occ_gt"], b["occ_gt"]) and torch.equal(out["bev"][:, 1:], b["bev"][:, 1:])
    assert changed


def test_shift_and_slot_jitter_translate_whole_channels():
    b = _blob_batch()
    noise = PerceptionNoise(NoiseConfig(drop_prob=0.0, shift_prob=1.0, shift_max_px=2, slot_jitter_prob=1.0,
                                        slot_jitter_max_px=1))
    out = noise(b, torch.Generator().manual_seed(1))
    for k in range(2):
        occ0 = b["bev"][k, 0].numpy()
        occ = out["bev"][k, 0].numpy()
        assert occ.sum() == occ0.sum()  # nothing falls off the raster for these blobs
        c0, c1 = ndimage.center_of_mass(occ0), ndimage.center_of_mass(occ)
        assert max(abs(c1[0] - c0[0]), abs(c1[1] - c0[1])) <= 2
        (pi, pj), (ti, tj) = np.argwhere(out["bev"][k, 1].numpy())[0], np.argwhere(out["bev"][k, 2].numpy())[0]
        assert (ti - pi, tj - pj) == (1, 1)  # psd and target move together
        assert abs(pi - 8) <= 1 and abs(pj - 8) <= 1


def test_unmarked_lot_erases_all_slot_markings_but_the_targets():
    b = _blob_batch()
    b["bev"][:, 1] = 0.0
    b["bev"][:, 1, 9, 11] = 1.0  # the target slot's outline, 2 pixels from the filled target
    b["bev"][:, 1, 3, 17] = 1.0  # another slot's marking, far from the target
    quiet = dict(drop_prob=0.0, shift_prob=0.0, slot_jitter_prob=0.0)
    out = PerceptionNoise(NoiseConfig(psd_drop_prob=1.0, **quiet))(b, torch.Generator().manual_seed(0))
    psd = out["bev"][:, 1]
    assert torch.all(psd[:, 9, 11] == 1.0) and psd.sum() == 2  # each sample keeps only the target's outline ...
    assert torch.equal(out["bev"][:, 0], b["bev"][:, 0]) and torch.equal(out["bev"][:, 2], b["bev"][:, 2])
    assert torch.equal(out["psd_gt"], b["psd_gt"])  # ... and the supervision keeps every marking
    seen = set()
    for seed in range(20):
        out = PerceptionNoise(NoiseConfig(psd_drop_prob=0.5, **quiet))(b, torch.Generator().manual_seed(seed))
        seen |= {float(out["bev"][k, 1].sum()) for k in range(2)}
    assert seen == {1.0, 2.0}  # per sample, sometimes erased and sometimes kept
    with pytest.raises(ValueError, match="psd_drop_prob"):
        NoiseConfig(psd_drop_prob=1.5)


def test_shift_zero_fills():
    x = torch.ones(1, 1, 4, 4)
    y = shift(x, torch.tensor([1]), torch.tensor([-2]))
    assert y[0, 0, 0].sum() == 0 and y[0, 0, :, 2:].sum() == 0 and y.sum() == 6


def test_collate_stacks_and_checks_keys():
    b = synthetic_batch(tiny_config(), 2)
    assert b["bev"].shape[0] == 2
    sample = {k: v[0] for k, v in b.items()}
    del sample["gt_ds"]
    with pytest.raises(KeyError, match="gt_ds"):
        collate([sample])


def test_unmarked_lots_erase_as_the_full_5x5_filter_over_the_batch_did():
    """The separable filter on the chosen samples only gives what the one 5 x 5 filter over every sample gave."""
    gen = torch.Generator().manual_seed(4)
    bev = (torch.rand(6, 3, 40, 30, generator=gen) > 0.7).float()
    bev[:, 2] = 0.0
    bev[:, 2, 10:16, 8:14] = 1.0
    bev[3, 2] = 0.0  # a sample without a target cell
    cfg = NoiseConfig(drop_prob=0.0, shift_prob=0.0, slot_jitter_prob=0.0, psd_drop_prob=0.5)
    out = PerceptionNoise(cfg)({"bev": bev}, torch.Generator().manual_seed(9))["bev"]
    chosen = torch.rand(6, generator=torch.Generator().manual_seed(9)) < 0.5  # the same draw
    assert 0 < int(chosen.sum()) < 6
    near = torch.nn.functional.max_pool2d(bev[:, 2:3], 5, stride=1, padding=2)[:, 0] > 0.5
    expected = bev[:, 1].masked_fill(chosen.view(6, 1, 1) & ~near, 0.0)
    assert torch.equal(out[:, 1], expected)
    assert torch.equal(out[:, [0, 2]], bev[:, [0, 2]])
