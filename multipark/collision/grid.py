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
