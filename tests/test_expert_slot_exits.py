"""Slot exits of the expert: the multi-move way out of a tight parallel slot, and the search seeded with it."""

from __future__ import annotations

import numpy as np

from multipark.checks import cover_rate, path_problems
from multipark.collision import ExactCollisionChecker, GridCollisionChecker
from multipark.expert import BALANCED, ExpertPlanner, HybridAStar
from multipark.expert.pieces import end_pose, sample_poses
from multipark.expert.slot_exits import exit_manoeuvres
from multipark.scenes.model import Obstacle, Scene, Slot, Target
from multipark.vehicle import DEFAULT_VEHICLE
from tests.helpers import box, simple_scene

SLOT = 5.4  # L + 0.7 m: an extreme-level parallel slot, too short for a one-move entry


def tight_parallel_scene(start=(-9.0, 1.75, 0.0)) -> Scene:
    """A 5.4 m parallel slot along a curb, parked cars 0.3 m past its ends, a 3.5 m aisle, a wall 1 m past it."""
    v = DEFAULT_VEHICLE
    centre = np.array([0.0, -1.15])
    target = np.array([centre[0] - v.center_offset, centre[1], 0.0])
    corners = box(*centre, SLOT, 2.3)
    car = 0.5 * SLOT + 0.3 + 2.35
    return Scene(
        id="test-tight-parallel", difficulty="extreme", slot_type="parallel",
        start=np.asarray(start, dtype=float),
        target=Target(pose=target, corners=corners),
        slots=[Slot(corners=corners, occupied=False)],
        obstacles=[Obstacle("car", box(-car, -1.15, 4.7, 1.9)), Obstacle("car", box(car, -1.15, 4.7, 1.9)),
                   Obstacle("curb", box(0.0, -2.45, 30.0, 0.3)), Obstacle("wall", box(0.0, 4.65, 30.0, 0.3))],
        bounds=np.array([-14.0, -2.6, 14.0, 4.8]),
    )


def _checker(scene: Scene) -> GridCollisionChecker:
    return GridCollisionChecker(scene, resolution=0.1, tolerance=0.0)


def test_exits_shuffle_out_of_a_tight_parallel_slot():
    scene = tight_parallel_scene()
    checker = _checker(scene)
    goal = scene.target.pose
    exits = exit_manoeuvres(checker, scene.vehicle, goal, scene.target.corners)
    assert exits
    assert [m.moves for m in exits] == sorted(m.moves for m in exits)
    exact = ExactCollisionChecker(scene)
    for m in exits:
        assert m.gear == 1 and m.side == 1  # front first, toward the aisle on the left
        assert m.moves >= 3  # too short a slot to leave in one or two moves
        gears = [np.sign(length) for length, _ in m.pieces]
        assert all(a != b for a, b in zip(gears, gears[1:]))  # every piece in the slot is a move of its own
        assert all(abs(k) <= scene.vehicle.max_curvature + 1e-12 for _, k in m.pieces + m.tail)
        inside = sample_poses(goal, m.pieces, 0.05)
        assert (checker.clearance(inside) >= m.clearance - 1e-9).all()
        assert not exact.collides(sample_poses(goal, m.pieces + m.tail, 0.05)).any()
        out = end_pose(goal, m.pieces + m.tail)
        if len(m.tail) >= 2:  # straightened back to the slot's heading in the aisle
            assert abs(np.angle(np.exp(1j * (out[2] - goal[2])))) < 1e-6
        assert out[1] > 0.5  # out in the aisle


def test_no_exits_for_perpendicular_slots():
    scene = simple_scene()
    assert HybridAStar(scene, _checker(scene)).exits(scene.target.pose) == []


def test_exit_chain_drives_into_the_goal():
    scene = tight_parallel_scene()
    search = HybridAStar(scene, _checker(scene))
    goal = scene.target.pose
    m = search.exits(goal)[0]
    tree = search._tree(goal, scene.start, -1, BALANCED)
    out = tree.add_exit(m.pieces, m.tail, 0.5)
    assert len(out) >= 2
    for i in out:
        pieces = tree.path_pieces(i)
        end = end_pose(tree.poses[i], pieces)
        assert np.hypot(*(end[:2] - goal[:2])) < 1e-6
        assert abs(np.angle(np.exp(1j * (end[2] - goal[2])))) < 1e-6
        assert abs(tree.g[i] - BALANCED.pieces_cost(pieces, search.kappa)) < 1e-6
    assert all(tree.g[a] < tree.g[b] for a, b in zip(out, out[1:]))


def test_search_parks_from_an_exit_and_the_plan_is_repeatable():
    scene = tight_parallel_scene()
    search = HybridAStar(scene, _checker(scene))
    res = search.search(scene.start, scene.target.pose, BALANCED)
    assert res.ok and res.from_exit, res.reason
    assert res.expansions == 0  # a shot from the exit, before any expansion
    assert res.pieces[0][0] > 0  # approach forward ...
    end = end_pose(scene.start, res.pieces)
    assert np.hypot(*(end[:2] - scene.target.pose[:2])) < 1e-6
    planner = ExpertPlanner(time_limit=5.0)
    a, b = planner.plan(scene), planner.plan(scene)
    assert a.ok, a.error
    assert path_problems(a.path, scene) == []
    assert not ExactCollisionChecker(scene).path_collides(a.path, 0.1).any()
    assert cover_rate(scene, a.path.final_pose()) > 0.9
    segs = a.path.segments
    assert segs[0].gear > 0 and any(s.gear < 0 for s in segs)  # ... then reverse into the slot
    assert len(segs) == len(b.path.segments)
    for sa, sb in zip(segs, b.path.segments):
        np.testing.assert_allclose(sa.poses, sb.poses)
