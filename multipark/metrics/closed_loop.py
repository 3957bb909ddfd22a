"""Closed-loop metrics of drives (DESIGN.md §3, "Closed loop"): the paper's metrics on the executed trajectory.

The open-loop definitions applied to what the simulated car did (:class:`~multipark.io.drive_io.Drive`):
offsets and cover rate on the final executed pose; collision on every executed pose, the rows
densified to ≤ 0.1 m like a plan's path, against the static obstacles and against each mover at
its pose of that pose's time (a densified pose between two rows takes the time interpolated
between theirs); coll prop = colliding poses / all poses. Success: cover rate > 0.9, no collision
(obstacle or mover) and a kinematically valid trajectory (speed along its gear, gear changes only
at standstill). Besides: time to park, replans, the smallest clearance to any obstacle or mover,
and mover collisions. The footprints, cover rate, collision checker and aggregation are the
open-loop ones (:mod:`multipark.metrics.scene_metrics`, :mod:`multipark.metrics.aggregate`).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
import shapely
from shapely import STRtree
from tqdm import tqdm

from multipark.checks import cover_rate
from multipark.collision.exact import ExactCollisionChecker
from multipark.geometry.se2 import wrap_angle
from multipark.io.drive_io import Drive
from multipark.io.errors import InputError
from multipark.metrics.aggregate import _mean, _percentile, _rate, aggregate
from multipark.metrics.interval import wilson
from multipark.metrics.scene_metrics import DENSIFY_STEP, SUCCESS_COVER, pose_offsets
from multipark.scenes.model import DIFFICULTIES, SLOT_TYPES, Scene

MAX_YAW_STEP = 0.05  # [rad] largest yaw step between densified poses (as :func:`multipark.collision.exact.densify`)
STANDSTILL = 1e-3  # [m/s] a row this slow or slower stands still
MAX_PROBLEMS = 3  # trajectory problems listed per drive (then a count of the rest)


def densify_trajectory(trajectory: np.ndarray, step: float = DENSIFY_STEP,
                       max_yaw_step: float = MAX_YAW_STEP) -> tuple[np.ndarray, np.ndarray]:
    """The executed poses densified so that consecutive ones are at most ``step`` apart, with their times.

    Each interval between two rows is split into equal parts, as
    :func:`multipark.collision.exact.densify` splits a path's (positions linearly, yaw along the
    shortest angle, at most ``max_yaw_step`` per part), and time linearly; every row is kept.

    Args:
        trajectory: ``(T, 7)`` drive rows ``[t, x, y, yaw, v, steer, gear]``.
        step: largest distance between consecutive poses [m].
        max_yaw_step: largest yaw change between consecutive poses [rad].

    Returns:
        ``(M, 3)`` rear-axle poses and ``(M,)`` times [s], ``M >= T``.
    """
    rows = np.asarray(trajectory, dtype=float).reshape(-1, 7)
    poses, times = rows[:, 1:4], rows[:, 0]
    if len(rows) < 2:
        return poses.copy(), times.copy()
    dxy = np.diff(poses[:, :2], axis=0)  # (T-1, 2)
    dyaw = wrap_angle(np.diff(poses[:, 2]))  # (T-1,)
    dt = np.diff(times)
    dist = np.linalg.norm(dxy, axis=1)
    parts = np.maximum(np.ceil(dist / step - 1e-9), np.ceil(np.abs(dyaw) / max_yaw_step - 1e-9))
    parts = np.maximum(parts, 1).astype(int)  # (T-1,)
    idx = np.repeat(np.arange(len(parts)), parts)
    first = np.cumsum(parts) - parts
    frac = (np.arange(parts.sum()) - first[idx]) / parts[idx]
    out = np.empty((len(idx) + 1, 3))
    out[:-1, :2] = poses[idx, :2] + frac[:, None] * dxy[idx]
    out[:-1, 2] = poses[idx, 2] + frac * dyaw[idx]
    out[-1] = poses[-1]
    return out, np.append(times[idx] + frac * dt[idx], times[-1])


@dataclass
class Contacts:
    """The footprint at a sequence of timed poses against a scene's obstacles and movers."""

    obstacle: np.ndarray  # (M,) bool: the footprint touches a static obstacle
    mover: np.ndarray  # (M,) bool: the footprint touches a mover at its pose of that time
    obstacle_clearance: float | None  # smallest footprint-to-obstacle distance [m] (0 in contact); None: no obstacle
    mover_clearance: float | None  # smallest footprint-to-mover distance [m]; None: no mover present at those times

    @property
    def touching(self) -> np.ndarray:
        """``(M,)`` bool: a contact of either kind."""
        return self.obstacle | self.mover

    @property
    def clearance(self) -> float | None:
        """The smallest distance to anything [m]; None when there is nothing to be near."""
        values = [c for c in (self.obstacle_clearance, self.mover_clearance) if c is not None]
        return min(values) if values else None


def contacts(scene: Scene, poses: np.ndarray, times: np.ndarray,
             checker: ExactCollisionChecker | None = None) -> Contacts:
    """Contacts and clearances of the scene's vehicle at ``poses`` at ``times``.

    Movers are read as ``scene.movers`` (none when the scene has no such attribute), each placed
    by ``mover.polygon_at(t)`` (``(4, 2)`` corners, or None while it is absent; ``polygons_at(times)``
    in one call where the mover has it).

    Args:
        scene: obstacles, movers and the vehicle.
        poses: ``(M, 3)`` rear-axle poses.
        times: ``(M,)`` their times [s] (the drive's clock, as the movers' trajectories).
        checker: the scene's collision checker, when the caller has one.
    """
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    times = np.asarray(times, dtype=float).reshape(-1)
    checker = checker or ExactCollisionChecker(scene)
    n = len(poses)
    obstacle = checker.collides(poses) if n else np.zeros(0, dtype=bool)
    obstacle_clearance = None
    feet = checker.footprints(poses) if n else np.zeros(0, dtype=object)
    if n and checker.obstacles:
        _, dist = STRtree(checker.obstacles).query_nearest(feet, return_distance=True)
        obstacle_clearance = float(dist.min())
    mover = np.zeros(n, dtype=bool)
    mover_clearance = None
    for m in getattr(scene, "movers", None) or []:
        corners, present = _mover_corners(m, times)
        if not present.any():
            continue
        shapes = shapely.polygons(corners[present])
        mover[present] |= shapely.intersects(feet[present], shapes)
        d = float(shapely.distance(feet[present], shapes).min())
        mover_clearance = d if mover_clearance is None else min(mover_clearance, d)
    return Contacts(obstacle=obstacle, mover=mover, obstacle_clearance=obstacle_clearance,
                    mover_clearance=mover_clearance)


def _mover_corners(mover, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(M, 4, 2)`` corners of ``mover`` at ``times`` ``(M,)`` (NaN where absent) and the ``(M,)`` presence mask.

    One vectorised call where the mover has ``polygons_at(times)``, else ``polygon_at(t)`` per time.
    """
    if hasattr(mover, "polygons_at"):
        corners, present = mover.polygons_at(times)
        return np.asarray(corners, dtype=float).reshape(-1, 4, 2), np.asarray(present, dtype=bool).reshape(-1)
    corners = np.full((len(times), 4, 2), np.nan)
    present = np.zeros(len(times), dtype=bool)
    for j, t in enumerate(times):
        poly = mover.polygon_at(float(t))
        if poly is not None:
            corners[j], present[j] = np.asarray(poly, dtype=float), True
    return corners, present


def trajectory_problems(trajectory: np.ndarray) -> list[str]:
    """Kinematic problems of an executed trajectory: speed against its gear, a gear change while moving.

    Args:
        trajectory: ``(T, 7)`` drive rows.

    Returns:
        Up to :data:`MAX_PROBLEMS` descriptions (then how many more), empty when valid.
    """
    rows = np.asarray(trajectory, dtype=float).reshape(-1, 7)
    t, v, gear = rows[:, 0], rows[:, 4], rows[:, 6]
    found = [(int(i), f"row {int(i)} (t {t[i]:g} s): speed {v[i]:+.3f} m/s against gear {int(gear[i]):+d}")
             for i in np.flatnonzero(v * gear < -STANDSTILL)]
    shifts = np.flatnonzero(np.diff(gear) != 0)
    found += [(int(i) + 1, f"row {int(i) + 1} (t {t[i + 1]:g} s): gear change while moving at {v[i]:+.3f} m/s")
              for i in shifts[np.abs(v[shifts]) > STANDSTILL]]
    found.sort()
    out = [text for _, text in found[:MAX_PROBLEMS]]
    if len(found) > MAX_PROBLEMS:
        out.append(f"and {len(found) - MAX_PROBLEMS} more")
    return out


def _replan_count(replans: list[dict]) -> int:
    """Plans after the first one: entries whose ``why`` is not ``"start"`` (without ``why``: all but the first)."""
    return sum((r["why"] != "start") if "why" in r else (i > 0) for i, r in enumerate(replans))


def _time_to_park(rows: np.ndarray) -> float:
    """From the first row to the first row of the final standstill [s]."""
    moving = np.flatnonzero(np.abs(rows[:, 4]) > STANDSTILL)
    k = min(int(moving[-1]) + 1, len(rows) - 1) if len(moving) else 0
    return float(rows[k, 0] - rows[0, 0])


def drive_metrics(scene: Scene, drive: Drive | None) -> dict:
    """All per-scene closed-loop metrics of ``drive`` on ``scene``.

    Args:
        scene: the scene (its movers, if any, are placed at each pose's time).
        drive: the car's drive, or ``None`` when the drive file has none for this scene.

    Returns:
        A JSON-ready dict with the keys of :func:`multipark.metrics.score_plan` measured on the
        executed trajectory (``planned``: the car got a plan to drive; ``poses`` and
        ``colliding_poses`` densified to 0.1 m; ``collision`` with obstacles or movers;
        ``gear_shifts``: changes of the direction of motion; ``path_length``: the driven
        length [m]; ``time_ms``: the planning time from the start pose, the first plan's;
        ``valid``/``problems``: :func:`trajectory_problems`), plus ``reason``, ``time_to_park``
        [s] (start to the final standstill; only for a drive that parked), ``replans`` (plans
        after the first), ``plans`` (planner calls), ``plan_times_ms`` (each one's time),
        ``min_clearance`` [m] (to any obstacle or mover over the densified trajectory, 0 in
        contact; None with nothing around), ``min_mover_clearance`` [m], ``obstacle_collision``,
        ``mover_collision``, ``mover_colliding_poses`` and ``duration`` [s]. Without a drive
        (or a drive that never got a plan) offsets and trajectory figures are ``None``,
        collisions false and ``success`` false.
    """
    replans = drive.replans if drive is not None else []
    rows = np.asarray(drive.trajectory, dtype=float).reshape(-1, 7) if drive is not None else np.zeros((0, 7))
    planned = drive is not None and len(rows) > 0 and (
        drive.reason != "no_plan" or any(r.get("ok", True) for r in replans))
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
        "time_ms": float(replans[0]["time_ms"]) if replans else None,
        "error": drive.error if drive is not None else None,
        "reason": drive.reason if drive is not None else None,
        "time_to_park": None,
        "replans": _replan_count(replans),
        "plans": len(replans),
        "plan_times_ms": [float(r["time_ms"]) for r in replans],
        "min_clearance": None,
        "min_mover_clearance": None,
        "obstacle_collision": False,
        "mover_collision": False,
        "mover_colliding_poses": 0,
        "duration": drive.duration if drive is not None else None,
    }
    if not planned:
        return row
    final = rows[-1, 1:4]
    long_off, lat_off, orie_off = pose_offsets(final, scene.target.pose)
    cover = cover_rate(scene, final)
    poses, times = densify_trajectory(rows)
    hits = contacts(scene, poses, times)
    problems = trajectory_problems(rows)
    collision = bool(hits.touching.any())
    moving_gears = rows[np.abs(rows[:, 4]) > STANDSTILL, 6]
    row.update({
        "success": bool(cover > SUCCESS_COVER and not collision and not problems),
        "valid": not problems,
        "problems": problems,
        "collision": collision,
        "colliding_poses": int(hits.touching.sum()),
        "poses": int(len(poses)),
        "long_offset": long_off,
        "lat_offset": lat_off,
        "orie_offset_deg": orie_off,
        "cover_rate": cover,
        "gear_shifts": int(np.count_nonzero(np.diff(moving_gears))),
        "path_length": float(np.linalg.norm(np.diff(rows[:, 1:3], axis=0), axis=1).sum()),
        "time_to_park": _time_to_park(rows) if drive.reason == "parked" else None,
        "min_clearance": hits.clearance,
        "min_mover_clearance": hits.mover_clearance,
        "obstacle_collision": bool(hits.obstacle.any()),
        "mover_collision": bool(hits.mover.any()),
        "mover_colliding_poses": int(hits.mover.sum()),
    })
    return row


def aggregate_drives(rows: list[dict]) -> dict:
    """One closed-loop metric set over per-scene rows of :func:`drive_metrics`.

    Returns:
        Every key of :func:`multipark.metrics.aggregate` (the same definitions on the executed
        trajectories; ``time_ms_*`` of the plans from the start poses), plus ``succ_rate_ci``
        (95 % Wilson interval ``[lo, hi]``, None without scenes), ``parked_rate`` and
        ``mover_coll_rate`` (fractions of all scenes), ``time_to_park_median`` and
        ``time_to_park_p95`` [s] (over drives that parked), ``replans_mean`` and
        ``min_clearance_median`` [m] (over planned drives), ``plan_time_ms_median`` and
        ``plan_time_ms_p95`` (every plan of the planned drives, pooled) and ``reasons``
        (drives per end reason).
    """
    m = aggregate(rows)
    n = len(rows)
    planned = [r for r in rows if r["planned"]]
    to_park = [float(r["time_to_park"]) for r in rows if r.get("time_to_park") is not None]
    clearance = [float(r["min_clearance"]) for r in planned if r.get("min_clearance") is not None]
    plan_times = [float(t) for r in planned for t in r.get("plan_times_ms", [])]
    reasons: dict[str, int] = {}
    for r in rows:
        key = r.get("reason") or "no_drive"
        reasons[key] = reasons.get(key, 0) + 1
    ci = wilson(sum(bool(r["success"]) for r in rows), n) if n else None
    m.update({
        "succ_rate_ci": list(ci) if ci is not None else None,
        "parked_rate": _rate(reasons.get("parked", 0), n),
        "mover_coll_rate": _rate(sum(bool(r.get("mover_collision")) for r in rows), n),
        "time_to_park_median": _percentile(to_park, 50.0),
        "time_to_park_p95": _percentile(to_park, 95.0),
        "replans_mean": _mean([float(r["replans"]) for r in planned]),
        "min_clearance_median": _percentile(clearance, 50.0),
        "plan_time_ms_median": _percentile(plan_times, 50.0),
        "plan_time_ms_p95": _percentile(plan_times, 95.0),
        "reasons": reasons,
    })
    return m


def match_drives(scenes: list[Scene], drives: list[Drive]) -> dict[str, Drive]:
    """Drives by scene id, checked against the scenes.

    Raises:
        InputError: a drive names a scene the scene file does not hold, or a scene twice (naming
            the drive's scene id and the field ``scene_id``; the caller adds the file).
    """
    known = {s.id for s in scenes}
    by_id: dict[str, Drive] = {}
    for d in drives:
        if d.scene_id not in known:
            raise InputError("no scene with this id in the scene file", scene=d.scene_id, field="scene_id")
        if d.scene_id in by_id:
            raise InputError("duplicate drive for this scene", scene=d.scene_id, field="scene_id")
        by_id[d.scene_id] = d
    return by_id


def _grouped(rows: list[dict], key: str, order: tuple[str, ...]) -> dict[str, dict]:
    values = [v for v in order if any(r[key] == v for r in rows)]
    values += sorted({r[key] for r in rows} - set(values))
    return {v: aggregate_drives([r for r in rows if r[key] == v]) for v in values}


def evaluate_drives(scenes: list[Scene], planner: str, drives: list[Drive], progress: bool = True) -> dict:
    """Score every scene's drive and aggregate; a scene without a drive counts as not planned.

    Args:
        scenes: the scene file's scenes (with their movers).
        planner: the drive file's planner name.
        drives: its drives for (some of) the scenes.
        progress: show a progress bar on a terminal.

    Returns:
        The layout of :func:`multipark.metrics.evaluate` — ``{"planner", "mode": "closed_loop",
        "overall": M, "by_difficulty": {...}, "by_slot_type": {...}, "scenes": [rows]}`` with
        ``M`` from :func:`aggregate_drives`; JSON-ready.

    Raises:
        InputError: as :func:`match_drives`.
    """
    by_id = match_drives(scenes, drives)
    show = progress and sys.stderr.isatty()
    rows = [drive_metrics(scene, by_id.get(scene.id))
            for scene in tqdm(scenes, desc=f"evaluate {planner}", unit="scene", disable=not show)]
    return {
        "planner": planner,
        "mode": "closed_loop",
        "overall": aggregate_drives(rows),
        "by_difficulty": _grouped(rows, "difficulty", DIFFICULTIES),
        "by_slot_type": _grouped(rows, "slot_type", SLOT_TYPES),
        "scenes": rows,
    }


_COLUMNS = (
    ("scenes", lambda m: str(m["scenes"])),
    ("parked", lambda m: _fmt(m["parked_rate"], "{:.1%}")),
    ("succ [95% CI]", lambda m: "-" if m["succ_rate_ci"] is None else
     f"{m['succ_rate']:.1%} [{m['succ_rate_ci'][0]:.1%}, {m['succ_rate_ci'][1]:.1%}]"),
    ("mover coll", lambda m: _fmt(m["mover_coll_rate"], "{:.1%}")),
    ("time to park med [s]", lambda m: _fmt(m["time_to_park_median"], "{:.1f}")),
    ("replans", lambda m: _fmt(m["replans_mean"], "{:.2f}")),
    ("min clear med [m]", lambda m: _fmt(m["min_clearance_median"], "{:.2f}")),
    ("plan med [ms]", lambda m: _fmt(m["plan_time_ms_median"], "{:.1f}")),
)


def _fmt(v, spec: str) -> str:
    return "-" if v is None else spec.format(v)


def format_closed_loop_table(result: dict) -> str:
    """A Markdown table of the closed-loop figures of an :func:`evaluate_drives` result, per difficulty and overall."""
    groups = list(result.get("by_difficulty", {}).items()) + [("overall", result["overall"])]
    table = [["set"] + [name for name, _ in _COLUMNS]] + [[g] + [cell(m) for _, cell in _COLUMNS] for g, m in groups]
    widths = [max(len(r[i]) for r in table) for i in range(len(table[0]))]

    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.ljust(w) if i == 0 else c.rjust(w)
                                 for i, (c, w) in enumerate(zip(cells, widths))) + " |"

    rule = "|" + "|".join("-" * (w + 1) + ":" if i else ":" + "-" * (w + 1) for i, w in enumerate(widths)) + "|"
    return "\n".join([line(table[0]), rule] + [line(r) for r in table[1:]])
