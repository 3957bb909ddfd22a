"""The planner gives up rather than return a path its own raster says collides."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from multipark.bev.grid import Grid
from multipark.bev.raster import BEVExtentWarning
from multipark.plan import Candidate, Path, Segment
from multipark.planner.learned import LearnedPlanner
from multipark.planner.selection import UNSAFE_REFUSAL, CandidateSelector, SelectionConfig, unsafe_refusal
from multipark.scenes.generator import generate_scenes
from multipark.vehicle import DEFAULT_VEHICLE


def _straight(length: float) -> Candidate:
    x = np.linspace(0.0, length, int(length / 0.1) + 1)
    return Candidate(1.0, Path([Segment(1, np.stack([x, np.zeros_like(x), np.zeros_like(x)], axis=1))]))


@pytest.fixture(scope="module")
def planner():
    return LearnedPlanner(None)


def test_a_path_through_occupied_cells_is_refused(planner):
    grid = Grid.ego(planner.bev, np.zeros(3))
    c = grid.local_centres()
    wall = ((c[..., 0] >= 6.0) & (c[..., 0] <= 7.0)).astype(np.float32)  # across the way ahead
    blocked = CandidateSelector(wall, planner.bev, DEFAULT_VEHICLE)
    free = CandidateSelector(np.zeros_like(wall), planner.bev, DEFAULT_VEHICLE)
    short, long = _straight(1.0), _straight(8.0)
    assert unsafe_refusal([long, short], blocked, "safety") == UNSAFE_REFUSAL
    assert unsafe_refusal([short, long], blocked, "safety") is None  # the best is safe
    assert unsafe_refusal([long], free, "safety") is None
    assert unsafe_refusal([long], blocked, "score") is None  # the network alone: nothing checked
    lax = CandidateSelector(wall, planner.bev, DEFAULT_VEHICLE, SelectionConfig(refuse_unsafe=False))
    assert unsafe_refusal([long], lax, "safety") is None
    assert unsafe_refusal([], blocked, "safety") is None


def test_the_planner_gives_up_when_its_raster_blocks_every_candidate(planner, monkeypatch):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BEVExtentWarning)
        scene = generate_scenes("normal", "perpendicular", 1, seed=3)[0]
        feats = planner.features(scene)
    assert planner.plan(scene).ok
    grid = Grid.ego(planner.bev, np.zeros(3))
    c = grid.local_centres()
    ring = (np.hypot(c[..., 0] - 1.4, c[..., 1]) > 3.2) & (np.hypot(c[..., 0] - 1.4, c[..., 1]) < 3.6)
    bev = feats["bev"].clone()
    bev[0, 0][ring] = 1.0  # the start walled in: every path leaves the ring
    monkeypatch.setattr(planner, "features", lambda s: {**feats, "bev": bev})
    plan = planner.plan(scene)
    assert not plan.ok and plan.error == UNSAFE_REFUSAL
    planner.selection_config = replace(planner.selection_config, refuse_unsafe=False)
    try:
        assert planner.plan(scene).ok  # the least unsafe candidate, as before
    finally:
        planner.selection_config = replace(planner.selection_config, refuse_unsafe=True)
