"""K-turns of the expert: a start facing away from the parked heading turns round, then parks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from multipark.checks import path_problems
from multipark.collision import ExactCollisionChecker, GridCollisionChecker
from multipark.expert import BALANCED, ExpertPlanner, HybridAStar
from multipark.expert.pieces import end_pose, sample_poses
from multipark.expert.turnarounds import TurnConfig, faces_away, turnarounds
from multipark.geometry.se2 import wrap_angle
from multipark.scenes.model import Obstacle, Scene
from tests.helpers import box
from tests.test_expert_slot_exits import tight_parallel_scene

AWAY = (10.0, 1.75, np.pi)  # in the aisle past the slot and its cars, facing back along it


def away_scene(start=AWAY) -> Scene:
    """The tight parallel slot of the slot-exit tests, parked facing +x, with room past its cars
    (curb to wall 6.8 m: enough for a K-turn, not for a U-turn) and a start facing -x."""
    scene = tight_parallel_scene(start=start)
    return dataclasses.replace(
        scene, bounds=np.array([-14.0, -2.6, 18.0, 4.8]),
        obstacles=scene.obstacles[:2] + [Obstacle("curb", box(2.0, -2.45, 40.0, 0.3)),
                                         Obstacle("wall", box(2.0, 4.65, 40.0, 0.3))])


def _checker(scene) -> GridCollisionChecker:
    return GridCollisionChecker(scene, resolution=0.1, tolerance=0.0)


def test_faces_away_by_heading():
    goal = np.array([0.0, 0.0, 0.0])
    assert faces_away(np.array([5.0, 2.0, np.pi]), goal)
    assert faces_away(np.array([5.0, 2.0, -2.2]), goal)  # 126 degrees off
    assert not faces_away(np.array([5.0, 2.0, 0.3]), goal)
    assert not faces_away(np.array([5.0, 2.0, 0.5 * np.pi]), goal)  # across the aisle: not a K-turn case


def test_no_turns_for_a_start_facing_the_right_way():
    scene = tight_parallel_scene()  # starts facing +x, the parked heading
    assert turnarounds(_checker(scene), scene.vehicle, scene.start, scene.target.pose) == []


def test_turns_come_round_to_the_goal_heading_and_stay_free():
    scene = away_scene()
    checker = _checker(scene)
    config = TurnConfig()
    turns = turnarounds(checker, scene.vehicle, scene.start, scene.target.pose, config)
    assert turns
    assert [m.moves for m in turns] == sorted(m.moves for m in turns)
    kappa_max = scene.vehicle.max_curvature
    exact = ExactCollisionChecker(scene)
    for m in turns:
        poses = sample_poses(scene.start, m.pieces, 0.05)
        assert (checker.clearance(poses[1:]) >= m.clearance - 1e-9).all()
        assert not exact.collides(poses).any()
        assert all(abs(k) <= kappa_max + 1e-12 for _, k in m.pieces)
        end = end_pose(scene.start, m.pieces)
        assert abs(float(wrap_angle(end[2] - scene.target.pose[2]))) <= config.done + 1e-9
        # every full-lock move turns the car the same way round (a K-turn, not a wiggle)
        turning = [(length, k) for length, k in m.pieces if abs(k) == pytest.approx(kappa_max)]
        assert len({np.sign(length * k) for length, k in turning}) == 1
        gears = [np.sign(length) for length, _ in turning]
        assert all(a != b for a, b in zip(gears, gears[1:]))


def test_lead_chain_drives_the_turn_from_the_start():
    scene = away_scene()
    search = HybridAStar(scene, _checker(scene))
    m = search.turns(scene.start, scene.target.pose)[0]
    tree = search._tree(scene.start, scene.target.pose, 1, BALANCED)
    out = tree.add_lead(m.pieces, 0.5)
    assert out
    last = out[-1]
    assert np.allclose(end_pose(scene.start, tree.path_pieces(last)), end_pose(scene.start, m.pieces), atol=1e-9)
    assert tree.g[last] == pytest.approx(BALANCED.pieces_cost(tree.path_pieces(last), search.kappa))
    back = search._tree(scene.target.pose, scene.start, -1, BALANCED)
    with pytest.raises(ValueError):
        back.add_lead(m.pieces, 0.5)


def test_search_turns_round_then_parks():
    from multipark.expert.hybrid_astar import SearchConfig

    scene = away_scene()
    # turn_after 0: straight to the K-turns (by default the plain search has a short go first)
    search = HybridAStar(scene, _checker(scene), dataclasses.replace(SearchConfig(), turn_after=0))
    res = search.search(scene.start, scene.target.pose, BALANCED)
    assert res.ok and res.from_turn
    assert np.allclose(end_pose(scene.start, res.pieces)[:2], scene.target.pose[:2], atol=1e-6)
    assert not ExactCollisionChecker(scene).collides(sample_poses(scene.start, res.pieces, 0.05)).any()


def test_search_without_turns_is_the_plain_search():
    from multipark.expert.hybrid_astar import SearchConfig

    scene = away_scene()
    search = HybridAStar(scene, _checker(scene), dataclasses.replace(SearchConfig(), turns=None))
    assert search.turns(scene.start, scene.target.pose) == []
    res = search.search(scene.start, scene.target.pose, BALANCED, 500)
    assert not res.from_turn


def test_expert_plans_a_start_facing_away():
    scene = away_scene()
    plan = ExpertPlanner(time_limit=5.0).plan(scene)
    assert plan.ok, plan.error
    assert not path_problems(plan.path, scene)
    assert not ExactCollisionChecker(scene).path_collides(plan.path, 0.1).any()
