"""A coarse kinematic lattice distance: the cost of reaching (x, y, yaw) from one pose.

The grid distance of :mod:`multipark.expert.heuristic` knows obstacles but not headings, and
the Reeds–Shepp cost knows headings but not obstacles; neither sees that turning round in a
narrow aisle takes several gear shifts. This lattice sees both, coarsely: states are cells
(``resolution``) × ``headings`` × the gear last driven; edges are a straight move and two
arcs (one heading step, at the search radius) in each gear, with the profile's reverse,
steering and gear-shift costs; a state is blocked when the footprint at the cell centre
overlaps an obstacle by more than ``slack`` (the true path passes near, not through, cell
centres, so the lattice errs on the optimistic side). One Dijkstra from the source pose
gives the cost to every state.

The lattice covers the box around the source and the points of interest (grown by
``margin``), not the whole scene. Its cells and heading bins are aligned to the first point of
interest's pose when one is given (``align``): the goal of a search then sits exactly on a
state, not up to half a cell and half a bin away, which in a tight slot decides whether the
lattice reaches the goal at all. Near that pose (``near_radius``) the slack is larger
(``near_slack``): threading into a slot takes finer moves than the lattice has, and without
it the lattice would not see the slot as reachable.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from multipark.expert.clearance import ClearanceQuery
from multipark.expert.costs import CostProfile


class LatticeDistance:
    """Dijkstra costs over a coarse (cell, heading, gear) lattice from a source pose."""

    def __init__(self, checker: ClearanceQuery, source, points, bounds, radius: float,
                 profile: CostProfile = CostProfile(), resolution: float = 1.0, headings: int = 16,
                 straight: float = 2.0, margin: float = 8.0, slack: float = 0.4, to_source: bool = False,
                 align=None, near_slack: float = 0.8, near_radius: float = 4.0):
        """
        Args:
            checker: the scene's clearance query.
            source: ``(3,)`` pose the costs are measured from (driving away from it).
            points: ``(K, 2)`` points the lattice must cover (e.g. the goals).
            bounds: ``[xmin, ymin, xmax, ymax]`` of the scene (the lattice stays inside).
            radius: turning radius of the arcs [m].
            profile: reverse, steering and gear-shift weights.
            resolution: cell side [m].
            headings: heading bins per turn.
            straight: length of the straight move [m].
            margin: growth of the box around ``source`` and ``points`` [m].
            slack: overlap [m] a state's footprint may have with obstacles and still be free.
            to_source: measure the cost of driving *to* ``source`` instead of away from it.
            align: ``(3,)`` pose put exactly on a state (cell centre and heading bin), or ``None``.
            near_slack: the slack within ``near_radius`` [m] of ``align``.
        """
        source = np.asarray(source, dtype=float)
        pts = np.vstack([source[None, :2], np.asarray(points, dtype=float).reshape(-1, 2)])
        lo = np.maximum(pts.min(axis=0) - margin, np.asarray(bounds[:2], dtype=float))
        hi = np.minimum(pts.max(axis=0) + margin, np.asarray(bounds[2:], dtype=float))
        self.resolution = float(resolution)
        self.headings = int(headings)
        self.yaw0 = 0.0
        if align is not None:
            a = np.asarray(align, dtype=float)
            lo = lo - np.mod(lo - (a[:2] - 0.5 * resolution), resolution)
            self.yaw0 = float(a[2])
        self.origin = lo
        nx = max(int(np.ceil((hi[0] - lo[0]) / resolution)), 1)
        ny = max(int(np.ceil((hi[1] - lo[1]) / resolution)), 1)
        self.shape = (ny, nx)
        self.align = None if align is None else np.asarray(align, dtype=float)
        self.near = (near_slack, near_radius)
        self.cost = self._solve(checker, source, radius, profile, straight, slack, to_source)  # (ny, nx, H, 2)

    def _state_index(self, i, j, h, gi):
        ny, nx = self.shape
        return ((np.asarray(i) * nx + np.asarray(j)) * self.headings + np.asarray(h)) * 2 + np.asarray(gi)

    def _solve(self, checker: ClearanceQuery, source: np.ndarray, radius: float, profile: CostProfile,
               straight: float, slack: float, to_source: bool) -> np.ndarray:
        ny, nx = self.shape
        nh = self.headings
        r = self.resolution
        jj, ii, hh = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nh), indexing="xy")
        # meshgrid 'xy' with three inputs gives arrays of shape (ny, nx, nh)
        theta = self.yaw0 + hh * (2.0 * np.pi / nh)
        poses = np.stack([self.origin[0] + (jj + 0.5) * r, self.origin[1] + (ii + 0.5) * r, theta], axis=-1)
        allowed = np.full((ny, nx, nh), slack)
        if self.align is not None:
            near = np.hypot(poses[..., 0] - self.align[0], poses[..., 1] - self.align[1]) < self.near[1]
            allowed[near] = max(slack, self.near[0])
        free = checker.clearance(poses.reshape(-1, 3)).reshape(ny, nx, nh) >= -allowed
        si, sj, sh = self._cell_of(source)
        free[si, sj, sh] = True
        dth = 2.0 * np.pi / nh
        arc = radius * dth
        moves = [(straight, 0.0)] + [(arc, s * dth) for s in (1.0, -1.0)]  # (length, heading change)
        rows, cols, vals = [], [], []
        for gear in (1, -1):
            for length, turn in moves:
                # displacement of the move for every heading bin (rear axle, exact arc)
                if turn == 0.0:
                    dx, dy = gear * length * np.cos(theta), gear * length * np.sin(theta)
                else:
                    chord = 2.0 * radius * np.sin(0.5 * dth)
                    mid = theta + 0.5 * gear * turn
                    dx, dy = gear * chord * np.cos(mid), gear * chord * np.sin(mid)
                di = np.rint(dy / r).astype(int)
                dj = np.rint(dx / r).astype(int)
                dh = int(round(gear * turn / dth))
                ti, tj, th = ii + di, jj + dj, (hh + dh) % nh
                ok = free & (ti >= 0) & (ti < ny) & (tj >= 0) & (tj < nx)
                ok[ok] = free[ti[ok], tj[ok], th[ok]]
                step = length * ((profile.reverse_weight if gear < 0 else 1.0) + (profile.steer if turn else 0.0))
                gi_to = 0 if gear > 0 else 1
                for gi_from in (0, 1):
                    c = step + (profile.gear_switch if gi_from != gi_to else 0.0)
                    rows.append(self._state_index(ii[ok], jj[ok], hh[ok], gi_from))
                    cols.append(self._state_index(ti[ok], tj[ok], th[ok], gi_to))
                    vals.append(np.full(int(ok.sum()), c))
        n = ny * nx * nh * 2
        graph = csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
        src = [int(self._state_index(si, sj, sh, 0)), int(self._state_index(si, sj, sh, 1))]
        if to_source:  # reversed edges; a state's gear is then the gear driven *after* it
            graph = graph.T.tocsr()
        dist = dijkstra(graph, directed=True, indices=src, min_only=True)
        return dist.reshape(ny, nx, nh, 2)

    def _cell_of(self, poses) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = np.asarray(poses, dtype=float)
        ny, nx = self.shape
        j = np.clip(np.floor((p[..., 0] - self.origin[0]) / self.resolution).astype(int), 0, nx - 1)
        i = np.clip(np.floor((p[..., 1] - self.origin[1]) / self.resolution).astype(int), 0, ny - 1)
        h = np.rint((p[..., 2] - self.yaw0) / (2.0 * np.pi / self.headings)).astype(int) % self.headings
        return i, j, h

    def __call__(self, poses) -> np.ndarray:
        """Cost between the source and each pose ``(N, 3)`` (either gear) → ``(N,)``; ``inf`` if unreached.

        A pose off the lattice takes its nearest cell.
        """
        i, j, h = self._cell_of(poses)
        return self.cost[i, j, h].min(axis=-1)
