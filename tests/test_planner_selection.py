"""Candidate selection by safety and quality on the planner's OCC raster."""

from __future__ import annotations

import numpy as np
import shapely

from multipark.bev.config import BEVConfig
from multipark.bev.grid import Grid
from multipark.bev.raster import fill_polygons
from multipark.collision.grid import CellFootprintChecker, centre_distance, centre_fill_reach
from multipark.data.chunks import chunks_to_poses
from multipark.plan import Candidate, Path, Segment
from multipark.planner.selection import CandidateSelector, SelectionConfig, densify_segments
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


# A straight path along y = 0 has the footprint's left side at y = +0.97. The block below
# reaches down to y = 0.95, so the footprint overlaps it by 2 cm; its centre fill (the OCC
# raster's rule) marks cell centres from y = 1.1 up only: the occupied squares start at
# y = 1.0, 3 cm clear of the footprint, a contact smaller than a cell.
GRAZE = np.array([[4.0, 0.95], [5.0, 0.95], [5.0, 1.6], [4.0, 1.6]])


def _grazing_occ() -> np.ndarray:
    return fill_polygons(Grid.ego(BEV, np.zeros(3)), [GRAZE], local=True).astype(np.float32)


def test_a_sub_cell_contact_with_a_centre_filled_obstacle_is_not_clear():
    occ = _grazing_occ()
    path = _straight(0.0, 10.0, score=0.0)
    foot = shapely.polygons(DEFAULT_VEHICLE.footprint(path.path.poses()))
    assert shapely.intersects(foot, shapely.Polygon(GRAZE)).any()  # the true obstacle is hit
    sel = CandidateSelector(occ, BEV, DEFAULT_VEHICLE)
    assert sel.clearance(path.path.poses()) > 0.0  # the ESDF estimate sees daylight
    r = sel.report(path, np.array([10.0, 0.0, 0.0]))
    assert r.safe and not r.clear and r.reaches  # the occupied squares are missed, the overhang is not
    # the raster's own reach is what catches it: without it the contact slips through
    assert CandidateSelector(occ, BEV, DEFAULT_VEHICLE, SelectionConfig(obstacle_reach=0.0)).path_safe(path.path, clear=True)


def test_a_clear_candidate_ranks_before_a_grazing_one_with_a_higher_score():
    sel = CandidateSelector(_grazing_occ(), BEV, DEFAULT_VEHICLE)
    target = np.array([10.0, -0.15, 0.0])
    grazing, free = _straight(0.0, 10.0, score=-0.1), _straight(-0.3, 10.0, score=-3.0)
    order, reports = sel.rank([grazing, free], target)
    assert order == [1, 0]
    assert reports[1].clear and reports[1].reaches and not reports[0].clear and reports[0].reaches
    # both tests come out the same when the beam hands in what it already knows
    assert sel.rank([grazing, free], target, passed=[True, True]) == (order, reports)


def test_a_path_that_parks_beats_a_clear_one_that_stops_short_unless_clear_comes_first():
    target = np.array([10.0, 0.0, 0.0])
    grazing, short = _straight(0.0, 10.0, score=-3.0), _straight(-0.3, 6.0, score=-0.1)
    order, _ = CandidateSelector(_grazing_occ(), BEV, DEFAULT_VEHICLE).rank([grazing, short], target)
    assert order == [0, 1]
    strict = CandidateSelector(_grazing_occ(), BEV, DEFAULT_VEHICLE, SelectionConfig(clear_first=True))
    assert strict.prunes_by_clear
    order, reports = strict.rank([grazing, short], target)
    assert order == [1, 0] and reports[1].clear and not reports[1].reaches


def test_the_centre_fill_reach_covers_every_contact_with_a_rendered_obstacle():
    """Rectangles of any orientation, centre-filled as the OCC raster is: no exact contact is missed."""
    rng = np.random.default_rng(0)
    grid = Grid.ego(BEV, np.zeros(3))
    reach = centre_fill_reach(BEV.resolution)
    missed = hits = 0
    for _ in range(40):
        w, h = rng.uniform(np.sqrt(2.0) * BEV.resolution, 1.5, 2)
        yaw = rng.uniform(0.0, np.pi)
        c, s = np.cos(yaw), np.sin(yaw)
        corners = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2 @ np.array([[c, s], [-s, c]])
        corners += rng.uniform(-0.2, 0.2, 2) + np.array([3.0, 2.0])
        occ = fill_polygons(grid, [corners], local=True)
        checker = CellFootprintChecker(occ, grid, DEFAULT_VEHICLE, reach, block=4)
        # poses whose footprint just touches or slightly overlaps the obstacle
        poses = np.column_stack([rng.uniform(-1.0, 6.0, 400), rng.uniform(-1.5, 5.5, 400), rng.uniform(-np.pi, np.pi, 400)])
        foot = shapely.polygons(DEFAULT_VEHICLE.footprint(poses))
        obstacle = shapely.Polygon(corners)
        touching = shapely.intersects(foot, obstacle) & (shapely.area(shapely.intersection(foot, obstacle)) < 0.05)
        hits += int(touching.sum())
        missed += int((touching & ~checker.hits(poses)).sum())
    assert hits > 200 and missed == 0


def test_the_cell_test_is_exact_against_the_cells_as_squares():
    rng = np.random.default_rng(1)
    grid = Grid.ego(BEV, np.zeros(3))
    occ = rng.random(grid.shape) < 0.003
    centres = grid.local_centres()[occ]
    half = 0.5 * BEV.resolution
    squares = shapely.STRtree(shapely.box(centres[:, 0] - half, centres[:, 1] - half,
                                          centres[:, 0] + half, centres[:, 1] + half))
    margin = 0.15
    poses = np.column_stack([rng.uniform(-22.0, 22.0, 1500), rng.uniform(-18.0, 18.0, 1500),
                             np.concatenate([rng.uniform(-4.0, 4.0, 1000), rng.choice([0.0, np.pi / 2, np.pi], 500)])])
    outline = DEFAULT_VEHICLE.body_outline()
    lo, hi = outline.min(axis=0) - margin, outline.max(axis=0) + margin
    grown = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    c, s = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])
    x = poses[:, 0:1] + c * grown[:, 0] - s * grown[:, 1]
    y = poses[:, 1:2] + s * grown[:, 0] + c * grown[:, 1]
    want = np.zeros(len(poses), dtype=bool)
    want[squares.query(shapely.polygons(np.stack([x, y], axis=-1)), predicate="intersects")[0]] = True
    assert 200 < want.sum() < 1300
    for block, discs in ((1, 0), (4, 0), (4, 3), (1, 2)):
        checker = CellFootprintChecker(occ, grid, DEFAULT_VEHICLE, margin, block=block, discs=discs)
        assert np.array_equal(checker.hits(poses), want)


def test_the_distance_pre_test_changes_no_answer_and_clears_most_poses_away_from_obstacles():
    rng = np.random.default_rng(3)
    grid = Grid.ego(BEV, np.zeros(3))
    occ = rng.random(grid.shape) < 0.001
    occ[90:95, 30:130] = True  # a wall across the raster
    n = 40000  # some poses off the raster, some at its edge
    poses = np.column_stack([rng.uniform(-24.0, 24.0, n), rng.uniform(-20.0, 20.0, n), rng.uniform(-np.pi, np.pi, n)])
    dist = centre_distance(occ, BEV.resolution)
    for margin in (0.0, 0.2):
        want = CellFootprintChecker(occ, grid, DEFAULT_VEHICLE, margin).hits(poses)
        assert 0.1 < want.mean() < 0.6
        for discs in (1, 2, 3, 5):
            checker = CellFootprintChecker(occ, grid, DEFAULT_VEHICLE, margin, block=4, discs=discs,
                                           distance=dist if discs == 3 else None)
            assert np.array_equal(checker.hits(poses), want)
        near, sure = checker._disc_tests(poses)
        assert not (~near & want).any() and (~near).mean() > 0.5 * (1.0 - want.mean())
        assert want[sure].all() and sure.mean() > 0.2 * want.mean()  # a sure hit is a hit
    free = CellFootprintChecker(np.zeros(grid.shape, dtype=bool), grid, DEFAULT_VEHICLE, discs=3)
    assert not free.hits(poses).any()
    assert np.isinf(centre_distance(np.zeros((3, 4), dtype=bool), 0.2)).all()


def test_poses_are_checked_between_waypoints_half_a_metre_apart():
    """A cell the nose sweeps between two waypoints of a tight turn, which neither waypoint's footprint meets."""
    grid = Grid.ego(BEV, np.zeros(3))
    kappa, ds = 0.25, 0.5
    yaw = kappa * ds
    ends = np.array([[0.0, 0.0, 0.0], [np.sin(yaw) / kappa, (1.0 - np.cos(yaw)) / kappa, yaw]])
    dense, _ = densify_segments([ends], 0.1)
    found = None
    for i, j in np.ndindex(grid.shape):
        centre = grid.pixel_to_local(np.array([i, j]))
        if abs(centre[0] - 4.0) > 1.0 or abs(centre[1] + 1.0) > 1.0:
            continue
        occ = np.zeros(grid.shape, dtype=bool)
        occ[i, j] = True
        chk = CellFootprintChecker(occ, grid, DEFAULT_VEHICLE)
        if not chk.hits(ends).any() and chk.hits(dense).any():
            found = occ
            break
    assert found is not None
    sel = CandidateSelector(found.astype(np.float32), BEV, DEFAULT_VEHICLE)
    assert not sel.segments_safe([ends])[0]
    assert not sel.path_safe(Path([Segment(1, ends)]))


def test_densified_segments_match_the_collision_metric():
    from multipark.collision.exact import densify

    rng = np.random.default_rng(2)
    segs = [np.cumsum(rng.normal(0.0, 0.2, (n, 3)), axis=0) for n in (1, 2, 7, 30)]
    dense, owner = densify_segments(segs, 0.1)
    for k, seg in enumerate(segs):
        ref = densify(Path([Segment(1, seg)]), 0.1)[0]
        got = dense[owner == k]
        assert len(got) == len(ref)
        assert np.allclose(np.sort(got, axis=0), np.sort(ref, axis=0))


def _random_segments(rng, n: int) -> list[np.ndarray]:
    start = np.column_stack([rng.uniform(-15.0, 15.0, n), rng.uniform(-12.0, 12.0, n), rng.uniform(-3.0, 3.0, n)])
    poses, sizes = chunks_to_poses(start, rng.uniform(0.02, 0.6, n), rng.normal(size=(n, 16)) * 0.2,
                                   rng.choice([-1, 1], n))
    return [poses[i, : sizes[i]] for i in range(n)] + [start[:1]]  # and a single pose


def test_segments_are_tested_as_every_densified_pose_is_with_the_plain_cell_test():
    """The pre-tests (clear far from obstacles, a sure hit deep inside one) change no segment's answer."""
    rng = np.random.default_rng(4)
    grid = Grid.ego(BEV, np.zeros(3))
    unsafe = 0
    for _ in range(6):
        occ = rng.random(grid.shape) < 0.001
        i, j = rng.integers(0, 190), rng.integers(0, 130)
        occ[i : i + 8, j : j + 30] = True
        sel = CandidateSelector(occ.astype(np.float32), BEV, DEFAULT_VEHICLE)
        segs = _random_segments(rng, 150)
        dense, owner = densify_segments(segs, 0.1)
        for clear in (False, True):
            plain = CellFootprintChecker(occ, grid, DEFAULT_VEHICLE, sel.reach if clear else 0.0)
            want = np.ones(len(segs), dtype=bool)
            want[owner[plain.hits(dense)]] = False
            assert np.array_equal(sel.segments_safe(segs, clear), want)
            checker = sel._tests[clear]
            assert np.array_equal(checker.any_hits(dense, owner, len(segs)), ~want)
            unsafe += int((~want).sum())
    assert 100 < unsafe < 0.9 * 2 * 6 * 151


def test_batched_reports_match_one_by_one_and_shared_segments_count_once():
    rng = np.random.default_rng(5)
    occ = _occ_with_box(3.0, 4.0, -3.0, 3.0)
    sel = CandidateSelector(occ, BEV, DEFAULT_VEHICLE)
    segs = [Segment(1, s) for s in _random_segments(rng, 12)]
    paths = [Path([segs[0], segs[k]]) for k in range(1, 8)] + [Path([segs[k]]) for k in range(8, 12)]  # segs[0] shared
    cands = [Candidate(float(-k), p) for k, p in enumerate(paths)]
    target = np.array([8.0, 1.0, 0.2])
    safe = sel.paths_safe(paths)
    assert list(safe) == [sel.path_safe(Path([Segment(s.gear, s.poses.copy()) for s in p.segments])) for p in paths]
    clear = sel.paths_safe(paths, clear=True) & safe
    for got, c, s, k in zip(sel.reports(cands, target, safe, clear), cands, safe, clear):
        assert got == sel.report(c, target, s, k)
    ends = np.array([p.final_pose() for p in paths])
    assert list(sel.misses(ends, target)) == [sel.miss(e, target) for e in ends]
    assert np.isinf(sel.clearances([Path([])]))[0]
