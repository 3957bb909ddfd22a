"""Scene JSON reading (versions 1 and 2, validated) and writing (atomic); version 2 adds movers (DESIGN §2)."""

from __future__ import annotations

import os

import numpy as np

from multipark.io.atomic import read_json, write_json_atomic
from multipark.io.errors import InputError
from multipark.io.fields import as_array, as_bool, as_list, as_number, as_polygon, as_pose, as_str, require
from multipark.scenes.model import DIFFICULTIES, OBSTACLE_KINDS, SLOT_TYPES, Obstacle, Scene, Slot, Target
from multipark.scenes.movers import MIN_TIME_STEP, MOVER_KINDS, Mover
from multipark.vehicle import DEFAULT_VEHICLE, Vehicle

_SCENE_KEYS = {"version", "id", "difficulty", "slot_type", "vehicle", "start", "target", "slots", "obstacles",
               "bounds", "movers"}
SCENE_VERSIONS = (1, 2)  # 2: with movers
MAX_VEHICLE_SIZE = 50.0  # [m] largest vehicle dimension (and turning radius) a scene may give
MAX_EXTENT = 1000.0  # [m] largest side of a scene's bounds: the expert rasterises them at 0.1 m


def _as_scene_version(obj) -> int:
    """The ``version`` of a scene file or scene object: 1 or 2."""
    v = require(obj, "version", "")
    if isinstance(v, bool) or not isinstance(v, int) or v not in SCENE_VERSIONS:
        raise InputError(f"unknown version {v!r}, this release reads scene versions 1 and 2", field="version")
    return v


def _mover(m, where: str) -> Mover:
    """One validated ``movers`` entry (``where`` is its field path, ``movers[i]``)."""
    kind = as_str(require(m, "kind", where), f"{where}.kind", MOVER_KINDS)
    size = as_array(require(m, "size", where), f"{where}.size", (2,))
    for j, x in enumerate(size):
        if x <= 0:
            raise InputError(f"must be positive, got {x:g}", field=f"{where}.size[{j}]")
        if x > MAX_VEHICLE_SIZE:
            raise InputError(f"{x:g} m is no mover's size (at most {MAX_VEHICLE_SIZE:g} m)", field=f"{where}.size[{j}]")
    tr = as_array(require(m, "trajectory", where), f"{where}.trajectory", (None, 4))
    if len(tr) < 2:
        raise InputError(f"a trajectory needs at least 2 rows [t, x, y, yaw], got {len(tr)}",
                         field=f"{where}.trajectory")
    steps = tr[1:, 0] - tr[:-1, 0]
    if (steps < MIN_TIME_STEP).any():
        j = int(np.flatnonzero(steps < MIN_TIME_STEP)[0]) + 1
        raise InputError(f"times must increase (by at least {MIN_TIME_STEP:g} s) from row to row, row {j} has "
                         f"t = {tr[j, 0]:g} after {tr[j - 1, 0]:g}", field=f"{where}.trajectory[{j}][0]")
    return Mover(kind=kind, size=size, trajectory=tr)


def scene_from_dict(d) -> Scene:
    """Validate one scene object and build a :class:`Scene`.

    Raises:
        InputError: naming the scene id (when readable) and the field.
    """
    sid = None
    try:
        if not isinstance(d, dict):
            raise InputError(f"expected a scene object, got {type(d).__name__}")
        sid = as_str(require(d, "id", ""), "id")
        if "version" in d:
            _as_scene_version(d)
        difficulty = as_str(require(d, "difficulty", ""), "difficulty", DIFFICULTIES)
        slot_type = as_str(require(d, "slot_type", ""), "slot_type", SLOT_TYPES)
        vehicle, given = DEFAULT_VEHICLE, False
        if "vehicle" in d:
            vd = d["vehicle"]
            if not isinstance(vd, dict):
                raise InputError("expected an object", field="vehicle")
            vals = {}
            for k in Vehicle.__dataclass_fields__:
                if k in vd:
                    vals[k] = as_number(vd[k], f"vehicle.{k}", positive=k != "front_overhang" and k != "rear_overhang")
                    if vals[k] < 0:
                        raise InputError("must not be negative", field=f"vehicle.{k}")
                    if vals[k] > MAX_VEHICLE_SIZE:
                        raise InputError(f"{vals[k]:g} m is no car's size (at most {MAX_VEHICLE_SIZE:g} m)",
                                         field=f"vehicle.{k}")
            vehicle, given = Vehicle(**vals), True
        start = as_pose(require(d, "start", ""), "start")
        t = require(d, "target", "")
        target = Target(pose=as_pose(require(t, "pose", "target"), "target.pose"),
                        corners=as_polygon(require(t, "corners", "target"), "target.corners"))
        slots = []
        for i, s in enumerate(as_list(d.get("slots", []), "slots")):
            slots.append(Slot(corners=as_polygon(require(s, "corners", f"slots[{i}]"), f"slots[{i}].corners"),
                              occupied=as_bool(s.get("occupied", False), f"slots[{i}].occupied")))
        obstacles = []
        for i, o in enumerate(as_list(d.get("obstacles", []), "obstacles")):
            kind = as_str(require(o, "kind", f"obstacles[{i}]"), f"obstacles[{i}].kind", OBSTACLE_KINDS)
            obstacles.append(Obstacle(kind=kind, polygon=as_polygon(require(o, "polygon", f"obstacles[{i}]"),
                                                                     f"obstacles[{i}].polygon")))
        bounds = as_array(require(d, "bounds", ""), "bounds", (4,))
        if not (bounds[0] < bounds[2] and bounds[1] < bounds[3]):
            raise InputError("expected [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax", field="bounds")
        if max(bounds[2] - bounds[0], bounds[3] - bounds[1]) > MAX_EXTENT:
            raise InputError(f"the scene spans more than {MAX_EXTENT:g} m, more than a garage (its rasters would not "
                             "fit in memory)", field="bounds")
        movers = [_mover(m, f"movers[{i}]") for i, m in enumerate(as_list(d.get("movers", []), "movers"))]
        extra = {k: v for k, v in d.items() if k not in _SCENE_KEYS}
        return Scene(id=sid, difficulty=difficulty, slot_type=slot_type, start=start, target=target, slots=slots,
                     obstacles=obstacles, bounds=bounds, vehicle=vehicle, vehicle_given=given, extra=extra,
                     movers=movers)
    except InputError as e:
        raise e.located(scene=sid) from None


def scenes_from_obj(obj, file: str | None = None) -> tuple[list[Scene], dict]:
    """Validate a whole scene-file object; returns the scenes and the file's extra keys."""
    try:
        if not isinstance(obj, dict):
            raise InputError(f"expected a JSON object with 'version' and 'scenes', got {type(obj).__name__}")
        _as_scene_version(obj)
        raw = as_list(require(obj, "scenes", ""), "scenes")
    except InputError as e:
        raise e.located(file=file) from None
    scenes, seen = [], set()
    for i, d in enumerate(raw):
        try:
            s = scene_from_dict(d)
        except InputError as e:
            if e.scene is None:
                e = InputError(e.reason, scene=f"#{i}", field=e.field)
            raise e.located(file=file) from None
        if s.id in seen:
            raise InputError("duplicate scene id", file=file, scene=s.id, field="id")
        seen.add(s.id)
        scenes.append(s)
    extra = {k: v for k, v in obj.items() if k not in ("version", "scenes")}
    return scenes, extra


def read_scenes(path: str | os.PathLike, *, require_scenes: bool = False) -> list[Scene]:
    """Read and validate a scene file. Never modifies the file.

    Args:
        path: the scene file.
        require_scenes: refuse a file that holds no scenes (the command-line verbs, which
            have nothing to do without one).

    Raises:
        InputError: one line naming the file, the scene and the field.
    """
    scenes = scenes_from_obj(read_json(path), file=str(path))[0]
    if require_scenes and not scenes:
        raise InputError("the file holds no scenes", file=str(path), field="scenes")
    return scenes


def write_scenes(path: str | os.PathLike, scenes: list[Scene], extra: dict | None = None) -> None:
    """Write a scene file atomically: version 2 when any scene has movers, else version 1."""
    version = 2 if any(s.movers for s in scenes) else 1
    obj = {"version": version, **(extra or {}), "scenes": [s.to_dict() for s in scenes]}
    write_json_atomic(path, obj)


def pick_scene(scenes: list[Scene], file: str, index: int = 0, scene_id: str | None = None) -> Scene:
    """The scene of a file with id ``scene_id`` if given, else the one at ``index``.

    Raises:
        InputError: no such id, or the index is out of range (naming the file).
    """
    if scene_id is not None:
        for s in scenes:
            if s.id == scene_id:
                return s
        raise InputError("no scene with this id", file=file, scene=scene_id, field="id")
    if not 0 <= index < len(scenes):
        raise InputError(f"--index {index} is out of range, the file holds {len(scenes)} scenes", file=file)
    return scenes[index]
