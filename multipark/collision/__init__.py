"""Collision checking: the exact shapely check (metrics) and the fast grid check (planners)."""

from multipark.collision.exact import ExactCollisionChecker
from multipark.collision.grid import GridCollisionChecker, footprint_cover

__all__ = ["ExactCollisionChecker", "GridCollisionChecker", "footprint_cover"]
