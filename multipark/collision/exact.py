"""Exact footprint-versus-polygon collision checking (shapely 2) and path densification.

This is the checker the metrics use (DESIGN.md §3): a pose collides when the vehicle's
footprint rectangle at that pose intersects (touching included) any obstacle polygon.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely import STRtree

from multipark.geometry.se2 import wrap_angle
from multipark.plan import Path
from multipark.scenes.model import Scene
from multipark.vehicle import Vehicle


def as_polygon(points: np.ndarray) -> shapely.Polygon:
    """A shapely polygon from ``(K, 2)`` corners, repaired when the ring is not valid."""
    poly = shapely.Polygon(np.asarray(points, dtype=float))
    return poly if poly.is_valid else shapely.make_valid(poly)


class ExactCollisionChecker:
    """Exact collision queries of a vehicle footprint against one scene's obstacles.

    The obstacle polygons sit in an STRtree; a batch of poses is answered with one
    vectorised tree query, without a Python loop over the poses.
    """

    def __init__(self, scene: Scene, vehicle: Vehicle | None = None):
        """
        Args:
            scene: the scene whose obstacles are checked.
            vehicle: the footprint to check; defaults to ``scene.vehicle``.
        """
        self.vehicle = vehicle if vehicle is not None else scene.vehicle
        self.obstacles = [as_polygon(p) for p in scene.obstacle_polygons()]
        self._tree = STRtree(self.obstacles)

    def footprints(self, poses: np.ndarray) -> np.ndarray:
        """Footprint polygons at ``poses``.

        Args:
            poses: ``(N, 3)`` rear-axle poses.

        Returns:
            ``(N,)`` object array of shapely polygons.
        """
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        return shapely.polygons(self.vehicle.footprint(poses))

    def colliding_obstacles(self, poses: np.ndarray) -> np.ndarray:
        """All (pose, obstacle) pairs in contact.

        Args:
            poses: ``(N, 3)`` rear-axle poses.

        Returns:
            ``(2, K)`` int array: row 0 the pose index, row 1 the obstacle index.
        """
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        if len(poses) == 0 or not self.obstacles:
            return np.zeros((2, 0), dtype=int)
        return self._tree.query(self.footprints(poses), predicate="intersects")

    def collides(self, poses: np.ndarray) -> np.ndarray:
        """Whether the footprint at each pose intersects any obstacle polygon.

        Args:
            poses: ``(N, 3)`` rear-axle poses.

        Returns:
            ``(N,)`` bool.
        """
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        hit = np.zeros(len(poses), dtype=bool)
        hit[self.colliding_obstacles(poses)[0]] = True
        return hit

    def path_collides(self, path: Path, step: float = 0.1) -> np.ndarray:
        """Collision flag of every pose of ``path`` densified to ``step`` (:func:`densify`).

        Returns:
            ``(M,)`` bool.
        """
        return self.collides(densify(path, step)[0])


def densify(path: Path, step: float = 0.1, max_yaw_step: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Interpolate a path so consecutive poses are at most ``step`` apart.

    Each waypoint interval is split into equal parts: positions linearly, yaw along the
    shortest angle. The original waypoints are kept; a joint between segments appears once
    and takes the earlier segment's gear (as :meth:`Path.poses` / :meth:`Path.gears`).
    An interval that turns in place is also split so that no yaw step exceeds
    ``max_yaw_step`` (never the case on a drivable path, where 0.1 m turn at most 0.03 rad).

    Args:
        path: the path.
        step: largest distance between consecutive poses [m].
        max_yaw_step: largest yaw change between consecutive poses [rad].

    Returns:
        ``(M, 3)`` poses and ``(M,)`` int gears.
    """
    pose_parts: list[np.ndarray] = []
    gear_parts: list[np.ndarray] = []
    for k, seg in enumerate(path.segments):
        dense = _densify_poses(np.asarray(seg.poses, dtype=float).reshape(-1, 3), step, max_yaw_step)
        if k > 0:
            dense = dense[1:]
        pose_parts.append(dense)
        gear_parts.append(np.full(len(dense), int(seg.gear), dtype=int))
    if not pose_parts:
        return np.zeros((0, 3)), np.zeros((0,), dtype=int)
    return np.concatenate(pose_parts, axis=0), np.concatenate(gear_parts)


def _densify_poses(poses: np.ndarray, step: float, max_yaw_step: float) -> np.ndarray:
    """``(N, 3)`` waypoints → ``(M, 3)`` poses at most ``step`` apart, waypoints included."""
    if len(poses) < 2:
        return poses.copy()
    dxy = np.diff(poses[:, :2], axis=0)  # (N-1, 2)
    dyaw = wrap_angle(np.diff(poses[:, 2]))  # (N-1,)
    dist = np.linalg.norm(dxy, axis=1)
    parts = np.maximum(np.ceil(dist / step - 1e-9), np.ceil(np.abs(dyaw) / max_yaw_step - 1e-9))
    parts = np.maximum(parts, 1).astype(int)  # (N-1,)
    idx = np.repeat(np.arange(len(parts)), parts)  # interval of each new pose
    first = np.cumsum(parts) - parts
    frac = (np.arange(parts.sum()) - first[idx]) / parts[idx]  # in [0, 1)
    out = np.empty((len(idx) + 1, 3))
    out[:-1, :2] = poses[idx, :2] + frac[:, None] * dxy[idx]
    out[:-1, 2] = poses[idx, 2] + frac * dyaw[idx]
    out[-1] = poses[-1]
    return out
