"""Goal variants: other parked poses in the same target slot, for distinct expert solutions.

Besides the scene's target pose, a car may stop a little further forward or back in the slot,
and in a perpendicular slot (or an unmarked real one) it may park nose-in (the footprint turned
by π about its centre, so it covers the same rectangle). A variant is kept only when its footprint is free of
obstacles and covers the slot as well as the task's success needs (cover rate).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multipark.checks import cover_rate
from multipark.collision.exact import ExactCollisionChecker
from multipark.geometry.se2 import wrap_angle
from multipark.scenes.model import Scene


@dataclass(frozen=True)
class GoalVariant:
    """A parked pose the expert may plan to."""

    name: str  # "target", "forward", "backward", "head-in"
    pose: np.ndarray  # (3,) rear-axle pose


def goal_variants(scene: Scene, exact: ExactCollisionChecker, shift: float = 0.3, head_in: bool = True,
                  min_cover: float = 0.95) -> list[GoalVariant]:
    """The target pose and its free variants, target first.

    Args:
        scene: the scene (target pose, slot polygon, slot type, vehicle).
        exact: the scene's exact collision checker.
        shift: how far the forward/backward variants move along the parked heading [m].
        head_in: add the nose-in variant of a perpendicular slot (or of a slot of unknown type).
        min_cover: a variant's least cover rate of the target slot.

    Returns:
        ``[GoalVariant("target", ...), ...]`` — the target itself is always first, even when
        it collides (the caller reports that).
    """
    t = np.asarray(scene.target.pose, dtype=float)
    heading = np.array([np.cos(t[2]), np.sin(t[2])])
    out = [GoalVariant("target", t.copy())]
    cands = [GoalVariant("forward", np.array([*(t[:2] + shift * heading), t[2]])),
             GoalVariant("backward", np.array([*(t[:2] - shift * heading), t[2]]))]
    if head_in and scene.slot_type in ("perpendicular", "unknown"):
        c = 2.0 * scene.vehicle.center_offset
        cands.append(GoalVariant("head-in", np.array([*(t[:2] + c * heading), float(wrap_angle(t[2] + np.pi))])))
    for v in cands:
        if exact.collides(v.pose[None])[0]:
            continue
        if cover_rate(scene, v.pose) < min_cover:
            continue
        out.append(v)
    return out
