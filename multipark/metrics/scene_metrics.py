"""Per-scene metrics of one plan (DESIGN.md §3, the paper's §Benchmark and Metrics)."""

from __future__ import annotations

import numpy as np

from multipark.checks import cover_rate, path_problems
from multipark.collision.exact import ExactCollisionChecker, densify
from multipark.geometry.se2 import relative
from multipark.plan import Path, Plan
from multipark.scenes.model import Scene

DENSIFY_STEP = 0.1  # collision is checked on the path densified to this spacing [m]
SUCCESS_COVER = 0.9  # success needs a cover rate above this


def pose_offsets(final: np.ndarray, target: np.ndarray) -> tuple[float, float, float]:
    """Offsets of a final pose from the target pose, in the target pose's frame.

    Args:
        final: ``(3,)`` final rear-axle pose.
        target: ``(3,)`` target rear-axle pose.

    Returns:
        ``(long, lat, orie_deg)``: |Δx| [m], |Δy| [m], |wrap(ψ_final − ψ_target)| [deg].
    """
    d = relative(np.asarray(target, dtype=float), np.asarray(final, dtype=float))
    return float(abs(d[0])), float(abs(d[1])), float(np.degrees(abs(d[2])))


def score_plan(scene: Scene, plan: Plan | None) -> dict:
    """All per-scene metrics of ``plan`` for ``scene``.

    Args:
        scene: the scene.
        plan: the planner's answer, or ``None`` when it returned nothing for this scene.

    Returns:
        A JSON-ready dict: ``scene_id``, ``difficulty``, ``slot_type``, ``planned`` (a plan with
        ``ok`` and a path), ``success``, ``valid``, ``problems``, ``collision``,
        ``colliding_poses``, ``poses`` (densified to 0.1 m), ``long_offset``, ``lat_offset``
        [m], ``orie_offset_deg``, ``cover_rate``, ``gear_shifts``, ``path_length`` [m],
        ``time_ms`` and ``error``. Without a plan, offsets and path figures are ``None``,
        ``collision`` is false (and counts no poses) and ``success`` is false; so are they
        for a path with non-finite poses, which is planned but not valid.
    """
    path: Path | None = plan.path if plan is not None and plan.ok else None
    planned = path is not None and len(path.segments) > 0
    row: dict = {
        "scene_id": scene.id,
        "difficulty": scene.difficulty,
        "slot_type": scene.slot_type,
        "planned": planned,
        "success": False,
        "valid": False,
        "problems": [],
        "collision": False,
        "colliding_poses": 0,
        "poses": 0,
        "long_offset": None,
        "lat_offset": None,
        "orie_offset_deg": None,
        "cover_rate": None,
        "gear_shifts": None,
        "path_length": None,
        "time_ms": float(plan.time_ms) if plan is not None else None,
        "error": plan.error if plan is not None else None,
    }
    if not planned:
        if plan is not None and plan.ok:
            row["problems"] = ["path has no segments"]
        return row
    problems = path_problems(path, scene)
    row.update({"problems": problems, "gear_shifts": int(path.gear_shifts)})
    if not np.isfinite(path.poses()).all():
        return row  # no geometry to measure; counts as planned, invalid, no success
    final = path.final_pose()
    long_off, lat_off, orie_off = pose_offsets(final, scene.target.pose)
    cover = cover_rate(scene, final)
    poses, _ = densify(path, DENSIFY_STEP)
    hits = ExactCollisionChecker(scene).collides(poses)
    collision = bool(hits.any())
    valid = not problems
    row.update({
        "success": bool(cover > SUCCESS_COVER and not collision and valid),
        "valid": valid,
        "collision": collision,
        "colliding_poses": int(hits.sum()),
        "poses": int(len(poses)),
        "long_offset": long_off,
        "lat_offset": lat_off,
        "orie_offset_deg": orie_off,
        "cover_rate": cover,
        "path_length": float(path.length()),
    })
    return row
