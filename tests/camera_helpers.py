"""A small camera rig for fast tests: the default rig's four fisheye cameras at a quarter of their size."""

from __future__ import annotations

import json
from pathlib import Path

from multipark.camera.rig import Rig, load_rig, rig_from_dict


def tiny_rig_dict(scale: int = 4) -> dict:
    """The default rig with every image ``scale`` times smaller (same mounting, same field of view)."""
    d = load_rig("default").to_dict()
    for cam in d["cameras"]:
        w, h = cam["width"] // scale, cam["height"] // scale
        cam.update(width=w, height=h, fx=cam["fx"] / scale, fy=cam["fy"] / scale, cx=(w - 1) / 2, cy=(h - 1) / 2)
    return d


def tiny_rig(scale: int = 4) -> Rig:
    return rig_from_dict(tiny_rig_dict(scale))


def write_tiny_rig(folder: Path, scale: int = 4) -> Path:
    """``folder/rig_tiny.json``: the rig of :func:`tiny_rig_dict`."""
    path = Path(folder) / "rig_tiny.json"
    path.write_text(json.dumps(tiny_rig_dict(scale)))
    return path
