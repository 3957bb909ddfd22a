"""Exact footprint collision checking and path densification."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from multipark.collision.exact import ExactCollisionChecker, densify
from multipark.plan import Path, Segment
from multipark.scenes.model import Obstacle, Scene, Target
from multipark.vehicle import DEFAULT_VEHICLE


def box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def scene_with(obstacles: list[np.ndarray]) -> Scene:
    return Scene(id="s", difficulty="normal", slot_type="perpendicular", start=np.zeros(3),
                 target=Target(pose=np.array([10.0, 0.0, 0.0]), corners=box(8.0, -1.5, 14.0, 1.5)),
                 obstacles=[Obstacle(kind="box", polygon=p) for p in obstacles])


def test_front_bumper_edge() -> None:
    # the footprint reaches 2.80 + 0.96 = 3.76 m ahead of the rear axle
    checker = ExactCollisionChecker(scene_with([box(5.0, -0.1, 5.5, 0.1)]))
    poses = np.array([[1.23, 0.0, 0.0], [1.25, 0.0, 0.0], [5.5 + 0.93 + 0.01, 0.0, 0.0],
                      [5.5 + 0.93 - 0.01, 0.0, 0.0], [3.0, 1.1, 0.0]])
    assert checker.collides(poses).tolist() == [False, True, False, True, False]


def test_rotation_matters() -> None:
    checker = ExactCollisionChecker(scene_with([box(-0.1, 3.4, 0.1, 3.6)]))
    hit = checker.collides(np.array([[0.0, 0.0, np.pi / 2], [0.0, 0.0, 0.0], [0.0, 0.0, -np.pi / 2]]))
    assert hit.tolist() == [True, False, False]


def test_no_obstacles_and_empty_batch() -> None:
    checker = ExactCollisionChecker(scene_with([]))
    assert not checker.collides(np.random.default_rng(0).normal(size=(7, 3))).any()
    assert checker.collides(np.zeros((0, 3))).shape == (0,)


def test_matches_pairwise_shapely() -> None:
    rng = np.random.default_rng(1)
    obstacles = [box(x, y, x + w, y + h) for x, y, w, h in
                 zip(rng.uniform(-10, 10, 12), rng.uniform(-10, 10, 12), rng.uniform(0.2, 3, 12), rng.uniform(0.2, 3, 12))]
    obstacles.append(np.array([[0.0, 0.0], [2.0, -1.0], [3.0, 1.5], [1.0, 3.0], [-1.0, 1.0]]))
    checker = ExactCollisionChecker(scene_with(obstacles))
    poses = np.column_stack([rng.uniform(-12, 12, 300), rng.uniform(-12, 12, 300), rng.uniform(-np.pi, np.pi, 300)])
    got = checker.collides(poses)
    polys = [shapely.Polygon(p) for p in obstacles]
    want = [any(shapely.Polygon(DEFAULT_VEHICLE.footprint(p)).intersects(o) for o in polys) for p in poses]
    assert got.tolist() == want
    assert 0 < got.sum() < len(poses)


def test_densify_spacing_waypoints_and_gears() -> None:
    seg0 = np.column_stack([np.linspace(0, 2, 5), np.zeros(5), np.zeros(5)])  # 0.5 m steps
    seg1 = np.array([[2.0, 0.0, 0.0], [1.75, 0.0, 0.0], [1.0, 0.0, 0.0]])
    poses, gears = densify(Path([Segment(1, seg0), Segment(-1, seg1)]), 0.1)
    assert len(poses) == 21 + 3 + 8  # 0.25 m in 3 parts, 0.75 m in 8
    step = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
    assert step.max() <= 0.1 + 1e-12
    for w in np.concatenate([seg0, seg1]):
        assert np.min(np.linalg.norm(poses - w, axis=1)) < 1e-12
    assert gears[20] == 1 and gears[21] == -1 and (gears[:21] == 1).all() and (gears[21:] == -1).all()


def test_densify_yaw_takes_shortest_angle() -> None:
    seg = np.array([[0.0, 0.0, np.pi - 0.05], [0.5, 0.0, -np.pi + 0.05]])
    poses, _ = densify(Path([Segment(1, seg)]), 0.1)
    assert len(poses) == 6
    np.testing.assert_allclose(np.cos(poses[:, 2]), np.cos(np.linspace(np.pi - 0.05, np.pi + 0.05, 6)), atol=1e-12)
    assert np.all(np.abs(np.sin(poses[:, 2])) <= np.sin(0.05) + 1e-12)


def test_densify_turn_in_place_is_split() -> None:
    poses, _ = densify(Path([Segment(1, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))]), 0.1)
    assert len(poses) == 21
    assert np.abs(np.diff(poses[:, 2])).max() <= 0.05 + 1e-12


@pytest.mark.parametrize("n", [0, 1])
def test_densify_degenerate(n: int) -> None:
    segs = [Segment(1, np.zeros((1, 3)))] if n else []
    poses, gears = densify(Path(segs))
    assert poses.shape == (n, 3) and gears.shape == (n,)
