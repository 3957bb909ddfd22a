"""Small hand-built scenes and paths shared by the tests (no generator), and the way to the data in ../shared."""

from __future__ import annotations

import copy
import os
from pathlib import Path as FilePath

import numpy as np
import pytest

from multipark.plan import Path, Plan, PlanFile, Segment
from multipark.scenes.model import Obstacle, Scene, Slot, Target

# ``../shared/data/dlp_dev.json`` beside the repository: real scenes, absent from a fresh clone
DLP_FILE = FilePath(__file__).resolve().parents[2] / "shared" / "data" / "dlp_dev.json"


def dlp_file() -> FilePath:
    """The DLP scene file beside the repository, for a test that reads it.

    Skips the calling test where the file is absent, except under CI (the environment variable
    ``CI`` set, and not to ``0`` or ``false``), where a missing file fails the test instead.
    """
    if not DLP_FILE.is_file():
        if os.environ.get("CI", "").strip().lower() not in ("", "0", "false"):
            pytest.fail(f"CI is set but the DLP scenes are missing: {DLP_FILE}", pytrace=False)
        pytest.skip(f"the DLP scenes are not beside the project ({DLP_FILE})")
    return DLP_FILE


def box(cx: float, cy: float, w: float, h: float) -> np.ndarray:
    """Axis-aligned rectangle ``(4, 2)`` centred at (cx, cy), counter-clockwise."""
    return np.array([[cx - w / 2, cy - h / 2], [cx + w / 2, cy - h / 2], [cx + w / 2, cy + h / 2],
                     [cx - w / 2, cy + h / 2]])


def simple_scene(sid: str = "test-000") -> Scene:
    """A perpendicular slot below an aisle along x, a parked car on each side of it."""
    target_corners = box(0.0, -2.65, 2.8, 5.3)
    return Scene(
        id=sid, difficulty="normal", slot_type="perpendicular",
        start=np.array([-6.0, 3.0, 0.0]),
        target=Target(pose=np.array([0.0, -3.95, np.pi / 2]), corners=target_corners),
        slots=[Slot(corners=box(-2.8, -2.65, 2.8, 5.3), occupied=True), Slot(corners=target_corners, occupied=False),
               Slot(corners=box(2.8, -2.65, 2.8, 5.3), occupied=True)],
        obstacles=[Obstacle("car", box(-2.8, -2.65, 1.9, 4.6)), Obstacle("car", box(2.8, -2.65, 1.9, 4.6)),
                   Obstacle("wall", box(0.0, 9.0, 20.0, 0.3))],
        bounds=np.array([-10.0, -6.0, 10.0, 10.0]),
    )


def scene_dict(sid: str = "test-000") -> dict:
    return copy.deepcopy(simple_scene(sid).to_dict())


def straight_plan(scene: Scene, length: float = 3.0, step: float = 0.25) -> Plan:
    """A forward straight path from the scene start."""
    s = np.arange(0.0, length + 1e-9, step)
    x0, y0, yaw = scene.start
    poses = np.stack([x0 + s * np.cos(yaw), y0 + s * np.sin(yaw), np.full_like(s, yaw)], axis=1)
    return Plan(scene_id=scene.id, ok=True, time_ms=1.0, path=Path([Segment(1, poses)]))


def plan_file_dict(scene: Scene) -> dict:
    return PlanFile(planner="test", plans=[straight_plan(scene)]).to_dict()


def write_scene_and_plans(folder) -> tuple:
    """``folder/scenes.json`` (one :func:`scene_dict`) and ``folder/plans.json`` (its straight plan)."""
    import json

    s = folder / "scenes.json"
    s.write_text(json.dumps({"version": 1, "scenes": [scene_dict()]}))
    p = folder / "plans.json"
    p.write_text(json.dumps(plan_file_dict(simple_scene())))
    return s, p


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    """Run the command line in-process; returns (exit code, stdout, stderr)."""
    from multipark.cli.main import main

    try:
        code = main([str(a) for a in argv])
    except SystemExit as e:  # argparse usage errors
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code: int, err: str) -> str:
    """A refusal: exit code 2 and exactly one stderr line, no traceback; returns the line."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2, (code, err)
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]
