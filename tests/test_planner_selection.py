"""Candidate selection by safety and quality on the planner's OCC raster."""

from __future__ import annotations

import numpy as np

from multipark.bev.config import BEVConfig
from multipark.bev.grid import Grid
from multipark.plan import Candidate, Path, Segment
from multipark.planner.selection import CandidateSelector
from multipark.vehicle import DEFAULT_VEHICLE

BEV = BEVConfig()


def _straight(y: float, length: float, score: float) -> Candidate:
    x = np.linspace(0.0, length, 41)
    poses = np.stack([x, np.full_like(x, y), np.zeros_like(x)], axis=-1)
    return Candidate(score=score, path=Path([Segment(1, poses)]))


def _occ_with_box(x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    grid = Grid.ego(BEV, np.zeros(3))
    centres = grid.local_centres()
    return ((centres[..., 0] >= x0) & (centres[..., 0] <= x1) & (centres[..., 1] >= y0)
            & (centres[..., 1] <= y1)).astype(np.float32)


def test_a_free_path_beats_a_higher_scored_one_through_an_obstacle():
    occ = _occ_with_box(6.0, 7.0, -0.5, 0.5)  # a block on the line y = 0
    sel = CandidateSelector(occ, BEV, DEFAULT_VEHICLE)
    through, beside = _straight(0.0, 10.0, score=-0.1), _straight(4.0, 10.0, score=-2.0)
    target = np.array([10.0, 4.0, 0.0])
    order, reports = sel.rank([through, beside], target)
    assert order == [1, 0]
    assert reports[0].clearance < 0.0 < reports[1].clearance
    assert not reports[0].safe and reports[1].safe and reports[1].reaches


def test_among_safe_paths_the_one_reaching_the_target_wins_then_the_score_decides():
    sel = CandidateSelector(np.zeros(Grid.ego(BEV, np.zeros(3)).shape, np.float32), BEV, DEFAULT_VEHICLE)
    target = np.array([8.0, 0.0, 0.0])
    short, exact, exact_low = _straight(0.0, 6.0, -0.1), _straight(0.0, 8.0, -1.0), _straight(0.1, 8.0, -3.0)
    order, reports = sel.rank([short, exact, exact_low], target)
    assert order == [1, 2, 0]
    assert not reports[0].reaches and abs(reports[0].long_offset - 2.0) < 1e-9
    # two misses: the closer one first, whatever their scores
    order, _ = sel.rank([_straight(0.0, 4.0, -0.1), _straight(0.0, 6.5, -5.0)], target)
    assert order == [1, 0]


def test_raster_of_the_wrong_shape_is_refused():
    import pytest

    with pytest.raises(ValueError, match="OCC raster"):
        CandidateSelector(np.zeros((10, 10)), BEV, DEFAULT_VEHICLE)
