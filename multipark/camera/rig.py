"""The camera rig (DESIGN.md §2): cameras, their intrinsics and their mounting on the vehicle.

A rig file (YAML or JSON) holds ``{"version": 1, "cameras": [CAMERA, ...]}`` with

```yaml
- name: front                       # unique, letters, digits, "_" and "-"
  model: fisheye_equidistant        # or pinhole
  width: 160                        # pixels
  height: 96
  fx: 48.0                          # focal lengths [pixels]
  fy: 48.0
  cx: 79.5                          # principal point [pixels]; pixel centres are at whole numbers
  cy: 47.5
  fov_deg: 190.0                    # full field of view: rays farther than fov/2 from the axis see nothing
  position: [3.77, 0.0, 0.60]       # in the vehicle frame [m]
  rpy: [0.0, 0.35, 0.0]             # roll, pitch, yaw [rad]
```

Frames: the *vehicle frame* has its origin at the rear-axle centre on the ground, x forward,
y left, z up. The *camera frame* has x right, y down, z forward (the optical axis). ``rpy``
turns a camera that looks along the vehicle's x axis, level, image x to the vehicle's right:
the camera-to-vehicle rotation is ``Rz(yaw) · Ry(pitch) · Rx(roll) · M`` with ``M`` mapping the
camera axes (x right, y down, z forward) to (−y, −z, +x) of the vehicle. So ``pitch > 0`` looks
down, ``yaw = π/2`` looks to the left, ``yaw = π`` backwards, and ``roll`` turns the image about
the optical axis.

Pixels: ``(u, v)`` = (column, row), continuous, the centre of pixel ``[row, col]`` at
``(u, v) = (col, row)`` (the OpenCV convention); a centred principal point is
``((width − 1) / 2, (height − 1) / 2)``.
"""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from multipark.io.config_check import yaml_error_text
from multipark.io.errors import InputError

RIG_VERSION = 1
CAMERA_MODELS = ("fisheye_equidistant", "pinhole")
CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"

MAX_CAMERAS = 16  # more than any production rig
MAX_SIZE = 4096  # pixels along one side of an image
MAX_RIG_PIXELS = 2 ** 24  # pixels of all cameras together (16.8 M: the renderer holds over 100 bytes per pixel)
MAX_FOCAL = 1e5  # [pixels]
MAX_MOUNT = 50.0  # |x|, |y|, |z| of a camera position [m]: the largest vehicle the scenes allow
MAX_FOV = {"fisheye_equidistant": 300.0, "pinhole": 170.0}  # [deg]
_NAME = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
_FIELDS = ("name", "model", "width", "height", "fx", "fy", "cx", "cy", "fov_deg", "position", "rpy")

# the camera axes (x right, y down, z forward) as columns in the vehicle frame (x forward, y left, z up)
_CAMERA_AXES = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """``Rz(yaw) · Ry(pitch) · Rx(roll)``, ``(3, 3)``."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


@dataclass(frozen=True)
class Camera:
    """One camera: its model, intrinsics and mounting (see the module docstring for the frames)."""

    name: str
    model: str  # one of CAMERA_MODELS
    width: int  # [pixels]
    height: int  # [pixels]
    fx: float  # [pixels]
    fy: float  # [pixels]
    cx: float  # [pixels]
    cy: float  # [pixels]
    fov_deg: float  # full field of view [deg]
    position: tuple[float, float, float]  # in the vehicle frame [m]
    rpy: tuple[float, float, float]  # roll, pitch, yaw [rad]

    @property
    def rotation(self) -> np.ndarray:
        """Camera-to-vehicle rotation ``(3, 3)``: columns are the camera axes in the vehicle frame."""
        return rpy_matrix(*self.rpy) @ _CAMERA_AXES

    @property
    def half_fov(self) -> float:
        """Half the field of view [rad]: the largest angle from the optical axis that is seen."""
        return math.radians(0.5 * self.fov_deg)

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(height, width)``."""
        return (self.height, self.width)

    def to_dict(self) -> dict:
        """The rig file's camera object."""
        return {"name": self.name, "model": self.model, "width": self.width, "height": self.height,
                "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy, "fov_deg": self.fov_deg,
                "position": list(self.position), "rpy": list(self.rpy)}


@dataclass(frozen=True)
class Rig:
    """The cameras of one vehicle, in file order."""

    cameras: tuple[Camera, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.cameras)

    def camera(self, name: str) -> Camera:
        """The camera called ``name`` (``KeyError`` when there is none)."""
        for c in self.cameras:
            if c.name == name:
                return c
        raise KeyError(name)

    def to_dict(self) -> dict:
        """The rig file's object."""
        return {"version": RIG_VERSION, "cameras": [c.to_dict() for c in self.cameras]}


# ---------------------------------------------------------------------------------------- reading
def _number(d: dict, key: str, where: str, low: float, high: float, *, low_open: bool = False) -> float:
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
        raise InputError(f"expected a finite number, got {v!r}", field=f"{where}.{key}")
    v = float(v)
    if (v <= low if low_open else v < low) or v > high:
        bracket = "(" if low_open else "["
        raise InputError(f"must be within {bracket}{low:g}, {high:g}], got {v:g}", field=f"{where}.{key}")
    return v


def _size(d: dict, key: str, where: str) -> int:
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise InputError(f"expected a whole number of pixels, got {v!r}", field=f"{where}.{key}")
    if not 1 <= v <= MAX_SIZE:
        raise InputError(f"must be within [1, {MAX_SIZE}] pixels, got {v}", field=f"{where}.{key}")
    return int(v)


def _triple(d: dict, key: str, where: str, bound: float) -> tuple[float, float, float]:
    v = d[key]
    if not isinstance(v, (list, tuple)) or len(v) != 3:
        raise InputError(f"expected a list of 3 numbers, got {v!r}", field=f"{where}.{key}")
    out = []
    for k, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, numbers.Real) or not math.isfinite(x):
            raise InputError(f"expected a finite number, got {x!r}", field=f"{where}.{key}[{k}]")
        if abs(x) > bound:
            raise InputError(f"must be within ±{bound:g}, got {x:g}", field=f"{where}.{key}[{k}]")
        out.append(float(x))
    return (out[0], out[1], out[2])


def camera_from_dict(d, where: str = "camera") -> Camera:
    """A :class:`Camera` from its rig-file object, checked field by field.

    Raises:
        InputError: naming the field (``where.key``), without the file.
    """
    if not isinstance(d, dict):
        raise InputError(f"expected a mapping, got {type(d).__name__}", field=where)
    unknown = sorted(str(k) for k in set(d) - set(_FIELDS))
    if unknown:
        raise InputError(f"unknown key, expected {', '.join(_FIELDS)}", field=f"{where}.{unknown[0]}")
    missing = [k for k in _FIELDS if k not in d]
    if missing:
        raise InputError("missing", field=f"{where}.{missing[0]}")
    name = d["name"]
    if not isinstance(name, str) or not _NAME.match(name):
        raise InputError(f"expected 1 to 64 letters, digits, '_' or '-', got {name!r}", field=f"{where}.name")
    model = d["model"]
    if model not in CAMERA_MODELS:
        raise InputError(f"expected one of {', '.join(CAMERA_MODELS)}, got {model!r}", field=f"{where}.model")
    width, height = _size(d, "width", where), _size(d, "height", where)
    fx = _number(d, "fx", where, 0.0, MAX_FOCAL, low_open=True)
    fy = _number(d, "fy", where, 0.0, MAX_FOCAL, low_open=True)
    cx = _number(d, "cx", where, -width, 2.0 * width)
    cy = _number(d, "cy", where, -height, 2.0 * height)
    fov = _number(d, "fov_deg", where, 0.0, MAX_FOV[model], low_open=True)
    position = _triple(d, "position", where, MAX_MOUNT)
    rpy = _triple(d, "rpy", where, 2.0 * math.pi)
    return Camera(name=name, model=model, width=width, height=height, fx=fx, fy=fy, cx=cx, cy=cy, fov_deg=fov,
                  position=position, rpy=rpy)


def rig_from_dict(d, source: str = "rig") -> Rig:
    """A :class:`Rig` from a rig file's object.

    Raises:
        InputError: naming ``source`` (the file) and the field, e.g. ``cameras[2].fx``.
    """
    try:
        if not isinstance(d, dict):
            raise InputError(f"expected a mapping with 'version' and 'cameras', got {type(d).__name__}")
        unknown = sorted(str(k) for k in set(d) - {"version", "cameras"})
        if unknown:
            raise InputError("unknown key, expected version and cameras", field=unknown[0])
        if "version" not in d:
            raise InputError("missing", field="version")
        if d["version"] != RIG_VERSION or isinstance(d["version"], bool):
            raise InputError(f"unsupported rig version {d['version']!r}, expected {RIG_VERSION}", field="version")
        cams = d.get("cameras")
        if not isinstance(cams, list) or not cams:
            raise InputError("expected a non-empty list of cameras", field="cameras")
        if len(cams) > MAX_CAMERAS:
            raise InputError(f"at most {MAX_CAMERAS} cameras, got {len(cams)}", field="cameras")
        cameras = tuple(camera_from_dict(c, f"cameras[{k}]") for k, c in enumerate(cams))
        total = sum(c.width * c.height for c in cameras)
        if total > MAX_RIG_PIXELS:
            raise InputError(f"the cameras hold {total:,} pixels together, at most {MAX_RIG_PIXELS:,} "
                             "(the renderer's memory grows with them)", field="cameras")
        seen: set[str] = set()
        for k, c in enumerate(cameras):
            if c.name in seen:
                raise InputError(f"duplicate camera name {c.name!r}", field=f"cameras[{k}].name")
            seen.add(c.name)
    except InputError as e:
        raise e.located(file=source) from None
    return Rig(cameras=cameras)


def resolve_rig(name: str | Path) -> Path:
    """A rig path; a bare name (``default``, ``paper``) refers to the packaged ``multipark/configs/rig_NAME.yaml``.

    Raises:
        InputError: no such file.
    """
    p = Path(name)
    if not p.exists() and not p.suffix and (CONFIG_DIR / f"rig_{p.name}.yaml").exists():
        return CONFIG_DIR / f"rig_{p.name}.yaml"
    if not p.exists():
        raise InputError("no such rig file (or packaged rig name: default, paper)", file=str(name))
    return p


def load_rig(path: str | Path = "default") -> Rig:
    """Read and check a rig file (YAML or JSON; JSON is YAML) or a packaged rig by name.

    Raises:
        InputError: one line naming the file and the field.
    """
    path = resolve_rig(path)
    try:
        text = path.read_text(encoding="utf-8")
    except IsADirectoryError:
        raise InputError("is a directory, expected a rig file", file=str(path)) from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read: {' '.join(str(e).split())}", file=str(path)) from None
    try:
        d = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise InputError(yaml_error_text(e), file=str(path)) from None
    return rig_from_dict(d, source=str(path))
