"""Validity of a scene as a planning problem; the generator checks every scene it emits with it.

A scene is valid when

- no obstacle intersects the target slot polygon, nor the parked target footprint
  (the vehicle's footprint at ``target.pose``);
- the parked target footprint lies inside the target slot;
- a slot listed with the target's corners is not marked occupied;
- no obstacle intersects the start footprint;
- every target corner lies inside the BEV extent in the ego frame of the start pose;
- every polygon (target slot, slots, obstacles) lies inside ``bounds``, and so do the start pose
  and the start footprint.

Touching counts as intersecting. Geometry is exact (shapely), up to ``tolerance`` for the
containment tests, which absorbs the 1e-5 rounding of scene files.
"""

from __future__ import annotations

import numpy as np
import shapely

from multipark.bev.config import BEVConfig
from multipark.geometry.se2 import to_frame
from multipark.scenes.model import Scene


def _polygons(rings: list[np.ndarray]) -> np.ndarray:
    """Shapely polygons from ``(K_i, 2)`` rings; vectorised when all ``K_i`` agree."""
    if not rings:
        return np.array([], dtype=object)
    if len({len(r) for r in rings}) == 1:
        return shapely.polygons(np.stack(rings))
    return np.array([shapely.Polygon(r) for r in rings], dtype=object)


def _outside_box(points: np.ndarray, box: np.ndarray, tolerance: float) -> bool:
    """Whether any of ``points (..., 2)`` leaves ``box = [xmin, ymin, xmax, ymax]``."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    return bool(np.any(p < box[:2] - tolerance) or np.any(p > box[2:] + tolerance))


def _rings_outside_box(rings: list[np.ndarray], box: np.ndarray, tolerance: float) -> np.ndarray:
    """Indices of the ``(K_i, 2)`` rings with a vertex outside ``box``, in one vectorised test."""
    if not rings:
        return np.zeros(0, dtype=int)
    p = np.concatenate(rings)
    bad = np.any((p < box[:2] - tolerance) | (p > box[2:] + tolerance), axis=1)
    owner = np.repeat(np.arange(len(rings)), [len(r) for r in rings])
    return np.unique(owner[bad])


def _matching(rings: list[np.ndarray], ring: np.ndarray, atol: float) -> np.ndarray:
    """Indices of the rings equal to ``ring`` (same vertices in the same order, up to ``atol``)."""
    same = [i for i, r in enumerate(rings) if r.shape == ring.shape]
    if not same:
        return np.zeros(0, dtype=int)
    stacked = np.stack([rings[i] for i in same])
    return np.asarray(same)[np.all(np.abs(stacked - ring) <= atol, axis=(1, 2))]


def scene_problems(scene: Scene, bev: BEVConfig = BEVConfig(), tolerance: float = 1e-6) -> list[str]:
    """Everything that makes ``scene`` an invalid planning problem.

    Args:
        scene: the scene (world frame).
        bev: the BEV extent the target must lie in, in the start's ego frame.
        tolerance: slack of the containment tests [m].

    Returns:
        One line per problem; empty when the scene is valid.
    """
    problems: list[str] = []
    v = scene.vehicle
    slot = shapely.Polygon(scene.target.corners)
    parked = shapely.Polygon(v.footprint(scene.target.pose))
    start = shapely.Polygon(v.footprint(scene.start))
    if not slot.is_valid:
        problems.append("target slot polygon is not a valid polygon")
        slot = slot.buffer(0)

    obstacles = _polygons([o.polygon for o in scene.obstacles])
    if len(obstacles):
        for name, geom in (("the target slot", slot), ("the parked target footprint", parked),
                           ("the start footprint", start)):
            for i in np.flatnonzero(shapely.intersects(obstacles, geom)):
                problems.append(f"obstacle {i} ({scene.obstacles[i].kind}) intersects {name}")

    if not parked.within(slot.buffer(tolerance)):
        problems.append(f"the parked target footprint is not inside the target slot "
                        f"(cover {parked.intersection(slot).area / parked.area:.3f})")

    for i in _matching([s.corners for s in scene.slots], scene.target.corners, 1e-4):
        if scene.slots[i].occupied:
            problems.append(f"slot {i} is the target slot but is marked occupied")

    ego = to_frame(scene.start, scene.target.corners)
    outside = np.flatnonzero(~bev.contains(ego, margin=-tolerance))
    for k in outside:
        problems.append(f"target corner {k} at ego ({ego[k, 0]:.2f}, {ego[k, 1]:.2f}) is outside the BEV "
                        f"extent x [{bev.x_min:g}, {bev.x_max:g}], y [{bev.y_min:g}, {bev.y_max:g}]")

    box = np.asarray(scene.bounds, dtype=float)
    if _outside_box(scene.target.corners, box, tolerance):
        problems.append("the target slot leaves the bounds")
    for i in _rings_outside_box([s.corners for s in scene.slots], box, tolerance):
        problems.append(f"slot {i} leaves the bounds")
    for i in _rings_outside_box([o.polygon for o in scene.obstacles], box, tolerance):
        problems.append(f"obstacle {i} ({scene.obstacles[i].kind}) leaves the bounds")
    if _outside_box(scene.start[:2], box, tolerance):
        problems.append("the start pose is outside the bounds")
    elif _outside_box(v.footprint(scene.start), box, tolerance):
        problems.append("the start footprint leaves the bounds")
    return problems
