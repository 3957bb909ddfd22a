"""Scene JSON v1 reading (validated) and writing (atomic)."""

from __future__ import annotations

import os

from multipark.io.atomic import read_json, write_json_atomic
from multipark.io.errors import InputError
from multipark.io.fields import as_array, as_bool, as_list, as_number, as_polygon, as_pose, as_str, as_version, require
from multipark.scenes.model import DIFFICULTIES, OBSTACLE_KINDS, SLOT_TYPES, Obstacle, Scene, Slot, Target
from multipark.vehicle import DEFAULT_VEHICLE, Vehicle

_SCENE_KEYS = {"version", "id", "difficulty", "slot_type", "vehicle", "start", "target", "slots", "obstacles",
               "bounds"}
MAX_VEHICLE_SIZE = 50.0  # [m] largest vehicle dimension (and turning radius) a scene may give
MAX_EXTENT = 1000.0  # [m] largest side of a scene's bounds: the expert rasterises them at 0.1 m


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
            as_version(d)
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
        extra = {k: v for k, v in d.items() if k not in _SCENE_KEYS}
        return Scene(id=sid, difficulty=difficulty, slot_type=slot_type, start=start, target=target, slots=slots,
                     obstacles=obstacles, bounds=bounds, vehicle=vehicle, vehicle_given=given, extra=extra)
    except InputError as e:
        raise e.located(scene=sid) from None


def scenes_from_obj(obj, file: str | None = None) -> tuple[list[Scene], dict]:
    """Validate a whole scene-file object; returns the scenes and the file's extra keys."""
    try:
        if not isinstance(obj, dict):
            raise InputError(f"expected a JSON object with 'version' and 'scenes', got {type(obj).__name__}")
        as_version(obj)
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
    """Write a scene file atomically."""
    obj = {"version": 1, **(extra or {}), "scenes": [s.to_dict() for s in scenes]}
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
