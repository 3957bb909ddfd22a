"""The planner's fast collision check: a world-frame ESDF queried at a disc cover of the footprint.

Construction, once per scene: the obstacle polygons are rasterised over ``scene.bounds``
(padded) on a world grid (:meth:`multipark.bev.grid.Grid.world`, layout ``"xy"``: row = y
ascending, column = x ascending). The raster is conservative
(:func:`multipark.bev.raster.touch_polygons`: centre fill, one-cell outlines, vertex cells), so
obstacles thinner or smaller than a cell still leave a trace; its signed distance field
(ESDF, metres, positive in free space) follows :func:`multipark.bev.raster.signed_distance`.

Query, vectorised over all poses at once: the footprint rectangle is covered by discs
(:func:`footprint_cover`): a disc centred at a body-frame sample ``p`` of depth ``δ_p`` (its
distance to the footprint's edge) has radius ``δ_p + reach``, and the discs together cover
the whole footprint. With ``E`` the bilinearly interpolated ESDF,

    clearance(pose) = min_p ( E(pose ∘ p) - δ_p )

estimates the distance from the footprint to the nearest obstacle (negative when they
overlap). An obstacle point inside the footprint lies in some disc, so ``E - δ_p`` there is at
most ``reach`` plus the raster error; a pose therefore *collides* when

    clearance < margin + tolerance        (tolerance defaults to half a cell, reach to 1/4 cell)

which never misses a collision deeper than one cell (a pillar wholly inside the footprint
included; the raster under-estimates distances by up to about one cell, so in tests even
touching contacts are caught) and raises false alarms only when the exact clearance is below
about 1.5 cells plus ``margin``. With ``out_of_bounds_is_collision`` a pose whose footprint leaves
``scene.bounds`` collides as well (checked exactly on the footprint corners), and
``clearance`` is also capped by the footprint's distance to the bounds.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import distance_transform_edt

from multipark.bev.grid import Grid
from multipark.bev.raster import bilinear_pixels, signed_distance, touch_polygons
from multipark.scenes.model import Scene
from multipark.vehicle import Vehicle


def footprint_cover(vehicle: Vehicle, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame discs that cover the vehicle's footprint rectangle.

    Disc ``k`` is centred at ``points[k]`` with radius ``depth[k] + reach``, where
    ``depth[k]`` is the centre's distance to the footprint's edge. The centres lie on the
    rectangle's medial axis: a spine along its long axis (spaced so that neighbouring discs
    meet on the long sides) and, towards each corner, a diagonal run whose discs shrink
    geometrically until the last one holds the corner.

    Args:
        vehicle: the footprint's owner (``vehicle.body_outline()``, rear-axle frame).
        reach: how far [m] a disc may bulge past the footprint's edge, > 0.

    Returns:
        ``points`` ``(S, 2)`` and ``depth`` ``(S,)``, both in metres.
    """
    if reach <= 0.0:
        raise ValueError(f"cover reach must be positive, got {reach}")
    outline = vehicle.body_outline()
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    long_axis = int(np.argmax(half))
    m = float(half[1 - long_axis])  # half of the short side: the spine's depth
    rho = 0.95 * reach  # keep a little slack against rounding
    # Spine: neighbouring discs of radius m + rho, centres at depth m, cover the long sides
    # when spaced at most 2 sqrt((m + rho)^2 - m^2).
    span = float(half[long_axis]) - m
    gap = 2.0 * np.sqrt(2.0 * m * rho + rho * rho)
    n = int(np.ceil(2.0 * span / gap - 1e-9)) + 1 if span > 0.0 else 1
    along = np.linspace(-span, span, n)
    spine = np.zeros((n, 2))
    spine[:, long_axis] = along
    points, depth = [spine + centre], [np.full(n, m)]
    # Diagonals: a centre at depth t covers the corner region down to depth
    # t - sqrt(2 t rho + rho^2); the run ends once a disc holds the corner, t <= rho (1 + sqrt 2).
    ts = []
    t = m
    while t > rho * (1.0 + np.sqrt(2.0)):
        t = t - np.sqrt(2.0 * t * rho + rho * rho)
        ts.append(t)
    ts = np.asarray(ts)
    for sx in (-1.0, 1.0):
        for sy in (-1.0, 1.0):
            sign = np.array([sx, sy])
            points.append(centre + sign * (half[None, :] - ts[:, None]))
            depth.append(ts)
    return np.concatenate(points), np.concatenate(depth)


DISC_SLACK = 1e-6  # [m] by which the distance pre-test of CellFootprintChecker must clear a pose


def centre_distance(occupied: np.ndarray, resolution: float, outside: np.ndarray | None = None) -> np.ndarray:
    """``(H, W)`` distance [m] from each cell centre to the nearest occupied cell's centre (0 on occupied cells).

    Without any occupied cell, infinite everywhere. ``outside``: ``distance_transform_edt(~occupied)``
    (cells) when the caller has it.
    """
    occ = np.asarray(occupied).astype(bool)
    if not occ.any():
        return np.full(occ.shape, np.inf)
    return (distance_transform_edt(~occ) if outside is None else outside) * float(resolution)


def centre_fill_reach(resolution: float) -> float:
    """How far [m] an obstacle may reach past its occupied cells on a centre-filled raster.

    A centre fill (:func:`multipark.bev.raster.fill_polygons`, the OCC raster of the model's
    input) marks a cell when its *centre* lies inside an obstacle, so a partly covered cell may
    stay free and the obstacle overhangs its occupied squares. For a half-plane with unit normal
    ``n``, every point deeper than ``g = (r/2)(|n_x| + |n_y|)`` lies in a cell whose centre is
    inside, hence in an occupied square: along an edge the overhang is at most ``g ≤ r·√2/2``;
    at a right-angled corner the two offsets meet at ``√2·g ≤ r`` from the apex (reached when the
    edges run at 45° to the raster). So every point of a convex obstacle with corners of at
    least 90° and at least ``r·√2`` across lies within one cell side ``r`` of an occupied square.
    Thinner obstacles may leave no occupied cell at all; no margin on the raster recovers them.
    """
    return float(resolution)


class CellFootprintChecker:
    """Exact test of the footprint, grown by a margin, against the occupied cells as whole squares.

    A pose *hits* when the footprint rectangle grown by ``margin`` on every side intersects
    (touching included) the square of an occupied cell: the separating-axis test of the two
    rectangles, solved row by row of the raster for the range of columns whose squares meet
    the grown footprint, and answered by a per-row prefix sum of the occupancy. Vectorised over
    poses × rows; exact up to floating-point rounding. Cells off the raster count as free.

    With ``block > 1`` the same test runs first on blocks of ``block × block`` cells (a block is
    occupied when any of its cells is), which needs fewer rows per pose; only the poses that meet
    an occupied block are tested cell by cell. A pose that misses every occupied block misses
    every occupied cell, so the answer is the same, faster where most poses are far from obstacles.

    With ``discs > 0`` a cheaper test runs before that: the grown footprint is covered by
    ``discs`` equal discs along its long axis (each the circumcircle of its share of the
    rectangle, radius ``ρ``), and a pose misses every occupied square when each disc centre
    ``c`` is farther than ``ρ`` from them. That distance is bounded below by the raster's
    distance field ``D`` (from each cell centre to the nearest occupied cell's centre) at the
    cell centre ``p`` nearest to ``c``: ``|c − S| ≥ D(p) − r·√2/2 − |c − p|`` for every occupied
    square ``S`` (``r`` the cell side; ``r·√2/2`` from a centre to its square's corners). Only
    the poses this bound does not clear, by a margin of :data:`DISC_SLACK`, go on to the tests
    above, so the answer is again the same. The same look-up bounds the distance from above,
    ``D(p) + |c − p|``: below the radius of the largest disc about ``c`` inside the footprint, an
    occupied centre lies inside it, a sure hit (:meth:`any_hits` uses it to skip the exact test
    of the other poses of a group that already hits).
    """

    def __init__(self, occupied: np.ndarray, grid: Grid, vehicle: Vehicle, margin: float = 0.0,
                 block: int = 1, discs: int = 0, distance: np.ndarray | None = None):
        """
        Args:
            occupied: ``(H, W)`` bool occupancy on ``grid``.
            grid: the raster's geometry (either layout); poses are given in its frame.
            vehicle: whose footprint is checked.
            margin: how far [m] the footprint is grown on every side, >= 0.
            block: cells per side of the coarse pre-test's blocks; 1: none.
            discs: discs of the distance pre-test's footprint cover; 0: none.
            distance: ``(H, W)`` the distance field ``D`` [m] of that pre-test
                (:func:`centre_distance`) when the caller has it; computed otherwise.
        """
        occ = np.asarray(occupied).astype(bool)
        if tuple(occ.shape) != grid.shape:
            raise ValueError(f"occupancy is {tuple(occ.shape)}, the grid gives {grid.shape}")
        if margin < 0.0:
            raise ValueError(f"footprint margin must be non-negative, got {margin}")
        self.grid, self.margin = grid, float(margin)
        self.shape = occ.shape
        self.any = bool(occ.any())
        h, w = occ.shape
        self._prefix = np.zeros((h, w + 1), dtype=np.int32)  # [i, j]: occupied cells of row i left of column j
        np.cumsum(occ, axis=1, out=self._prefix[:, 1:])
        outline = vehicle.body_outline()
        lo, hi = outline.min(axis=0), outline.max(axis=0)
        self._centre = 0.5 * (lo + hi)  # body frame
        self._half = (0.5 * (hi - lo) + self.margin) / grid.resolution  # [cells]
        a, _ = grid._affine()
        self._to_pixel = np.linalg.inv(a) * grid.resolution  # grid-frame direction -> pixel direction (orthonormal)
        radius = float(np.hypot(*self._half)) + 0.5
        self._rows = np.arange(-int(np.ceil(radius)), int(np.ceil(radius)) + 1)  # row offsets that may meet
        self._coarse = None
        if block > 1 and self.any:
            h, w = occ.shape
            hb, wb = -(-h // block), -(-w // block)
            padded = np.zeros((hb * block, wb * block), dtype=bool)  # cell [0, 0] keeps its place
            padded[:h, :w] = occ
            blocks = padded.reshape(hb, block, wb, block).any(axis=(1, 3))
            side = block * grid.resolution
            if grid.layout == "bev":  # rows from x_max down, columns from y_max down
                coarse = Grid(grid.frame, grid.x_max - hb * side, grid.x_max, grid.y_max - wb * side, grid.y_max,
                              side, "bev")
            else:  # rows from y_min up, columns from x_min up
                coarse = Grid(grid.frame, grid.x_min, grid.x_min + wb * side, grid.y_min, grid.y_min + hb * side,
                              side, "xy")
            self._coarse = CellFootprintChecker(blocks, coarse, vehicle, margin)
        self._discs = None  # the distance pre-test: body-frame disc centres (k, 2), clear and sure-hit bounds, D
        if discs > 0 and self.any:
            half = self._half * grid.resolution  # [m]
            axis = int(np.argmax(half))
            t = half[axis] * ((2.0 * np.arange(discs) + 1.0) / discs - 1.0)
            centres = np.tile(self._centre, (discs, 1))
            centres[:, axis] += t
            radius = float(np.hypot(half[axis] / discs, half[1 - axis]))
            dist = centre_distance(occ, grid.resolution) if distance is None else np.asarray(distance, dtype=float)
            if dist.shape != occ.shape:
                raise ValueError(f"centre distance is {dist.shape}, the occupancy {occ.shape}")
            # clear when D(p) - |c - p| > this: the radius, a centre's reach to its square's corners, the slack
            reach = radius + grid.resolution * np.sqrt(0.5) + DISC_SLACK
            # a sure hit when D(p) + |c - p| < this: the largest disc about c inside the footprint, less the slack
            inner = np.minimum(half[1 - axis], half[axis] - np.abs(t)) - DISC_SLACK
            self._discs = (centres, reach, inner, dist)

    def hits(self, poses) -> np.ndarray:
        """Whether the grown footprint at each grid-frame pose meets an occupied cell.

        Args:
            poses: ``(N, 3)`` (or ``(..., 3)``) rear-axle poses in the grid frame.

        Returns:
            ``(N,)`` (or ``(...)``) bool.
        """
        p = np.asarray(poses, dtype=float)
        shape = p.shape[:-1]
        p = p.reshape(-1, 3)
        if not self.any or len(p) == 0:
            return np.zeros(shape, dtype=bool)
        out = np.zeros(len(p), dtype=bool)
        near = np.arange(len(p)) if self._discs is None else np.flatnonzero(self._disc_tests(p)[0])
        if self._coarse is not None:
            near = near[self._coarse._hits(p[near])]
        out[near] = self._hits(p[near])
        return out.reshape(shape)

    def any_hits(self, poses: np.ndarray, group: np.ndarray, n: int) -> np.ndarray:
        """Whether any pose of each of ``n`` groups hits: :meth:`hits`, reduced per group.

        With the distance pre-test, a pose whose nearest occupied cell centre is surely inside
        the footprint (an inner disc's radius past the distance field's upper bound
        ``D(p) + |c − p|``) hits for certain; the other poses of its group need no exact test.

        Args:
            poses: ``(N, 3)`` grid-frame poses.
            group: ``(N,)`` the group of each pose, in ``[0, n)``.

        Returns:
            ``(n,)`` bool.
        """
        p = np.asarray(poses, dtype=float).reshape(-1, 3)
        group = np.asarray(group, dtype=np.int64).reshape(-1)
        out = np.zeros(n, dtype=bool)
        if not self.any or len(p) == 0:
            return out
        if self._discs is None:
            out[group[self.hits(p)]] = True
            return out
        near, sure = self._disc_tests(p)
        out[group[sure]] = True
        near = np.flatnonzero(near & ~out[group])
        if self._coarse is not None:
            near = near[self._coarse._hits(p[near])]
        out[group[near[self._hits(p[near])]]] = True
        return out

    def _disc_tests(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The distance pre-test at ``(N, 3)`` poses: ``(N,)`` not cleared, ``(N,)`` a sure hit (:meth:`any_hits`)."""
        centres, reach, inner, dist = self._discs
        c, s = np.cos(p[:, 2:3]), np.sin(p[:, 2:3])
        x = p[:, 0:1] + c * centres[:, 0] - s * centres[:, 1]  # (N, k)
        y = p[:, 1:2] + s * centres[:, 0] + c * centres[:, 1]
        ij = self.grid.local_to_pixel(np.stack([x, y], axis=-1))  # (N, k, 2)
        h, w = self.shape
        i = np.clip(np.round(ij[..., 0]), 0, h - 1)
        j = np.clip(np.round(ij[..., 1]), 0, w - 1)
        off = np.hypot(ij[..., 0] - i, ij[..., 1] - j) * self.grid.resolution
        d = dist[i.astype(np.int64), j.astype(np.int64)]
        return ~(d - off > reach).all(axis=1), (d + off < inner).any(axis=1)

    def _hits(self, p: np.ndarray) -> np.ndarray:
        """:meth:`hits` of ``(N, 3)`` poses on this raster alone."""
        if len(p) == 0:
            return np.zeros(0, dtype=bool)
        c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
        centre = p[:, :2] + np.stack([c * self._centre[0] - s * self._centre[1],
                                      s * self._centre[0] + c * self._centre[1]], axis=-1)
        ci = self.grid.local_to_pixel(centre)  # (N, 2) pixel coordinates of the rectangle's centre
        u = np.stack([c, s], axis=-1) @ self._to_pixel.T  # (N, 2) long axis in pixel axes
        v = np.stack([-s, c], axis=-1) @ self._to_pixel.T  # short axis
        a, b = self._half
        ei = 0.5 + a * np.abs(u[:, 0]) + b * np.abs(v[:, 0])  # half extent along rows, squares included
        ej = 0.5 + a * np.abs(u[:, 1]) + b * np.abs(v[:, 1])
        au = a + 0.5 * (np.abs(u[:, 0]) + np.abs(u[:, 1]))  # slab half widths, squares included
        bv = b + 0.5 * (np.abs(v[:, 0]) + np.abs(v[:, 1]))
        row = np.round(ci[:, 0:1]) + self._rows  # (N, R) candidate rows
        di = row - ci[:, 0:1]
        ok = np.abs(di) <= ei[:, None]
        lo = np.broadcast_to(ci[:, 1:2] - ej[:, None], di.shape)
        hi = np.broadcast_to(ci[:, 1:2] + ej[:, None], di.shape)
        for axis, half in ((u, au), (v, bv)):
            # |axis_i * di + axis_j * dj| <= half, dj = column - centre column
            ki, kj = axis[:, 0:1], axis[:, 1:2]
            flat = np.abs(kj) < 1e-12
            with np.errstate(divide="ignore", invalid="ignore"):
                t0 = (-half[:, None] - ki * di) / kj
                t1 = (half[:, None] - ki * di) / kj
            inside = np.abs(ki * di) <= half[:, None]
            s0 = np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(t0, t1)) + ci[:, 1:2]
            s1 = np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(t0, t1)) + ci[:, 1:2]
            lo, hi = np.maximum(lo, s0), np.minimum(hi, s1)
        h, w = self.shape
        ok &= (row >= 0) & (row < h)
        j0 = np.clip(np.ceil(lo - 1e-9), 0, w).astype(np.int64)
        j1 = np.clip(np.floor(hi + 1e-9) + 1, 0, w).astype(np.int64)
        ok &= j1 > j0
        r = np.clip(row, 0, h - 1).astype(np.int64)
        flat_prefix = self._prefix.ravel()
        count = flat_prefix[r * (w + 1) + j1] - flat_prefix[r * (w + 1) + j0]
        return ((count > 0) & ok).any(axis=1)


class GridCollisionChecker:
    """Fast, conservative collision and clearance queries for one scene (module docstring)."""

    def __init__(self, scene: Scene, resolution: float = 0.1, margin: float = 0.0,
                 out_of_bounds_is_collision: bool = True, padding: float = 3.0,
                 vehicle: Vehicle | None = None, tolerance: float | None = None):
        """
        Args:
            scene: the scene whose obstacles and bounds are checked.
            resolution: ESDF cell side [m].
            margin: extra clearance [m] a pose needs to be collision-free.
            out_of_bounds_is_collision: whether leaving ``scene.bounds`` is a collision.
            padding: how far [m] the grid extends past ``scene.bounds``.
            vehicle: the footprint to check; defaults to ``scene.vehicle``.
            tolerance: slack [m] that absorbs the disc reach and the raster error; defaults
                to half a cell. Smaller values may miss shallow collisions.
        """
        self.vehicle = vehicle if vehicle is not None else scene.vehicle
        self.resolution = float(resolution)
        self.margin = float(margin)
        self.tolerance = 0.5 * self.resolution if tolerance is None else float(tolerance)
        self.out_of_bounds_is_collision = bool(out_of_bounds_is_collision)
        self.bounds = np.asarray(scene.bounds, dtype=float).reshape(4)
        self.grid = Grid.world(self.bounds + np.array([-padding, -padding, padding, padding]), self.resolution)
        self.occupancy = touch_polygons(self.grid, scene.obstacle_polygons())
        self.esdf = signed_distance(self.occupancy, self.resolution)
        self.samples, self.sample_depth = footprint_cover(self.vehicle, 0.25 * self.resolution)
        self._flat = self.esdf.astype(np.float64).ravel()  # the ESDF for the inlined bilinear lookup

    def distance(self, points) -> np.ndarray:
        """ESDF [m] at world points ``(..., 2)`` → ``(...)`` (border values past the grid)."""
        return bilinear_pixels(self.esdf, self.grid.local_to_pixel(points))

    def _clearances(self, poses) -> tuple[np.ndarray, np.ndarray | None]:
        """Obstacle clearance ``(N,)`` and, when bounds count, bounds clearance ``(N,)``.

        The ESDF lookup is :func:`~multipark.bev.raster.bilinear_pixels` inlined for the
        axis-aligned world grid (the search spends much of its time here).
        """
        p = np.asarray(poses, dtype=float).reshape(-1, 3)
        c, s = np.cos(p[:, 2:3]), np.sin(p[:, 2:3])
        bx, by = self.samples[:, 0], self.samples[:, 1]
        g = self.grid
        r, half = g.resolution, 0.5 * g.resolution
        h, w = self.esdf.shape
        # pixel coordinates of the footprint samples, (N, S): row along y, column along x
        fi = np.clip((p[:, 1:2] + s * bx + c * by - (g.y_min + half)) / r, 0.0, h - 1.0)
        fj = np.clip((p[:, 0:1] + c * bx - s * by - (g.x_min + half)) / r, 0.0, w - 1.0)
        i0 = np.minimum(fi.astype(np.int64), h - 2)
        j0 = np.minimum(fj.astype(np.int64), w - 2)
        fi -= i0
        fj -= j0
        k = i0 * w + j0
        v = self._flat
        a, b, cc, d = v[k], v[k + 1], v[k + w], v[k + w + 1]
        top = a + (b - a) * fj
        values = top + (cc + (d - cc) * fj - top) * fi
        obstacle = (values - self.sample_depth).min(axis=1)
        if not self.out_of_bounds_is_collision:
            return obstacle, None
        corners = self.vehicle.footprint(p)  # (N, 4, 2)
        xmin, ymin, xmax, ymax = self.bounds
        inside = np.minimum(np.minimum(corners[..., 0] - xmin, xmax - corners[..., 0]),
                            np.minimum(corners[..., 1] - ymin, ymax - corners[..., 1]))
        return obstacle, inside.min(axis=1)

    def clearance(self, poses) -> np.ndarray:
        """Estimated signed distance [m] from the footprint to the nearest obstacle.

        Args:
            poses: ``(N, 3)`` (or ``(..., 3)``) rear-axle world poses.

        Returns:
            ``(N,)`` (or ``(...)``): ``min_p (E(pose ∘ p) - δ_p)`` over the footprint cover,
            negative on overlap; capped by the distance to the bounds when leaving them is a
            collision.
        """
        shape = np.shape(poses)[:-1]
        obstacle, bounds = self._clearances(poses)
        out = obstacle if bounds is None else np.minimum(obstacle, bounds)
        return out.reshape(shape)

    def collides(self, poses) -> np.ndarray:
        """Whether each pose collides (conservatively, see the module docstring).

        Args:
            poses: ``(N, 3)`` (or ``(..., 3)``) rear-axle world poses.

        Returns:
            ``(N,)`` (or ``(...)``) bool.
        """
        shape = np.shape(poses)[:-1]
        obstacle, bounds = self._clearances(poses)
        hit = obstacle < self.margin + self.tolerance
        if bounds is not None:
            hit |= bounds < self.margin
        return hit.reshape(shape)
