"""Plan JSON v1 reading (validated) and writing (atomic)."""

from __future__ import annotations

import os

from multipark.io.atomic import read_json, write_json_atomic
from multipark.io.errors import InputError
from multipark.io.fields import as_array, as_bool, as_list, as_number, as_str, as_version, require
from multipark.plan import Candidate, Path, Plan, PlanFile, Segment

_PLAN_KEYS = {"scene_id", "ok", "time_ms", "path", "candidates", "error"}


def _path_from(d, field: str) -> Path:
    segs = as_list(require(d, "segments", field), f"{field}.segments")
    if not segs:
        raise InputError("a path needs at least one segment", field=f"{field}.segments")
    out = []
    for i, s in enumerate(segs):
        f = f"{field}.segments[{i}]"
        gear = require(s, "gear", f)
        if isinstance(gear, bool) or gear not in (1, -1):
            raise InputError(f"unknown gear {gear!r}, expected 1 or -1", field=f"{f}.gear")
        poses = as_array(require(s, "poses", f), f"{f}.poses", (None, 3))
        if len(poses) < 1:
            raise InputError("a segment needs at least one pose", field=f"{f}.poses")
        out.append(Segment(gear=int(gear), poses=poses))
    return Path(out)


def plan_from_dict(d) -> Plan:
    """Validate one plan object.

    Raises:
        InputError: naming the scene id (when readable) and the field.
    """
    sid = None
    try:
        if not isinstance(d, dict):
            raise InputError(f"expected a plan object, got {type(d).__name__}")
        sid = as_str(require(d, "scene_id", ""), "scene_id")
        ok = as_bool(require(d, "ok", ""), "ok")
        time_ms = as_number(d.get("time_ms", 0.0), "time_ms")
        if time_ms < 0:
            raise InputError("must not be negative", field="time_ms")
        path = _path_from(d["path"], "path") if d.get("path") is not None else None
        if ok and path is None:
            raise InputError("missing although ok is true", field="path")
        cands = []
        for i, c in enumerate(as_list(d.get("candidates", []), "candidates")):
            cands.append(Candidate(score=as_number(require(c, "score", f"candidates[{i}]"), f"candidates[{i}].score"),
                                   path=_path_from(c, f"candidates[{i}]")))
        error = as_str(d["error"], "error") if d.get("error") is not None else None
        extra = {k: v for k, v in d.items() if k not in _PLAN_KEYS}
        return Plan(scene_id=sid, ok=ok, time_ms=time_ms, path=path, candidates=cands, error=error, extra=extra)
    except InputError as e:
        raise e.located(scene=sid) from None


def read_plans(path: str | os.PathLike) -> PlanFile:
    """Read and validate a plan file. Never modifies the file.

    Raises:
        InputError: one line naming the file, the scene and the field.
    """
    file = str(path)
    obj = read_json(path)
    try:
        if not isinstance(obj, dict):
            raise InputError(f"expected a JSON object with 'version', 'planner' and 'plans', got {type(obj).__name__}")
        as_version(obj)
        planner = as_str(require(obj, "planner", ""), "planner")
        raw = as_list(require(obj, "plans", ""), "plans")
    except InputError as e:
        raise e.located(file=file) from None
    plans, seen = [], set()
    for i, d in enumerate(raw):
        try:
            p = plan_from_dict(d)
        except InputError as e:
            if e.scene is None:
                e = InputError(e.reason, scene=f"#{i}", field=e.field)
            raise e.located(file=file) from None
        if p.scene_id in seen:
            raise InputError("duplicate plan for this scene", file=file, scene=p.scene_id, field="scene_id")
        seen.add(p.scene_id)
        plans.append(p)
    extra = {k: v for k, v in obj.items() if k not in ("version", "planner", "plans")}
    return PlanFile(planner=planner, plans=plans, extra=extra)


def write_plans(path: str | os.PathLike, plan_file: PlanFile) -> None:
    """Write a plan file atomically."""
    write_json_atomic(path, plan_file.to_dict())


def plan_for(plan_file: PlanFile, scene_id: str, file: str) -> Plan:
    """The plan of ``plan_file`` for the scene ``scene_id``.

    Raises:
        InputError: the file has no plan for it.
    """
    for p in plan_file.plans:
        if p.scene_id == scene_id:
            return p
    raise InputError("the plan file has no plan for this scene", file=file, scene=scene_id, field="scene_id")
