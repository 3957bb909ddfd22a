"""Validated reading and atomic writing of scene and plan JSON v1 (DESIGN.md §2)."""

from multipark.io.atomic import write_json_atomic
from multipark.io.errors import InputError
from multipark.io.plan_io import plan_from_dict, read_plans, write_plans
from multipark.io.scene_io import read_scenes, scene_from_dict, write_scenes

__all__ = [
    "InputError",
    "write_json_atomic",
    "read_scenes",
    "scene_from_dict",
    "write_scenes",
    "read_plans",
    "plan_from_dict",
    "write_plans",
]
