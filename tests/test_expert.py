"""The expert planner: heuristics, search, smoothing and the planner on small scenes."""

from __future__ import annotations

import json
import pickle
import time

import numpy as np
import pytest

from multipark.checks import cover_rate, path_problems
from multipark.collision import ExactCollisionChecker, GridCollisionChecker
from multipark.expert import BALANCED, ExpertPlanner, HybridAStar, SearchConfig, plan_scene
from multipark.expert.diversity import path_distance
from multipark.expert.goals import goal_variants
from multipark.expert.heuristic import GridDistance
from multipark.expert.lattice import LatticeDistance
from multipark.expert.pieces import end_pose
from multipark.expert.refine import PathRefiner
from multipark.expert.smoothing import SegmentSmoother, max_window_curvature, resample
from multipark.plan import Path
from multipark.scenes.model import Obstacle, Scene, Slot, Target
from multipark.vehicle import DEFAULT_VEHICLE
from tests.helpers import box, dlp_file, simple_scene


def parallel_scene() -> Scene:
    """A 6.4 m parallel slot between two parked cars along a curb, aisle above."""
    target = np.array([-1.4, -1.25, 0.0])  # footprint centre at (0, -1.25)
    corners = box(0.0, -1.25, 6.4, 2.5)
    return Scene(
        id="test-parallel", difficulty="normal", slot_type="parallel",
        start=np.array([-9.0, 2.2, 0.0]),
        target=Target(pose=target, corners=corners),
        slots=[Slot(corners=corners, occupied=False)],
        obstacles=[Obstacle("car", box(-5.9, -1.25, 4.7, 1.9)), Obstacle("car", box(5.9, -1.25, 4.7, 1.9)),
                   Obstacle("curb", box(0.0, -2.65, 30.0, 0.3))],
        bounds=np.array([-14.0, -3.0, 14.0, 5.5]),
    )


def _valid_and_free(path: Path, scene: Scene) -> None:
    assert path_problems(path, scene) == []
    assert not ExactCollisionChecker(scene).path_collides(path, 0.1).any()


def _checker(scene: Scene) -> GridCollisionChecker:
    return GridCollisionChecker(scene, resolution=0.1, tolerance=0.0)


# ---------------------------------------------------------------------- heuristics
def test_grid_distance_goes_round_walls():
    scene = simple_scene()
    scene.obstacles.append(Obstacle("wall", box(0.0, 3.0, 0.3, 8.0)))  # a wall across the aisle at x = 0
    grid = GridDistance(scene, [-6.0, 3.0])
    d = grid(np.array([[-6.0, 3.0], [-3.0, 3.0], [3.0, 3.0]]))
    assert d[0] == pytest.approx(0.0)
    assert d[1] == pytest.approx(3.0, abs=0.5)
    assert d[2] > 9.0 + 2.0  # straight line 9 m, the way round the wall's end is longer
    assert np.isfinite(grid.distance).all()


def test_lattice_sees_headings():
    scene = simple_scene()
    lat = LatticeDistance(_checker(scene), scene.start, scene.target.pose[None, :2], scene.bounds, 4.4)
    ahead = lat(np.array([[-2.0, 3.0, 0.0]]))[0]
    turned = lat(np.array([[-2.0, 3.0, np.pi]]))[0]
    assert lat(scene.start[None])[0] == 0.0
    assert np.isfinite(ahead) and ahead < turned


# ---------------------------------------------------------------------- search
def test_hybrid_astar_parks_in_the_simple_slot():
    scene = simple_scene()
    search = HybridAStar(scene, _checker(scene))
    res = search.search(scene.start, scene.target.pose, BALANCED)
    assert res.ok, res.reason
    end = end_pose(scene.start, res.pieces)
    assert np.hypot(*(end[:2] - scene.target.pose[:2])) < 1e-6
    assert abs(np.angle(np.exp(1j * (end[2] - scene.target.pose[2])))) < 1e-6
    assert all(abs(k) <= 1.0 / scene.vehicle.min_turning_radius + 1e-12 for _, k in res.pieces)
    assert res.pieces[-1][0] < 0  # the target faces the aisle: the last move backs into the slot


@pytest.mark.parametrize("gear", [1, -1])
def test_hybrid_astar_first_gear(gear):
    scene = simple_scene()
    search = HybridAStar(scene, _checker(scene))
    res = search.search(scene.start, scene.target.pose, BALANCED, first_gear=gear)
    assert res.ok, res.reason
    assert np.sign(res.pieces[0][0]) == gear
    end = end_pose(scene.start, res.pieces)
    assert np.hypot(*(end[:2] - scene.target.pose[:2])) < 1e-6


def test_hybrid_astar_reports_no_path_budget_and_time_out():
    scene = simple_scene()
    # wall off the slot entrance: the slot cannot be reached
    scene.obstacles.append(Obstacle("wall", box(0.0, 0.3, 2.6, 0.2)))
    search = HybridAStar(scene, _checker(scene), SearchConfig(max_expansions=3000))
    res = search.search(scene.start, scene.target.pose, BALANCED, 300)
    assert not res.ok and res.reason in ("no path", "expansion limit") and res.expansions <= 300
    res = search.search(scene.start, scene.target.pose, BALANCED, 10 ** 9)  # capped by max_expansions
    assert not res.ok and res.reason in ("no path", "expansion limit") and res.expansions <= 3000
    res = search.search(scene.start, scene.target.pose, BALANCED, deadline=time.perf_counter() - 1.0)
    assert not res.ok and res.reason == "time-out"


def test_hybrid_astar_is_deterministic_and_a_far_deadline_changes_nothing():
    scene = simple_scene()
    search = HybridAStar(scene, _checker(scene))
    a = search.search(scene.start, scene.target.pose, BALANCED, 2000)
    b = HybridAStar(scene, _checker(scene)).search(scene.start, scene.target.pose, BALANCED, 2000,
                                                   deadline=time.perf_counter() + 60.0)
    assert a.ok and b.ok
    assert a.pieces == b.pieces and a.expansions == b.expansions and a.cost == b.cost


# ---------------------------------------------------------------------- smoothing
class _Free:
    def clearance(self, poses):
        return np.full(len(poses), 5.0)

    def collides(self, poses):
        return np.zeros(len(poses), dtype=bool)


class _Blocked(_Free):
    def collides(self, poses):
        return np.ones(len(poses), dtype=bool)


def _wiggly_segment() -> np.ndarray:
    """A 10 m forward segment alternating ±0.8·κ_max every 1.25 m (a discrete-steering path)."""
    from multipark.expert.pieces import sample_equal
    k = 0.8 * DEFAULT_VEHICLE.max_curvature
    pieces = [(1.25, k if i % 2 else -k) for i in range(8)]
    return sample_equal(np.zeros(3), pieces, 0.25)


def test_smoothing_straightens_and_keeps_the_ends():
    raw = _wiggly_segment()
    smoother = SegmentSmoother(_Free(), DEFAULT_VEHICLE.max_curvature)
    out, ok = smoother.smooth(raw, 1)
    assert ok
    assert np.allclose(out[0], raw[0]) and np.allclose(out[-1], raw[-1])
    # the ends keep their raw headings (exact gear-shift poses); the middle is ironed out
    n = len(raw)
    middle = slice(n // 4, 3 * n // 4)
    assert max_window_curvature(out[middle]) < 0.3 * max_window_curvature(raw[middle])
    assert max_window_curvature(out) <= max_window_curvature(raw) + 1e-3
    step = np.linalg.norm(np.diff(out[:, :2], axis=0), axis=1)
    assert step.max() <= 0.25 + 1e-9 and np.allclose(step, step[0], rtol=1e-4)
    # headings from the geometry: each step moves along its heading
    mid = out[:-1, 2] + 0.5 * np.diff(out[:, 2])
    d = np.diff(out[:, :2], axis=0)
    assert (d[:, 0] * np.cos(mid) + d[:, 1] * np.sin(mid) > 0.99 * step).all()


def test_smoothing_falls_back_to_raw_when_blocked():
    raw = _wiggly_segment()
    out, ok = SegmentSmoother(_Blocked(), DEFAULT_VEHICLE.max_curvature).smooth(raw, 1)
    assert not ok and out is raw


def test_resample_backward_headings():
    pts = np.stack([np.linspace(0.0, -3.0, 7), np.zeros(7), np.zeros(7)], axis=1)  # backing up along -x
    out = resample(pts, -1, 0.4)
    assert np.allclose(np.cos(out[:, 2]), 1.0)  # the car faces +x while backing up
    assert len(out) == 9 and np.allclose(out[-1], pts[-1])


# ---------------------------------------------------------------------- planner
def test_goal_variants_are_free_and_cover_the_slot():
    scene = simple_scene()
    exact = ExactCollisionChecker(scene)
    variants = goal_variants(scene, exact)
    names = [v.name for v in variants]
    assert names[0] == "target" and "head-in" in names
    for v in variants:
        assert not exact.collides(v.pose[None])[0]
        assert cover_rate(scene, v.pose) > 0.9


def test_planner_gives_distinct_valid_paths():
    scene = simple_scene()
    plan = ExpertPlanner(time_limit=5.0).plan(scene)
    assert plan.ok, plan.error
    assert plan.scene_id == scene.id and 0.0 < plan.time_ms < 5500.0
    paths = [plan.path] + [c.path for c in plan.candidates]
    assert len(paths) >= 2
    for p in paths:
        _valid_and_free(p, scene)
        assert cover_rate(scene, p.final_pose()) > 0.9
    final = plan.path.final_pose()
    assert np.hypot(*(final[:2] - scene.target.pose[:2])) < 1e-6  # the selected path ends at the target
    for i in range(len(paths)):
        for j in range(i):
            assert path_distance(paths[i], paths[j]) >= 0.3
    scores = [c.score for c in plan.candidates]
    assert all(0.0 < s <= 1.0 for s in scores) and scores == sorted(scores, reverse=True)
    json.dumps(plan.to_dict(), allow_nan=False)  # plan JSON v1, serialisable


def test_planner_parks_parallel():
    scene = parallel_scene()
    plan = ExpertPlanner(time_limit=5.0).plan(scene)
    assert plan.ok, plan.error
    _valid_and_free(plan.path, scene)
    assert cover_rate(scene, plan.path.final_pose()) > 0.9


@pytest.mark.parametrize("what", ["start", "target"])
def test_planner_refuses_poses_in_collision(what):
    scene = simple_scene()
    pose = scene.start if what == "start" else scene.target.pose
    scene.obstacles.append(Obstacle("box", box(pose[0] + 1.0, pose[1], 0.5, 0.5)))
    plan = ExpertPlanner(time_limit=1.0).plan(scene)
    assert not plan.ok and plan.path is None
    assert what in plan.error and "collides" in plan.error


def _walled_off() -> Scene:
    scene = simple_scene()
    scene.obstacles.append(Obstacle("wall", box(0.0, 0.3, 2.6, 0.2)))  # slot walled off
    return scene


def test_planner_gives_up_within_its_budget():
    plan = ExpertPlanner(max_expansions=400).plan(_walled_off())
    assert not plan.ok and plan.error
    info = plan.extra["expert"]
    assert info["budget"] == 400 and info["expansions"] <= info["used"] <= 400 + 3 and not info["time_capped"]
    assert "no path" in plan.error and "time limit" not in plan.error


def test_planner_time_cap_fires_and_says_so():
    t = time.perf_counter()
    plan = ExpertPlanner(time_limit=0.3, max_expansions=10 ** 6).plan(_walled_off())
    assert time.perf_counter() - t < 1.5
    assert not plan.ok and plan.error.startswith("time limit of 0.3 s reached")
    assert plan.extra["expert"]["time_capped"]


def _plan_record(plan) -> dict:
    """Everything of a plan but its timings."""
    d = plan.to_dict()
    d.pop("time_ms")
    info = dict(d["expert"])
    info["log"] = [{k: v for k, v in e.items() if k != "time_s"} for e in info["log"]]
    d["expert"] = info
    return d


@pytest.mark.parametrize("make", [simple_scene, parallel_scene])
def test_planning_twice_gives_the_same_plan(make):
    a = ExpertPlanner().plan(make())
    b = ExpertPlanner(time_limit=1e6).plan(make())  # a fresh planner, the same scene; a cap that never fires
    assert a.ok and b.ok
    paths_a = [a.path] + [c.path for c in a.candidates]
    paths_b = [b.path] + [c.path for c in b.candidates]
    assert len(paths_a) == len(paths_b)
    for pa, pb in zip(paths_a, paths_b):
        assert len(pa.segments) == len(pb.segments)
        for sa, sb in zip(pa.segments, pb.segments):
            assert sa.gear == sb.gear
            assert np.array_equal(sa.poses, sb.poses)  # bit for bit
    assert _plan_record(a) == _plan_record(b)


def test_planner_budget_and_old_keywords():
    assert ExpertPlanner(time_limit=2.0).config.time_limit == 2.0
    assert ExpertPlanner(max_expansions=123).config.max_expansions == 123
    for bad in (0, -5, 2.5, True):
        with pytest.raises(ValueError):
            ExpertPlanner(max_expansions=bad)


def test_plan_scene_is_picklable_and_matches_the_planner():
    fn = pickle.loads(pickle.dumps(plan_scene))
    plan = fn(simple_scene(), time_limit=3.0)
    assert plan.ok and plan.path is not None
    with pytest.raises(ValueError):
        ExpertPlanner(time_limit=0.0)


def test_refiner_rejects_a_colliding_path():
    scene = simple_scene()
    exact = ExactCollisionChecker(scene)
    refiner = PathRefiner(scene, _checker(scene), exact)
    # straight down from the start through the parked car at x = -2.8
    pieces = [(2.0, 0.0)]
    start = scene.start.copy()
    scene.start = np.array([-2.8, 3.0, -np.pi / 2])
    assert refiner.refine(pieces, end_pose(scene.start, pieces)) is None
    scene.start = start
    ok = refiner.refine([(3.0, 0.0)], end_pose(start, [(3.0, 0.0)]))
    assert ok is not None and ok.problems == []


def test_generated_scenes():
    from multipark.scenes import generator as gen

    planner = ExpertPlanner(time_limit=5.0)
    for slot_type in ("perpendicular", "parallel"):
        scene = gen.generate_scenes("normal", slot_type, 1, 7)[0]
        plan = planner.plan(scene)
        assert plan.ok, (scene.id, plan.error)
        _valid_and_free(plan.path, scene)
        assert cover_rate(scene, plan.path.final_pose()) > 0.9


def test_dlp_scene():
    from multipark.io import read_scenes

    scene = read_scenes(dlp_file())[0]
    plan = ExpertPlanner(time_limit=5.0).plan(scene)
    assert plan.ok, plan.error
    _valid_and_free(plan.path, scene)
