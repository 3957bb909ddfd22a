"""The search heuristic: max(Reeds–Shepp length, obstacle-aware 2-D grid distance).

The grid distance is a Dijkstra wavefront from the search's target point over an
8-connected coarse grid of the rear-axle position. A cell is *free* when its centre is
farther than about half the vehicle width from every obstacle and from the scene bounds
(the rear axle sits mid-width, so it can never come closer). Blocked cells are not walls but
expensive (``blocked_factor`` times their length): the distance stays finite everywhere, so
a pose whose axle cell is blocked by the coarse raster (deep in a tight slot) still gets an
informative value, and a narrow passage that the raster closes is only penalised.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from multipark.bev.grid import Grid
from multipark.expert.costs import CostProfile
from multipark.expert.reeds_shepp import rs_cost
from multipark.scenes.model import Scene

_NEIGHBOURS = ((0, 1, 1.0), (1, 0, 1.0), (1, 1, np.sqrt(2.0)), (1, -1, np.sqrt(2.0)))


class GridDistance:
    """Obstacle-aware distance [m] of the rear-axle position to one target point."""

    def __init__(self, scene: Scene, target_xy, resolution: float = 0.3,
                 inflation: float | None = None, blocked_factor: float = 20.0):
        """
        Args:
            scene: obstacles and bounds.
            target_xy: ``(2,)`` world point the distance is measured to.
            resolution: cell side [m].
            inflation: clearance a free cell centre keeps from obstacles [m]; default half the
                vehicle width less a cell's half-diagonal (never over-estimates).
            blocked_factor: cost multiplier of a step into or out of a blocked cell.
        """
        if inflation is None:
            inflation = max(0.5 * scene.vehicle.width - 0.71 * resolution, 0.0)
        self.grid = Grid.world(scene.bounds, resolution)
        centres = self.grid.world_centres()  # (H, W, 2)
        self.free = self._free_cells(scene, centres, inflation)
        self.distance = self._wavefront(np.asarray(target_xy, dtype=float), blocked_factor)

    @staticmethod
    def _free_cells(scene: Scene, centres: np.ndarray, inflation: float) -> np.ndarray:
        """``(H, W)`` bool: cell centres at least ``inflation`` from obstacles and bounds."""
        x, y = centres[..., 0], centres[..., 1]
        xmin, ymin, xmax, ymax = np.asarray(scene.bounds, dtype=float)
        free = (x > xmin + inflation) & (x < xmax - inflation) & (y > ymin + inflation) & (y < ymax - inflation)
        polys = [shapely.Polygon(p) for p in scene.obstacle_polygons()]
        polys = [p if p.is_valid else shapely.make_valid(p) for p in polys]
        if polys:
            grown = shapely.union_all(polys).buffer(inflation, quad_segs=4)
            shapely.prepare(grown)
            free &= ~shapely.contains_xy(grown, x, y)
        return free

    def _wavefront(self, target: np.ndarray, blocked_factor: float) -> np.ndarray:
        """``(H, W)`` Dijkstra distances [m] from the cell holding ``target``."""
        h, w = self.free.shape
        idx = np.arange(h * w).reshape(h, w)
        penalty = np.where(self.free, 1.0, blocked_factor)
        rows, cols, vals = [], [], []
        for di, dj, length in _NEIGHBOURS:
            i0, i1 = max(0, -di), h - max(0, di)
            j0, j1 = max(0, -dj), w - max(0, dj)
            a = idx[i0:i1, j0:j1].ravel()
            b = idx[i0 + di:i1 + di, j0 + dj:j1 + dj].ravel()
            cost = length * self.grid.resolution * np.maximum(penalty.ravel()[a], penalty.ravel()[b])
            rows += [a, b]
            cols += [b, a]
            vals += [cost, cost]
        graph = csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(h * w, h * w))
        cell, _ = self.grid.cell_of(target)
        dist = dijkstra(graph, directed=True, indices=int(idx[cell[0], cell[1]]))
        return dist.reshape(h, w)

    def __call__(self, xy) -> np.ndarray:
        """Distance of each point ``(N, 2)`` → ``(N,)`` [m] (points off the grid: nearest cell)."""
        cell, _ = self.grid.cell_of(np.asarray(xy, dtype=float))
        return self.distance[cell[..., 0], cell[..., 1]]


class Heuristic:
    """``h(p) = max(RS(p, target), grid(p)[, lattice(p)])`` for poses ``p``, at the search's radius.

    ``RS`` is the cheapest Reeds–Shepp word under the profile's reverse, gear-shift and
    steering weights (:func:`~multipark.expert.reeds_shepp.rs_cost`), not only the shortest
    one: a pose that needs a cusp to reach the target looks as far as it is. The words drive
    from ``p`` to the target, or from the target to ``p`` when ``from_target`` (a tree grown
    backward from the goal estimates the drive from the start to its nodes).
    """

    def __init__(self, target_pose, radius: float, grid: GridDistance, profile: CostProfile = CostProfile(),
                 lattice: Callable[[np.ndarray], np.ndarray] | None = None, from_target: bool = False):
        """
        Args:
            target_pose: ``(3,)`` pose the search must connect to.
            radius: turning radius of the search [m] (its curvature is full steering).
            grid: wavefront to ``target_pose``'s position.
            profile: the cost weights of the search.
            lattice: optional third term, a pose cost ``(N, 3) → (N,)`` (e.g.
                :class:`~multipark.expert.lattice.LatticeDistance`); ``inf`` values are ignored.
            from_target: whether the drive goes from the target to the poses.
        """
        self.target = np.asarray(target_pose, dtype=float)
        self.radius = float(radius)
        self.grid = grid
        self.profile = profile
        self.lattice = lattice
        self.from_target = from_target

    def __call__(self, poses) -> np.ndarray:
        """``(N, 3)`` poses → ``(N,)`` heuristic values [m]."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        p = self.profile
        a, b = (self.target, poses) if self.from_target else (poses, self.target)
        h = np.maximum(rs_cost(a, b, self.radius, p.reverse_weight, p.gear_switch, p.steer), self.grid(poses[:, :2]))
        if self.lattice is not None:
            lat = self.lattice(poses)
            h = np.where(np.isfinite(lat), np.maximum(h, lat), h)
        return h
