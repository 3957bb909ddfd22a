"""Gear segments ↔ curvature chunks."""

import numpy as np
import pytest

from multipark.data.chunks import chunk_to_poses, chunks_to_poses, resample_segment, segment_to_chunk
from multipark.geometry import exact_arc, integrate_chunk


def _arc(gear, radius, length, n=200):
    s = np.linspace(0, length, n)
    return np.array([exact_arc([1.0, 2.0, 0.3], gear * si, 1.0 / radius) for si in s])


@pytest.mark.parametrize("gear", [1, -1])
def test_arc_segment_roundtrip(gear):
    poses = _arc(gear, 5.0, 6.0)
    ds, kappa, way = segment_to_chunk(poses, gear, 16)
    assert ds == pytest.approx(6.0 / 16, rel=1e-3)
    assert np.allclose(kappa, 1 / 5.0, rtol=1e-3)
    rebuilt = integrate_chunk(way[0], ds, kappa, gear)
    assert np.allclose(rebuilt[:, :2], way[:, :2], atol=5e-3)
    assert np.allclose(rebuilt[-1, 2], way[-1, 2], atol=1e-9)


def test_resample_keeps_endpoints_and_spacing():
    poses = _arc(1, 4.0, 3.0, n=37)
    r = resample_segment(poses, 10)
    assert np.allclose(r[0], poses[0]) and np.allclose(r[-1], poses[-1])
    steps = np.linalg.norm(np.diff(r[:, :2], axis=0), axis=1)
    assert steps.std() < 1e-3 * steps.mean()


def test_chunk_to_poses_is_dense():
    p = chunk_to_poses(np.zeros(3), 0.9, np.full(5, 0.2), -1, max_step=0.25)
    steps = np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1)
    assert steps.max() <= 0.25 + 1e-9 and len(p) == 5 * 4 + 1
    assert p[-1, 0] < 0  # drove backward


def test_chunks_integrated_together_are_the_same_numbers_as_one_by_one():
    rng = np.random.default_rng(0)
    n = 200
    start = rng.normal(size=(n, 3)) * [3.0, 3.0, 3.0]
    ds, kappa, gear = rng.uniform(0.02, 1.25, n), rng.normal(size=(n, 16)) * 0.2, rng.choice([-1, 1], n)
    poses, sizes = chunks_to_poses(start, ds, kappa, gear, max_step=0.25)
    assert poses.shape == (n, sizes.max(), 3) and len(np.unique(sizes)) > 3
    for i in range(n):
        assert np.array_equal(poses[i, : sizes[i]], chunk_to_poses(start[i], ds[i], kappa[i], gear[i], max_step=0.25))
    empty, none = chunks_to_poses(np.zeros((0, 3)), np.zeros(0), np.zeros((0, 16)), np.zeros(0))
    assert empty.shape[0] == 0 and none.shape == (0,)
