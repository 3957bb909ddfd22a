"""Reeds–Shepp paths: every word reaches the goal, lengths match exact arcs, sampling is exact."""

from __future__ import annotations

import numpy as np
import pytest

from multipark.expert.pieces import end_pose, merge_pieces, sample_equal, sample_pieces, split_gears
from multipark.expert.reeds_shepp import rs_cost, rs_length, rs_path, rs_words
from multipark.geometry import exact_arc, wrap_angle

R = 4.4


def _random_pairs(n: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        a = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-np.pi, np.pi)])
        b = np.array([rng.uniform(-12, 12), rng.uniform(-12, 12), rng.uniform(-np.pi, np.pi)])
        out.append((a, b))
    return out


def _gap(p: np.ndarray, q: np.ndarray) -> float:
    return float(np.hypot(*(p[:2] - q[:2])) + abs(wrap_angle(p[2] - q[2])))


def test_every_word_ends_at_the_goal():
    for a, b in _random_pairs(150):
        words = rs_words(a, b, R)
        assert len(words) >= 2  # CSC always exists, and usually several words do
        for w in words:
            assert _gap(end_pose(a, w), b) < 1e-6
            assert all(abs(k) in (0.0, pytest.approx(1.0 / R)) for _, k in w)
        lengths = [sum(abs(l) for l, _ in w) for w in words]
        assert all(x <= y + 1e-9 for x, y in zip(lengths, lengths[1:]))
        assert rs_length(a, b, R) == pytest.approx(lengths[0], abs=1e-9)


def test_lengths_of_exact_arcs_and_straights():
    s = np.zeros(3)
    assert rs_length(s, np.array([5.0, 0.0, 0.0]), R) == pytest.approx(5.0)
    assert rs_length(s, np.array([-3.0, 0.0, 0.0]), R) == pytest.approx(3.0)
    for length, kappa in [(2.0, 1 / R), (-4.0, 1 / R), (3.5, -1 / R), (-1.5, -1 / R)]:
        goal = exact_arc(s, length, kappa)
        assert rs_length(s, goal, R) == pytest.approx(abs(length), abs=1e-9)
        assert rs_words(s, goal, R)[0] == [(pytest.approx(length), pytest.approx(kappa))]
    # a quarter turn left and forward is an arc of R·π/2
    assert rs_length(s, np.array([R, R, np.pi / 2]), R) == pytest.approx(R * np.pi / 2)


def test_batch_matches_single_and_symmetry():
    pairs = _random_pairs(20, seed=1)
    a = np.stack([p[0] for p in pairs])
    b = np.stack([p[1] for p in pairs])
    batch = rs_length(a, b, R)
    assert batch.shape == (20,)
    for k, (p, q) in enumerate(pairs):
        assert batch[k] == pytest.approx(rs_length(p, q, R))
        assert rs_length(q, p, R) == pytest.approx(batch[k], abs=1e-9)  # a path driven backwards


def test_shortest_is_not_longer_than_rsplan():
    import rsplan  # an independent Reeds–Shepp planner (a test dependency)

    for a, b in _random_pairs(30, seed=2):
        other = rsplan.path(tuple(a), tuple(b), R, 0.0, 0.1)
        assert rs_length(a, b, R) <= sum(abs(s.length) for s in other.segments) + 1e-6


def test_cost_weights_reverse_and_cusps():
    s = np.zeros(3)
    back = np.array([-3.0, 0.0, 0.0])
    assert rs_cost(s, back, R) == pytest.approx(3.0)
    assert rs_cost(s, back, R, reverse_weight=2.0) == pytest.approx(6.0)
    pairs = _random_pairs(20, seed=3)
    a = np.stack([p[0] for p in pairs])
    b = np.stack([p[1] for p in pairs])
    plain = rs_length(a, b, R)
    assert np.allclose(rs_cost(a, b, R), plain)
    assert (rs_cost(a, b, R, 1.5, 4.0, 0.3) >= plain - 1e-9).all()


def test_sampled_path_is_exact_and_alternates():
    for a, b in _random_pairs(40, seed=4):
        segs = rs_path(a, b, R, 0.25)
        assert np.allclose(segs[0][1][0], a)
        assert _gap(segs[-1][1][-1], b) < 1e-9
        for k, (gear, poses) in enumerate(segs):
            step = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
            assert (step <= 0.25 + 1e-9).all()
            if k:
                assert gear == -segs[k - 1][0]
                assert np.allclose(poses[0], segs[k - 1][1][-1])
            # motion along the gear
            d = np.diff(poses[:, :2], axis=0)
            mid = poses[:-1, 2] + 0.5 * np.diff(poses[:, 2])
            assert (gear * (d[:, 0] * np.cos(mid) + d[:, 1] * np.sin(mid)) > 0).all()


def test_pieces_helpers():
    pieces = [(1.0, 0.1), (0.5, 0.1), (-2.0, 0.0), (0.0, 0.2), (-1.0, -0.2), (3.0, 0.0)]
    merged = merge_pieces(pieces)
    assert merged[0] == (1.5, 0.1) and len(merged) == 4
    groups = split_gears(merged)
    assert [len(g) for g in groups] == [1, 2, 1]
    start = np.array([1.0, 2.0, 0.3])
    pose = start
    for g in groups:
        poses = sample_equal(pose, g, 0.3)
        step = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
        assert np.allclose(step, step[0], rtol=1e-3) and step.max() <= 0.3 + 1e-9
        assert np.allclose(poses[-1], end_pose(pose, g))
        pose = poses[-1]
    segs = sample_pieces(start, merged, 0.2)
    assert [g for g, _ in segs] == [1, -1, 1]
