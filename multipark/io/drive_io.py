"""Drive JSON v1 (closed loop, DESIGN.md §2): the :class:`Drive` record, validated reading, atomic writing.

A drive is what the simulated car did on one scene: its executed trajectory (one row
``[t, x, y, yaw, v, steer, gear]`` per simulation step), the plans it asked for on the way
(``replans``), what happened (``events``: yielding to a mover, resuming) and, for pictures, the
path it drove after each plan with a few candidates (``plans``, each in the plan file's PLAN
layout plus the time ``t`` of its replan).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from multipark.io.atomic import read_json, write_json_atomic
from multipark.io.errors import InputError
from multipark.io.fields import (
    MAX_COORDINATE,
    as_array,
    as_bool,
    as_list,
    as_number,
    as_pose,
    as_str,
    as_version,
    require,
)
from multipark.io.plan_io import plan_from_dict
from multipark.plan import Plan

REASONS = ("parked", "collision", "timeout", "no_plan", "stopped_short")  # why a drive ended
REPLAN_WHY = ("start", "gear_shift", "drift", "stopped_short")  # why the car asked for a plan
ROW = ("t", "x", "y", "yaw", "v", "steer", "gear")  # the columns of a trajectory row
_DRIVE_KEYS = {"scene_id", "ok", "reason", "dt", "trajectory", "replans", "events", "plans", "error"}
_FILE_KEYS = ("version", "planner", "drives")
_DIGITS = 5  # written numbers are rounded to 1e-5 (0.01 mm, 1e-5 rad, 10 µs), as in plan files
_TIME_SLACK = 1e-3  # [s] replan and plan times may sit this far outside the trajectory (written rounded)


@dataclass
class Drive:
    """One scene's closed-loop drive."""

    scene_id: str
    ok: bool  # true exactly when the car parked
    reason: str  # one of REASONS: "parked" | "collision" | "timeout" | "no_plan" | "stopped_short"
    dt: float  # simulation step [s]
    trajectory: np.ndarray  # (T, 7) rows [t, x, y, yaw, v, steer, gear]; t [s] strictly increasing, gear ±1
    # {"t", "pose": [x, y, yaw], "time_ms", optional "ok", "error", "attempt", "why" (one of REPLAN_WHY)}
    replans: list[dict] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)  # {"t", "kind", ...}, e.g. {"t", "kind": "yield", "mover": 0}
    # per replan: {"t", "path": {"segments": [...]}, "candidates": [{"score", "segments"}, ...]} (PLAN layout)
    plans: list[dict] = field(default_factory=list)
    error: str | None = None  # why the planner gave up (a "no_plan" drive)
    extra: dict = field(default_factory=dict)  # unknown keys, kept on round trip

    @property
    def times(self) -> np.ndarray:
        """``(T,)`` the rows' times [s]."""
        return np.asarray(self.trajectory, dtype=float).reshape(-1, 7)[:, 0]

    @property
    def duration(self) -> float:
        """Simulated time from the first row to the last [s] (0 without rows)."""
        t = self.times
        return float(t[-1] - t[0]) if len(t) else 0.0

    def plan_at(self, t: float) -> Plan | None:
        """The plan the car was driving at time ``t``: the latest entry of :attr:`plans` at or before ``t``.

        Returns:
            The entry as a :class:`Plan` (its selected ``path`` and ``candidates``), or ``None``
            before the first one.
        """
        best = None
        for i, entry in enumerate(self.plans):
            if float(entry["t"]) <= t + 1e-9:
                best = i
        return None if best is None else _plan_entry(self.plans[best], self.scene_id, f"plans[{best}]")


# ---------------------------------------------------------------- reading

def _trajectory(v, field: str) -> np.ndarray:
    """``(T, 7)`` finite rows; a fast path for well-formed lists, :func:`as_array` for the message."""
    if not isinstance(v, list):
        raise InputError(f"expected a list, got {type(v).__name__}", field=field)
    arr = None
    if all(type(r) is list and len(r) == 7 and all(type(x) in (float, int) for x in r) for r in v):
        try:
            arr = np.array(v, dtype=float).reshape(-1, 7)
        except OverflowError:
            arr = None
    if arr is None or not np.isfinite(arr).all() or (np.abs(arr) > MAX_COORDINATE).any():
        try:
            arr = as_array(v, field, (None, 7))
        except OverflowError:
            raise InputError("a number is too large", field=field) from None
    t, gear = arr[:, 0], arr[:, 6]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if len(bad):
        i = int(bad[0]) + 1
        raise InputError(f"time {t[i]:g} s does not increase (previous row {t[i - 1]:g} s)", field=f"{field}[{i}][0]")
    bad = np.flatnonzero((gear != 1.0) & (gear != -1.0))
    if len(bad):
        i = int(bad[0])
        raise InputError(f"unknown gear {gear[i]:g}, expected 1 or -1", field=f"{field}[{i}][6]")
    return arr


def _time(d: dict, where: str, span: tuple[float, float] | None) -> float:
    """``d["t"]``, within the trajectory's time span (when it has one)."""
    t = as_number(require(d, "t", where), f"{where}.t")
    if span is not None and not span[0] - _TIME_SLACK <= t <= span[1] + _TIME_SLACK:
        raise InputError(f"{t:g} s is outside the trajectory's {span[0]:g} … {span[1]:g} s", field=f"{where}.t")
    return t


def _increasing(times: list[float], name: str) -> None:
    for i in range(1, len(times)):
        if times[i] < times[i - 1]:
            raise InputError(f"{times[i]:g} s is before the previous entry's {times[i - 1]:g} s", field=f"{name}[{i}].t")


def _replan(d, where: str, span: tuple[float, float] | None) -> dict:
    if not isinstance(d, dict):
        raise InputError(f"expected an object, got {type(d).__name__}", field=where)
    out = dict(d)
    out["t"] = _time(d, where, span)
    out["pose"] = as_pose(require(d, "pose", where), f"{where}.pose").tolist()
    out["time_ms"] = as_number(require(d, "time_ms", where), f"{where}.time_ms")
    if out["time_ms"] < 0:
        raise InputError("must not be negative", field=f"{where}.time_ms")
    if "ok" in d:
        as_bool(d["ok"], f"{where}.ok")
    if d.get("error") is not None:
        as_str(d["error"], f"{where}.error")
    if "attempt" in d:
        a = d["attempt"]
        if isinstance(a, bool) or not isinstance(a, int) or a < 0:
            raise InputError(f"expected a whole number >= 0, got {a!r}", field=f"{where}.attempt")
    if "why" in d:
        as_str(d["why"], f"{where}.why", REPLAN_WHY)
    return out


def _event(d, where: str, span: tuple[float, float] | None) -> dict:
    if not isinstance(d, dict):
        raise InputError(f"expected an object, got {type(d).__name__}", field=where)
    out = dict(d)
    out["t"] = _time(d, where, span)
    as_str(require(d, "kind", where), f"{where}.kind")
    if "mover" in d:
        m = d["mover"]
        if isinstance(m, bool) or not isinstance(m, int) or m < 0:
            raise InputError(f"expected a mover index (a whole number >= 0), got {m!r}", field=f"{where}.mover")
    return out


def _plan_entry(d: dict, scene_id: str, where: str) -> Plan:
    """One entry of ``Drive.plans`` as a :class:`Plan` (validated as a PLAN object of a plan file)."""
    if not isinstance(d, dict):
        raise InputError(f"expected an object, got {type(d).__name__}", field=where)
    if d.get("scene_id", scene_id) != scene_id:
        raise InputError(f"names scene {d['scene_id']!r}, not its drive's", field=f"{where}.scene_id")
    shim = {**d, "scene_id": scene_id, "ok": d.get("ok", d.get("path") is not None)}
    try:
        return plan_from_dict(shim)
    except InputError as e:
        raise InputError(e.reason, field=f"{where}.{e.field}" if e.field else where) from None


def _plan(d, scene_id: str, where: str, span: tuple[float, float] | None) -> dict:
    if not isinstance(d, dict):
        raise InputError(f"expected an object, got {type(d).__name__}", field=where)
    out = dict(d)
    out["t"] = _time(d, where, span)
    _plan_entry(d, scene_id, where)
    return out


def drive_from_dict(d) -> Drive:
    """Validate one drive object and build a :class:`Drive`.

    Raises:
        InputError: naming the scene id (when readable) and the field.
    """
    sid = None
    try:
        if not isinstance(d, dict):
            raise InputError(f"expected a drive object, got {type(d).__name__}")
        sid = as_str(require(d, "scene_id", ""), "scene_id")
        ok = as_bool(require(d, "ok", ""), "ok")
        reason = as_str(require(d, "reason", ""), "reason", REASONS)
        if ok != (reason == "parked"):
            raise InputError(f"ok is {str(ok).lower()} but the reason is {reason!r} (ok means parked)", field="ok")
        dt = as_number(require(d, "dt", ""), "dt", positive=True)
        traj = _trajectory(require(d, "trajectory", ""), "trajectory")
        if len(traj) == 0 and reason != "no_plan":
            raise InputError(f"a drive that ended {reason!r} needs at least one row", field="trajectory")
        span = (float(traj[0, 0]), float(traj[-1, 0])) if len(traj) else None
        replans = [_replan(r, f"replans[{i}]", span) for i, r in enumerate(as_list(d.get("replans", []), "replans"))]
        _increasing([r["t"] for r in replans], "replans")
        events = [_event(e, f"events[{i}]", span) for i, e in enumerate(as_list(d.get("events", []), "events"))]
        _increasing([e["t"] for e in events], "events")
        plans = [_plan(p, sid, f"plans[{i}]", span) for i, p in enumerate(as_list(d.get("plans", []), "plans"))]
        _increasing([p["t"] for p in plans], "plans")
        error = as_str(d["error"], "error") if d.get("error") is not None else None
        extra = {k: v for k, v in d.items() if k not in _DRIVE_KEYS}
        return Drive(scene_id=sid, ok=ok, reason=reason, dt=dt, trajectory=traj, replans=replans, events=events,
                     plans=plans, error=error, extra=extra)
    except InputError as e:
        raise e.located(scene=sid) from None


def drives_from_obj(obj, file: str | None = None) -> tuple[str, list[Drive], dict]:
    """Validate a whole drive-file object.

    Returns:
        The planner's name, the drives, and the file's other top-level keys.

    Raises:
        InputError: one line naming the file, the scene and the field.
    """
    try:
        if not isinstance(obj, dict):
            raise InputError(f"expected a JSON object with 'version', 'planner' and 'drives', got {type(obj).__name__}")
        as_version(obj)
        planner = as_str(require(obj, "planner", ""), "planner")
        raw = as_list(require(obj, "drives", ""), "drives")
    except InputError as e:
        raise e.located(file=file) from None
    drives, seen = [], set()
    for i, d in enumerate(raw):
        try:
            drive = drive_from_dict(d)
        except InputError as e:
            if e.scene is None:
                e = InputError(e.reason, scene=f"#{i}", field=e.field)
            raise e.located(file=file) from None
        if drive.scene_id in seen:
            raise InputError("duplicate drive for this scene", file=file, scene=drive.scene_id, field="scene_id")
        seen.add(drive.scene_id)
        drives.append(drive)
    return planner, drives, {k: v for k, v in obj.items() if k not in _FILE_KEYS}


def read_drives(path: str | os.PathLike) -> tuple[str, list[Drive]]:
    """Read and validate a drive file. Never modifies the file.

    Returns:
        The planner's name and the drives, in the file's order.

    Raises:
        InputError: one line naming the file, the scene and the field (version, keys, rows of 7
            finite numbers, increasing times, gears ±1, a known reason, ...).
    """
    planner, drives, _ = drives_from_obj(read_json(path), file=str(path))
    return planner, drives


# ---------------------------------------------------------------- writing

def _rounded(v):
    """``v`` with every float (and numpy number or array) rounded to :data:`_DIGITS` decimals, as JSON values."""
    if isinstance(v, dict):
        return {k: _rounded(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_rounded(x) for x in v]
    if isinstance(v, np.ndarray):
        return _rounded(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return round(float(v), _DIGITS)
    return v


def drive_to_dict(drive: Drive) -> dict:
    """The drive-JSON object of ``drive``, numbers rounded to 1e-5 (gears as integers)."""
    traj = np.round(np.asarray(drive.trajectory, dtype=float).reshape(-1, 7), _DIGITS)
    rows = [[*r[:6], int(r[6])] for r in traj.tolist()]
    d: dict = {"scene_id": drive.scene_id, "ok": bool(drive.ok), "reason": drive.reason,
               "dt": round(float(drive.dt), 6), "trajectory": rows, "replans": _rounded(drive.replans),
               "events": _rounded(drive.events)}
    if drive.plans:
        d["plans"] = _rounded(drive.plans)
    if drive.error is not None:
        d["error"] = drive.error
    d.update(_rounded(drive.extra))
    return d


def write_drives(path: str | os.PathLike, planner: str, drives: list[Drive], extra: dict | None = None) -> None:
    """Write a drive file atomically: ``{"version": 1, "planner", **extra, "drives": [...]}``.

    Every drive is checked as :func:`read_drives` would read it back, before anything is written.

    Raises:
        InputError: a drive would not read back (naming the scene and the field), ``extra``
            uses a reserved key, or the file cannot be written.
    """
    extra = dict(extra or {})
    clash = sorted(set(extra) & set(_FILE_KEYS))
    if clash:
        raise InputError(f"extra keys {clash} are the file's own", file=str(path))
    obj = {"version": 1, "planner": as_str(planner, "planner"), **_rounded(extra),
           "drives": [drive_to_dict(d) for d in drives]}
    drives_from_obj(obj, file=str(path))
    write_json_atomic(path, obj)
