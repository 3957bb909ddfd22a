"""Safety-guided beam decoding: chains like the rollout's, the rollout's chains among them, safety first."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from multipark.bev.config import BEVConfig
from multipark.bev.grid import Grid
from multipark.collision.grid import CellFootprintChecker
from multipark.data.features import bev_config_of
from multipark.model import build_model, rollout_paths
from multipark.planner.beam import TEST_AHEAD, BeamConfig, BeamDecoder
from multipark.planner.beam_chains import Chains, SegmentStore, empty_chains
from multipark.planner.selection import CandidateSelector, SelectionConfig, densify_segments
from multipark.vehicle import DEFAULT_VEHICLE
from tests.test_model_batches import synthetic_batch, tiny_config
from tests.test_planner_selection import _grazing_occ


def _model(seed: int = 0):
    torch.manual_seed(seed)
    model = build_model(tiny_config(n_segments=4)).eval()
    model.decoder.valid_head.mlp[-1].bias.data.fill_(2.0)  # mostly valid, so chains grow
    return model


def _selectors(model, n: int, occ: np.ndarray | None = None) -> list[CandidateSelector]:
    bev = bev_config_of(model.config)
    free = np.zeros(Grid.ego(bev, np.zeros(3)).shape, np.float32)
    return [CandidateSelector(free if occ is None else occ, bev, DEFAULT_VEHICLE) for _ in range(n)]


def test_beam_chains_alternate_gears_join_and_fit_the_beam():
    model = _model()
    b = synthetic_batch(model.config, 3)
    cfg = BeamConfig(width=5, branch=2, first_branch=3, retry_width=None)
    out = BeamDecoder(model, cfg).decode(b["bev"], b["target_pose"], _selectors(model, 3))
    assert len(out) == 3
    for cands in out:
        assert 1 <= len(cands) <= 5
        assert abs(sum(c.score for c in cands) - 1.0) < 1e-9
        for c in cands:
            segs = c.path.segments
            assert 1 <= len(segs) <= cfg.max_segments
            assert np.allclose(segs[0].poses[0], 0.0)
            assert all(s.gear * t.gear == -1 for s, t in zip(segs, segs[1:]))  # alternating gears
            assert all(np.array_equal(s.poses[-1], t.poses[0]) for s, t in zip(segs, segs[1:]))  # joined
            steps = np.linalg.norm(np.diff(c.path.poses()[:, :2], axis=0), axis=1)
            assert steps.max() <= cfg.max_step + 1e-9  # dense, as the plan format wants


def test_an_unpruned_beam_contains_every_rollout_chain():
    model = _model(1)
    b = synthetic_batch(model.config, 2)
    k = 2
    ref = model.generate(b["bev"], b["target_pose"], top_k=k)
    # branch 1: a chain may stop or continue with its best valid query, so the rollout's choice is
    # always among the two; a width above 2k * 2^(N_s - 1) never prunes
    beam = BeamDecoder(model, BeamConfig(width=1000, branch=1, first_branch=k, max_segments=None, bound=False,
                                         retry_width=None))
    out = beam.decode(b["bev"], b["target_pose"], _selectors(model, 2))
    for i in range(2):
        found = [[(s.gear, len(s.poses)) for s in c.path.segments] for c in out[i]]
        for c in rollout_paths(ref, i):
            want = [(s.gear, len(s.poses)) for s in c.path.segments]
            match = [o for o, f in zip(out[i], found) if f == want
                     and np.allclose(o.path.final_pose(), c.path.final_pose(), atol=1e-4)]
            assert match, f"scene {i}: rollout chain {want} is not in the beam"
    assert any(len(c.path.segments) > 1 for cands in out for c in cands)


def _one_segment_chains(sel: CandidateSelector, target: np.ndarray,
                        rows: list[tuple[np.ndarray, int, float, bool, bool | None]]) -> tuple[Chains, SegmentStore]:
    """One scene's chains of one segment each, from ``(poses, gear, logp, alive, safe)`` (``safe`` None: untested)."""
    n, size = len(rows), max(len(r[0]) for r in rows)
    padded = np.zeros((n, size, 3))
    for j, r in enumerate(rows):
        padded[j, : len(r[0])] = r[0]
    store = SegmentStore()
    store.add(padded, [len(r[0]) for r in rows], [r[1] for r in rows])
    chains = empty_chains(1, n, 1)
    for j, (poses, gear, logp, alive, safe) in enumerate(rows):
        chains.used[0, j], chains.logp[0, j], chains.alive[0, j], chains.gear[0, j] = True, logp, alive, gear
        chains.safe[0, j], chains.pending[0, j] = safe is not False, safe is None
        chains.start[0, j] = chains.end[0, j] = poses[-1]
        chains.miss[0, j] = 0.0 if alive else sel.miss(poses[-1], target)
        chains.history[0, j, 0] = j
    return chains, store


def _straight(y: float) -> np.ndarray:
    x = np.linspace(0.0, 8.0, 33)
    return np.stack([x, np.full_like(x, y), np.zeros_like(x)], axis=-1)


def _kept(chains: Chains) -> list[float]:
    """The kept chains by their log-probabilities (all distinct in these tests)."""
    return list(chains.logp[0, chains.used[0]])


def test_pruning_keeps_safe_chains_before_likely_ones_and_drops_misses():
    model = _model()
    sel = _selectors(model, 1)[0]
    target = np.array([8.0, 0.0, 0.0])
    rows = [(_straight(0.0), 1, -0.1, True, False),  # unsafe, likely
            (_straight(0.0), 1, -5.0, True, True),  # safe
            (_straight(2.0), 1, -1.0, False, True),  # stopped 2 m beside the target
            (_straight(0.0), 1, -6.0, False, True)]  # stopped at the target
    chains, store = _one_segment_chains(sel, target, rows)
    assert abs(chains.miss[0, 2] - 2.0) < 1e-9 and chains.miss[0, 3] == 0.0
    dec = BeamDecoder(model, BeamConfig(width=2))
    assert _kept(dec.prune(chains, store, 0, [sel])) == [-5.0, -6.0]
    assert _kept(dec.prune(chains.take(np.array([[0, 2]])), store, 0, [sel])) == [-1.0, -0.1]
    wide = BeamDecoder(model, BeamConfig(width=8)).prune(chains, store, 0, [sel])
    assert wide.shape == (1, 4) and _kept(wide) == [-5.0, -6.0, -1.0, -0.1]


def test_beam_decoding_steers_around_an_obstacle_the_rollout_hits():
    """A block in front of the ego: the beam's best candidate stays clear when a clear chain exists."""
    model = _model(2)
    bev = bev_config_of(model.config)
    grid = Grid.ego(bev, np.zeros(3))
    c = grid.local_centres()
    b = synthetic_batch(model.config, 2)
    exercised = 0
    for x0 in (1.0, 3.0, -4.0):
        occ = ((c[..., 0] >= x0) & (c[..., 0] <= x0 + 1.0) & (np.abs(c[..., 1]) <= 1.5)).astype(np.float32)
        sels = _selectors(model, 2, occ)
        beam = BeamDecoder(model, BeamConfig(width=8, branch=3, first_branch=4, retry_width=None))
        out = beam.decode(b["bev"], b["target_pose"], sels)
        ref = model.generate(b["bev"], b["target_pose"], top_k=4)
        for i in range(2):
            roll = [sels[i].path_safe(p.path) for p in rollout_paths(ref, i)]
            best = sels[i].path_safe(out[i][0].path)
            # the beam searches a superset of first segments and keeps safe chains first
            assert best or not any(roll)
            exercised += any(roll) and not roll[0]  # the rollout's own best chain hits the block
    assert exercised


def test_the_beam_prunes_a_chain_whose_nose_sweeps_a_cell_between_its_waypoints():
    """A tight turn at the beam's 0.25 m waypoints: a cell between two of them makes the chain unsafe."""
    bev = BEVConfig()
    grid = Grid.ego(bev, np.zeros(3))
    kappa = 0.25
    s = np.arange(0.0, 2.0 + 1e-9, 0.25)
    turn = np.stack([np.sin(kappa * s) / kappa, (1.0 - np.cos(kappa * s)) / kappa, kappa * s], axis=-1)
    dense, _ = densify_segments([turn], 0.1)
    found = None
    for i, j in np.ndindex(grid.shape):
        x, y = grid.pixel_to_local(np.array([i, j]))
        if not (3.5 < x < 6.5 and -1.5 < y < 1.5):
            continue
        occ = np.zeros(grid.shape, dtype=bool)
        occ[i, j] = True
        chk = CellFootprintChecker(occ, grid, DEFAULT_VEHICLE)
        if not chk.hits(turn).any() and chk.hits(dense).any():
            found = occ.astype(np.float32)
            break
    assert found is not None
    sel = CandidateSelector(found, bev, DEFAULT_VEHICLE)
    assert not sel.collides(turn).any()  # every waypoint's footprint misses the cell
    back = np.stack([-s, np.zeros_like(s), np.zeros_like(s)], axis=-1)
    target = np.array([8.0, 0.0, 0.0])
    chains, store = _one_segment_chains(sel, target, [(turn, 1, -0.1, True, None), (back, -1, -5.0, True, None)])
    both = BeamDecoder(_model(), BeamConfig(width=2)).prune(chains, store, 0, [sel])
    assert list(both.safe[0]) == [True, False] and _kept(both) == [-5.0, -0.1]  # tested as they were kept
    assert not both.pending.any()
    assert _kept(BeamDecoder(_model(), BeamConfig(width=1)).prune(chains, store, 0, [sel])) == [-5.0]


def test_the_beam_tests_only_the_segments_of_chains_it_may_keep():
    """The likely chains' new segments are tested (and a few past the width: TEST_AHEAD); the rest are not."""
    model = _model()
    sel = _selectors(model, 1)[0]
    calls = []
    packed_safe = sel.packed_safe
    sel.packed_safe = lambda poses, sizes, clear=False: calls.append(len(sizes)) or packed_safe(poses, sizes, clear)
    target = np.array([8.0, 0.0, 0.0])
    chains, store = _one_segment_chains(sel, target, [(_straight(0.0), 1, -1.0 - j, True, None) for j in range(20)])
    kept = BeamDecoder(model, BeamConfig(width=8)).prune(chains, store, 0, [sel])
    assert _kept(kept) == [-1.0 - j for j in range(8)] and kept.safe[0].all()
    assert calls == [8 + int(np.ceil(8 * TEST_AHEAD))] and calls[0] < 20


def test_with_clear_first_the_beam_prunes_a_chain_that_grazes_an_obstacle_past_its_cells():
    bev = BEVConfig()
    target = np.array([8.0, 0.0, 0.0])
    dec = BeamDecoder(_model(), BeamConfig(width=1))
    for clear_first in (False, True):
        sel = CandidateSelector(_grazing_occ(), bev, DEFAULT_VEHICLE, SelectionConfig(clear_first=clear_first))
        # the first footprint overlaps the true block by 2 cm
        chains, store = _one_segment_chains(sel, target, [(_straight(0.0), 1, -0.1, True, None),
                                                          (_straight(-0.3), 1, -5.0, True, None)])
        tested = BeamDecoder(_model(), BeamConfig(width=2)).prune(chains, store, 0, [sel])
        assert list(tested.safe[0]) == ([True, False] if clear_first else [True, True])
        assert _kept(dec.prune(chains, store, 0, [sel])) == ([-5.0] if clear_first else [-0.1])


def test_bad_beam_sizes_and_models_are_refused():
    model = _model()
    with pytest.raises(ValueError, match="beam.width"):
        BeamConfig(width=0)
    with pytest.raises(ValueError, match="beam.max_segments"):
        BeamConfig(max_segments=0)
    with pytest.raises(ValueError, match="at most"):
        BeamDecoder(model, BeamConfig(branch=99))
    with pytest.raises(ValueError, match="segment-query"):
        BeamDecoder(torch.nn.Linear(2, 2))
