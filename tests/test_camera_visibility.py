"""What the rig sees of a scene's occupancy: a box in view is seen, a box behind a wall is not."""

from __future__ import annotations

import dataclasses

import numpy as np

from multipark.bev.config import BEVConfig
from multipark.bev.grid import Grid
from multipark.camera.perception import true_rasters
from multipark.camera.visibility import GROUPS, cell_groups, obstacle_hits
from multipark.planner.camera_sensor import CameraSensor
from multipark.scenes.model import Obstacle
from tests.helpers import box, simple_scene


def cells_of(grid: Grid, start, polygon: np.ndarray) -> np.ndarray:
    """``(H, W)`` bool: the cells whose centre lies in ``polygon`` (world frame, axis-aligned)."""
    from multipark.geometry.se2 import to_frame

    local = to_frame(start, polygon)
    c = grid.local_centres()
    lo, hi = local.min(axis=0), local.max(axis=0)
    return (c[..., 0] > lo[0]) & (c[..., 0] < hi[0]) & (c[..., 1] > lo[1]) & (c[..., 1] < hi[1])


def test_a_box_behind_a_wall_is_unseen_and_the_cars_in_view_are_not():
    scene = simple_scene()  # start (-6, 3) facing +x; parked cars at y = -2.65, a wall along y = 9
    behind = box(-6.0, 10.5, 1.0, 1.0)  # a low box beyond the 2.2-3.0 m wall, the cameras at about 1 m
    scene = dataclasses.replace(scene, obstacles=[*scene.obstacles, Obstacle("box", behind)])
    bev = BEVConfig()
    sensor = CameraSensor("default")
    xy, owner = obstacle_hits(sensor, scene)
    assert len(xy) > 100 and set(np.unique(owner)) >= {0, 1, 2} and 3 not in owner  # the box gets no hit
    occ = true_rasters(scene, bev)["occ"]
    grid = Grid.ego(bev, (0.0, 0.0, 0.0))
    mask = np.ones(occ.shape, dtype=bool)
    g = cell_groups(scene, occ, xy, owner, bev, mask)
    # disjoint, and together every occupied cell
    total = sum(g[k].astype(int) for k in GROUPS)
    assert total.max() == 1 and np.array_equal(total.astype(bool), occ >= 0.5)
    hidden_box = cells_of(grid, scene.start, behind) & (occ >= 0.5)
    assert hidden_box.sum() > 10 and np.array_equal(g["unseen"] & hidden_box, hidden_box)
    car = cells_of(grid, scene.start, scene.obstacles[0].polygon) & (occ >= 0.5)
    assert car.sum() > 100 and not (g["unseen"] & car).any()
    assert (g["seen"] & car).any() and (g["hidden"] & car).any()  # its near face seen, its far side inferred
    # the hits fall inside the obstacles they are on, not in the free cells their faces border
    ij, inside = Grid.ego(bev, scene.start).cell_of(xy[owner >= 0], local=True)
    assert inside.all() and (occ[ij[:, 0], ij[:, 1]] >= 0.5).mean() > 0.95
    # an obstacle needs min_hits rays to count as seen: past its own hits, it is unseen
    many = int(np.bincount(owner[owner >= 0]).max()) + 1
    g_strict = cell_groups(scene, occ, xy, owner, bev, mask, min_hits=many)
    assert not g_strict["hidden"].any() and g_strict["unseen"].sum() > g["unseen"].sum()
