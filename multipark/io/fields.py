"""Typed field readers for JSON objects; each failure is an :class:`InputError` naming the field.

Scene- and file-level context is added by the callers (:meth:`InputError.located`).
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from multipark.io.errors import InputError

MAX_COORDINATE = 1.0e5  # [m] (and rad): no parking scene reaches 100 km from its origin


def require(obj, key: str, path: str):
    """``obj[key]``, or an error naming ``path.key`` when ``obj`` is no object or lacks it."""
    if not isinstance(obj, dict):
        raise InputError(f"expected an object, got {type(obj).__name__}", field=path or None)
    if key not in obj:
        raise InputError("missing", field=f"{path}.{key}" if path else key)
    return obj[key]


def as_str(v, field: str, choices: tuple[str, ...] | None = None) -> str:
    if not isinstance(v, str):
        raise InputError(f"expected a string, got {type(v).__name__}", field=field)
    if choices is not None and v not in choices:
        raise InputError(f"unknown value {v!r}, expected one of {', '.join(choices)}", field=field)
    return v


def as_number(v, field: str, *, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"expected a number, got {type(v).__name__}", field=field)
    x = float(v)
    if not math.isfinite(x):
        raise InputError("non-finite number", field=field)
    if positive and x <= 0:
        raise InputError(f"must be positive, got {x:g}", field=field)
    return x


def as_bool(v, field: str) -> bool:
    if not isinstance(v, bool):
        raise InputError(f"expected true or false, got {type(v).__name__}", field=field)
    return v


def as_array(v, field: str, shape: tuple[int | None, ...]) -> np.ndarray:
    """A finite float array of ``shape`` (``None`` = any length) from nested lists, every value within
    ``±MAX_COORDINATE``."""
    def check(x, depth: int, where: str):
        want = shape[depth]
        if not isinstance(x, list):
            raise InputError(f"expected a list, got {type(x).__name__}", field=where)
        if want is not None and len(x) != want:
            raise InputError(f"expected {want} values, got {len(x)}", field=where)
        for i, e in enumerate(x):
            if depth + 1 < len(shape):
                check(e, depth + 1, f"{where}[{i}]")
            elif abs(as_number(e, f"{where}[{i}]")) > MAX_COORDINATE:
                raise InputError(f"{e:g} is beyond ±{MAX_COORDINATE:g}, the largest coordinate a scene or plan may "
                                 "hold", field=f"{where}[{i}]")

    check(v, 0, field)
    arr = np.asarray(v, dtype=float)
    if arr.ndim != len(shape):  # an empty list has ndim 1
        arr = arr.reshape((0,) + tuple(s or 0 for s in shape[1:]))
    return arr


def as_pose(v, field: str) -> np.ndarray:
    return as_array(v, field, (3,))


def as_polygon(v, field: str) -> np.ndarray:
    """A simple polygon: at least 3 distinct points, non-zero area, no self-intersection."""
    pts = as_array(v, field, (None, 2))
    if len(pts) >= 2 and np.allclose(pts[0], pts[-1]):
        pts = pts[:-1]  # tolerate an explicitly closed ring
    if len(pts) < 3:
        raise InputError(f"a polygon needs at least 3 points, got {len(pts)}", field=field)
    ring = shapely.LinearRing(pts)
    if not ring.is_simple:
        raise InputError("polygon is self-intersecting", field=field)
    if shapely.Polygon(pts).area <= 1e-9:
        raise InputError("polygon has zero area", field=field)
    return pts


def as_list(v, field: str) -> list:
    if not isinstance(v, list):
        raise InputError(f"expected a list, got {type(v).__name__}", field=field)
    return v


def as_version(obj, field: str = "version") -> int:
    v = require(obj, "version", "") if isinstance(obj, dict) else obj
    if isinstance(v, bool) or not isinstance(v, int) or v != 1:
        raise InputError(f"unknown version {v!r}, this release reads version 1", field=field)
    return 1
