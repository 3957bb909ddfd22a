"""Kinematic validity of a path (DESIGN.md §2 plan format, §3 success).

The metrics score every planner's path with these checks, and the expert runs the same ones
on each path before it emits it.

A valid path starts at the scene's start, its segments are joined and alternate gears, its
waypoints are at most 0.5 m apart, its curvature stays within 1/R_min (measured over arc
windows of about 0.5 m, with 15 % tolerance) and each segment moves along its gear.
"""

from __future__ import annotations

import numpy as np

from multipark.geometry.se2 import wrap_angle
from multipark.plan import Path
from multipark.scenes.model import Scene

POSITION_TOL = 1e-3  # start and joint position tolerance [m]
YAW_TOL = 1e-3  # start and joint yaw tolerance [rad]
MAX_SPACING = 0.5  # largest distance between consecutive waypoints [m]
SPACING_TOL = 1e-4  # files round coordinates to 1e-5 m, so a 0.5 m step may read 0.50001 m
CURVATURE_WINDOW = 0.5  # arc length over which curvature is measured [m]
CURVATURE_TOL = 0.15  # relative tolerance on 1/R_min
WINDOW_SLACK = 5e-3  # a window may fall this short of CURVATURE_WINDOW (rounded waypoints) [m]
MIN_STEP = 1e-3  # steps shorter than this carry no direction [m]
SIDEWAYS_DEG = 45.0  # a step further than this off the gear's heading is not driven


def path_problems(path: Path, scene: Scene) -> list[str]:
    """Everything that makes ``path`` kinematically invalid for ``scene``.

    Args:
        path: the selected path of a plan.
        scene: the scene it was planned for (start pose, vehicle).

    Returns:
        Short problem descriptions naming the check and the segment; empty when valid.
    """
    if not path.segments:
        return ["path has no segments"]
    segs = [np.asarray(s.poses, dtype=float).reshape(-1, 3) for s in path.segments]
    if any(len(p) == 0 for p in segs):
        return [f"segment {i}: no poses" for i, p in enumerate(segs) if len(p) == 0]
    if not all(np.isfinite(p).all() for p in segs):
        return [f"segment {i}: non-finite pose" for i, p in enumerate(segs) if not np.isfinite(p).all()]
    problems: list[str] = []
    off = _pose_gap(segs[0][0], np.asarray(scene.start, dtype=float))
    if off:
        problems.append(f"segment 0: first pose is not the scene start ({off})")
    for i in range(1, len(segs)):
        gap = _pose_gap(segs[i][0], segs[i - 1][-1])
        if gap:
            problems.append(f"segment {i}: first pose is not segment {i - 1}'s last ({gap})")
        if path.segments[i].gear == path.segments[i - 1].gear:
            problems.append(f"segment {i}: same gear as segment {i - 1} (gear {path.segments[i].gear:+d})")
    kappa_max = scene.vehicle.max_curvature
    for i, (seg, poses) in enumerate(zip(path.segments, segs)):
        if len(poses) < 2:
            continue
        problems += _spacing_problems(i, poses)
        problems += _curvature_problems(i, poses, kappa_max)
        problems += _direction_problems(i, poses, int(seg.gear))
    return problems


def _pose_gap(a: np.ndarray, b: np.ndarray) -> str:
    """Empty when poses ``a`` and ``b`` (each ``(3,)``) agree, else how far apart they are."""
    d = float(np.hypot(*(a[:2] - b[:2])))
    dyaw = float(abs(wrap_angle(a[2] - b[2])))
    if d <= POSITION_TOL and dyaw <= YAW_TOL:
        return ""
    return f"{d:.3f} m, {np.degrees(dyaw):.2f} deg apart"


def _spacing_problems(i: int, poses: np.ndarray) -> list[str]:
    """Waypoints of segment ``i`` (``(N, 3)``) further apart than :data:`MAX_SPACING`."""
    step = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
    bad = np.flatnonzero(step > MAX_SPACING + SPACING_TOL)
    if len(bad) == 0:
        return []
    j = int(bad[np.argmax(step[bad])])
    return [f"segment {i}: waypoints {j}-{j + 1} are {step[j]:.3f} m apart (max {MAX_SPACING} m, "
            f"{len(bad)} such steps)"]


def _curvature_problems(i: int, poses: np.ndarray, kappa_max: float) -> list[str]:
    """Curvature of segment ``i`` above ``kappa_max`` (+ :data:`CURVATURE_TOL`).

    κ is estimated as |Δyaw| / Δs from each waypoint to the first one at least
    :data:`CURVATURE_WINDOW` of arc further on; a segment shorter than the window is measured
    over its whole length. A slack of :data:`YAW_TOL` on Δyaw absorbs rounding on short arcs.
    Only one segment is looked at, so a gear-shift cusp between segments is never measured.
    """
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1))])
    psi = poses[0, 2] + np.concatenate([[0.0], np.cumsum(wrap_angle(np.diff(poses[:, 2])))])
    start = np.arange(len(s))
    end = np.searchsorted(s, s + CURVATURE_WINDOW - WINDOW_SLACK, side="left")
    keep = end < len(s)
    start, end = start[keep], end[keep]
    if len(start) == 0:
        start, end = np.array([0]), np.array([len(s) - 1])
    ds = s[end] - s[start]
    dpsi = np.abs(psi[end] - psi[start])
    limit = (1.0 + CURVATURE_TOL) * kappa_max
    excess = dpsi - limit * ds - YAW_TOL
    if not (excess > 0).any():
        return []
    k = int(np.argmax(excess))
    kappa = dpsi[k] / max(ds[k], 1e-12)
    return [f"segment {i}: curvature {kappa:.3f} 1/m over s = {s[start[k]]:.2f}..{s[end[k]]:.2f} m exceeds "
            f"1/R_min = {kappa_max:.3f} 1/m (+{CURVATURE_TOL:.0%})"]


def _direction_problems(i: int, poses: np.ndarray, gear: int) -> list[str]:
    """Steps of segment ``i`` that do not move along its gear.

    Each step's displacement is compared with the gear-signed heading at the step's middle
    (mean of its end yaws along the shortest angle). Steps under :data:`MIN_STEP` are ignored.
    """
    d = np.diff(poses[:, :2], axis=0)  # (N-1, 2)
    n = np.linalg.norm(d, axis=1)
    mid = poses[:-1, 2] + 0.5 * wrap_angle(np.diff(poses[:, 2]))
    along = gear * (d[:, 0] * np.cos(mid) + d[:, 1] * np.sin(mid))
    moving = n >= MIN_STEP
    cos_off = np.divide(along, n, out=np.ones_like(n), where=moving)
    backward = np.flatnonzero(moving & (along < 0))
    word = "forward" if gear > 0 else "backward"
    if len(backward):
        j = int(backward[0])
        return [f"segment {i}: moves against its gear ({word}) at waypoints {j}-{j + 1} "
                f"({len(backward)} such steps)"]
    sideways = np.flatnonzero(moving & (cos_off < np.cos(np.radians(SIDEWAYS_DEG))))
    if len(sideways):
        j = int(sideways[0])
        off = np.degrees(np.arccos(np.clip(cos_off[j], -1.0, 1.0)))
        return [f"segment {i}: moves {off:.0f} deg off its heading at waypoints {j}-{j + 1} "
                f"({len(sideways)} such steps)"]
    return []
