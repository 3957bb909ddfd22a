"""The grid collision checker against exact shapely geometry."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from multipark.collision import GridCollisionChecker, footprint_cover
from multipark.geometry.se2 import transform_points
from multipark.scenes.model import Obstacle, Scene, Target
from multipark.vehicle import DEFAULT_VEHICLE, Vehicle
from tests.helpers import box

RES = 0.1


def _rotated(poly: np.ndarray, angle: float) -> np.ndarray:
    c = poly.mean(axis=0)
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return (poly - c) @ rot.T + c


def _garage() -> Scene:
    """Cars (one rotated), pillars of 0.4 and 0.25 m, a 0.12 m wall, a slanted curb, a concave box."""
    obstacles = [
        Obstacle("car", _rotated(box(-6.0, -3.0, 1.9, 4.6), 0.3)),
        Obstacle("car", box(0.0, -3.0, 1.9, 4.6)),
        Obstacle("pillar", box(4.0, 3.0, 0.4, 0.4)),
        Obstacle("pillar", _rotated(box(-3.0, 4.0, 0.25, 0.25), 0.7)),
        Obstacle("wall", _rotated(box(0.0, 8.0, 16.0, 0.12), 0.05)),
        Obstacle("curb", _rotated(box(6.0, -2.0, 0.15, 5.0), 0.4)),
        Obstacle("box", np.array([[-8.0, 2.0], [-6.0, 2.5], [-7.0, 4.0], [-7.2, 3.0]])),
    ]
    return Scene(id="grid-test", difficulty="complex", slot_type="unknown", start=np.zeros(3),
                 target=Target(pose=np.zeros(3), corners=box(0.0, 0.0, 2.5, 5.3)), slots=[],
                 obstacles=obstacles, bounds=np.array([-12.0, -8.0, 12.0, 10.0]))


def _exact(scene: Scene, poses: np.ndarray, depth: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact collision, collision deeper than ``depth`` and footprint-obstacle distance, each ``(N,)``."""
    obstacles = shapely.union_all([shapely.Polygon(p) for p in scene.obstacle_polygons()])
    fp = shapely.polygons(scene.vehicle.footprint(poses))
    hit = shapely.intersects(fp, obstacles)
    deep = shapely.intersects(shapely.buffer(fp, -depth, join_style="mitre"), obstacles)
    return hit, deep, shapely.distance(fp, obstacles)


def _poses_near_obstacles(scene: Scene, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centres = np.array([p.mean(axis=0) for p in scene.obstacle_polygons()])
    k = rng.integers(0, len(centres), n)
    return np.column_stack([centres[k] + rng.normal(0.0, 2.0, (n, 2)), rng.uniform(-np.pi, np.pi, n)])


@pytest.mark.parametrize("reach", [0.025, 0.05, 0.2])
@pytest.mark.parametrize("vehicle", [DEFAULT_VEHICLE, Vehicle(wheelbase=1.0, front_overhang=0.3, rear_overhang=0.2,
                                                              width=2.2)])
def test_footprint_cover_covers_the_rectangle(reach: float, vehicle: Vehicle):
    centres, depth = footprint_cover(vehicle, reach)
    outline = vehicle.body_outline()
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    exact_depth = np.minimum(np.minimum(centres[:, 0] - lo[0], hi[0] - centres[:, 0]),
                             np.minimum(centres[:, 1] - lo[1], hi[1] - centres[:, 1]))
    np.testing.assert_allclose(depth, exact_depth, atol=1e-12)
    xs, ys = np.meshgrid(np.linspace(lo[0], hi[0], 301), np.linspace(lo[1], hi[1], 121))
    q = np.stack([xs.ravel(), ys.ravel()], axis=1)
    overshoot = (np.linalg.norm(q[:, None] - centres[None], axis=-1) - depth[None]).min(axis=1)
    assert overshoot.max() <= reach
    assert len(centres) < 80


def test_grid_checker_never_misses_deep_collisions_and_false_alarms_stay_close():
    scene = _garage()
    checker = GridCollisionChecker(scene, resolution=RES, out_of_bounds_is_collision=False)
    poses = _poses_near_obstacles(scene, 600, seed=11)
    hit = checker.collides(poses)
    assert hit.shape == (600,) and hit.dtype == bool
    exact, deep, dist = _exact(scene, poses, RES)
    assert 100 < exact.sum() < 500  # both outcomes well represented
    assert not (deep & ~hit).any(), "a collision deeper than one cell was missed"
    false_alarm = hit & ~exact
    assert (dist[false_alarm] < 2.0 * RES).all(), dist[false_alarm].max()
    # the clearance estimates the exact distance on free poses inside the lot (past the
    # padded grid the field only repeats its border)
    clearance = checker.clearance(poses)
    corners = scene.vehicle.footprint(poses)
    xmin, ymin, xmax, ymax = scene.bounds
    in_lot = ((corners[..., 0] > xmin) & (corners[..., 0] < xmax) & (corners[..., 1] > ymin)
              & (corners[..., 1] < ymax)).all(axis=1)
    free = ~exact & in_lot
    assert free.sum() > 100
    err = clearance[free] - dist[free]
    assert np.all(err > -1.5 * RES) and np.all(err < 0.5 * RES)
    assert (clearance[deep] < 0).all()


def test_small_pillar_wholly_inside_the_footprint_is_caught():
    base = _garage()
    pose = np.array([0.0, 0.0, 0.4])
    body = np.array([[1.4, 0.0], [-0.7, 0.8], [3.5, -0.85], [0.2, 0.3]])  # interior, near the edge too
    for point in body:
        centre = pose[:2] + np.array([[np.cos(pose[2]), -np.sin(pose[2])], [np.sin(pose[2]), np.cos(pose[2])]]) @ point
        scene = Scene(id="pillar", difficulty="complex", slot_type="unknown", start=np.zeros(3), target=base.target,
                      obstacles=[Obstacle("pillar", _rotated(box(*centre, 0.12, 0.12), 0.3))],
                      bounds=np.array([-10.0, -10.0, 10.0, 10.0]))
        checker = GridCollisionChecker(scene, resolution=RES)
        assert checker.collides(pose[None])[0], point
        assert not checker.collides(pose + np.array([0.0, 4.0, 0.0]))  # single pose: a 0-d answer
        assert checker.clearance(pose) < 0


def test_bounds_and_margin():
    scene = Scene(id="open", difficulty="normal", slot_type="unknown", start=np.zeros(3),
                  target=Target(pose=np.zeros(3), corners=box(0.0, 0.0, 2.5, 5.3)),
                  obstacles=[Obstacle("wall", box(0.0, 3.0, 6.0, 0.2))], bounds=np.array([-10.0, -5.0, 10.0, 5.0]))
    v = scene.vehicle
    # footprint's left side at y = 0.97 + 0.5, wall face at y = 2.9: 1.43 m apart
    pose = np.array([[-1.0, 0.5, 0.0]])
    strict = GridCollisionChecker(scene, resolution=RES)
    assert not strict.collides(pose)[0]
    np.testing.assert_allclose(strict.clearance(pose), 2.9 - 0.5 - v.width / 2, atol=RES)
    assert GridCollisionChecker(scene, resolution=RES, margin=1.5).collides(pose)[0]
    # leaving the bounds: the front bumper passes x = 10
    out = np.array([[10.0 - v.wheelbase - v.front_overhang + 0.05, -2.0, 0.0],
                    [10.0 - v.wheelbase - v.front_overhang - 0.05, -2.0, 0.0]])
    np.testing.assert_array_equal(strict.collides(out), [True, False])
    np.testing.assert_allclose(strict.clearance(out), [-0.05, 0.05], atol=1e-9)
    lenient = GridCollisionChecker(scene, resolution=RES, out_of_bounds_is_collision=False)
    np.testing.assert_array_equal(lenient.collides(out), [False, False])
    # batch shapes
    many = np.zeros((4, 5, 3))
    many[..., 0] = -1.0
    assert strict.collides(many).shape == (4, 5) and strict.clearance(many).shape == (4, 5)


@pytest.mark.parametrize("resolution", [0.1, 0.2])
@pytest.mark.parametrize("depth_cells", [1.05, 0.05])
@pytest.mark.parametrize("size", [0.03, 0.2])
def test_pillar_tips_poking_into_the_footprint_are_caught(resolution: float, depth_cells: float, size: float):
    """Diamond pillars (diagonal ``2 size``) whose tip enters the footprint by ``depth_cells``
    cells, all along the outline and at the corners, each beside its own pose."""
    vehicle = DEFAULT_VEHICLE
    rng = np.random.default_rng(5)
    outline = vehicle.body_outline()
    tips, dirs = [], []
    for k in range(4):
        p, q = outline[k], outline[(k + 1) % 4]
        t = (q - p) / np.linalg.norm(q - p)
        inward = np.array([-t[1], t[0]])  # the outline is counter-clockwise
        for f in rng.uniform(0.05, 0.95, 8):
            tips.append(p + f * (q - p) + inward * depth_cells * resolution)
            dirs.append(inward)
        diagonal = (outline.mean(axis=0) - p) / np.linalg.norm(outline.mean(axis=0) - p)
        tips.append(p + diagonal * depth_cells * resolution * np.sqrt(2.0))
        dirs.append(diagonal)
    n = len(tips)
    poses = np.column_stack([(np.arange(n) % 8) * 9.0 - 30.0, (np.arange(n) // 8) * 9.0 - 30.0,
                             rng.uniform(-np.pi, np.pi, n)])
    obstacles = []
    for pose, tip, d in zip(poses, tips, dirs):
        tilt = rng.uniform(-0.6, 0.6)
        d = np.array([np.cos(tilt) * d[0] - np.sin(tilt) * d[1], np.sin(tilt) * d[0] + np.cos(tilt) * d[1]])
        side = np.array([-d[1], d[0]])
        diamond = np.array([tip, tip - size * (d - side), tip - 2.0 * size * d, tip - size * (d + side)])
        obstacles.append(Obstacle("pillar", transform_points(pose, diamond)))
    scene = Scene(id="tips", difficulty="extreme", slot_type="unknown", start=np.zeros(3),
                  target=Target(pose=np.zeros(3), corners=box(0.0, 0.0, 2.5, 5.3)), obstacles=obstacles,
                  bounds=np.array([-35.0, -35.0, 40.0, 20.0]))
    fp = shapely.polygons(vehicle.footprint(poses))
    exact = shapely.intersects(fp, shapely.polygons(np.stack([o.polygon for o in obstacles])))
    assert exact.all()
    hit = GridCollisionChecker(scene, resolution=resolution).collides(poses)
    assert hit.all(), np.flatnonzero(~hit)
