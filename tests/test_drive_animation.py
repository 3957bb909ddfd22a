"""Drive animations: a tiny drive renders a GIF of several frames; `multipark show --drives` and its refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest
from matplotlib import animation
from PIL import Image

from multipark.io.drive_io import Drive, write_drives
from multipark.io.errors import InputError
from multipark.viz.drive_animation import check_animation_path, frame_times, save_drive_animation
from tests.helpers import assert_one_line_error, box, scene_dict, simple_scene
from tests.helpers import run_cli as run


class WalkingMover:
    """A stand-in mover (only ``polygon_at``): a pedestrian walking along x at 1 m/s from t = 0.5 s to 1.5 s."""

    kind = "pedestrian"

    def polygon_at(self, t: float):
        return box(-2.0 + (t - 0.5), 6.0, 0.5, 0.5) if 0.5 <= t <= 1.5 else None


def tiny_drive(sid: str = "test-000", seconds: float = 2.0) -> Drive:
    """Forward from the start of simple_scene at 1 m/s, turning a little, for ``seconds``."""
    n = int(round(seconds / 0.05)) + 1
    t = 0.05 * np.arange(n)
    x, y, yaw = -6.0 + t, 3.0 + 0.02 * t ** 2, 0.04 * t
    v = np.ones(n)
    v[-1] = 0.0
    rows = np.column_stack([t, x, y, yaw, v, np.full(n, 0.1), np.ones(n)])
    path = {"segments": [{"gear": 1, "poses": [[-6.0 + s, 3.0, 0.0] for s in np.arange(0.0, 3.01, 0.5)]}]}
    later = {"segments": [{"gear": 1, "poses": [[-5.0 + s, 3.0, 0.04] for s in np.arange(0.0, 2.01, 0.5)]}]}
    return Drive(scene_id=sid, ok=False, reason="timeout", dt=0.05, trajectory=rows,
                 replans=[{"t": 0.0, "pose": [-6.0, 3.0, 0.0], "time_ms": 5.0, "why": "start"},
                          {"t": 1.0, "pose": rows[20, 1:4].tolist(), "time_ms": 5.0, "why": "drift"}],
                 events=[], plans=[{"t": 0.0, "path": path, "candidates": [{"score": 0.5, **later}]},
                                   {"t": 1.0, "path": later}])


def test_frame_times():
    d = tiny_drive(seconds=2.0)
    assert np.allclose(frame_times(d, fps=4.0), np.arange(0.0, 2.01, 0.25))
    long = tiny_drive(seconds=60.0)
    ts = frame_times(long, fps=4.0, max_frames=100)
    assert len(ts) <= 100 and ts[0] == 0.0 and ts[-1] == pytest.approx(60.0) and np.all(np.diff(ts) > 0)
    assert len(frame_times(tiny_drive(seconds=2.1), fps=4.0)) == 10  # the last row's time is the last frame


def test_a_tiny_drive_renders_a_gif_with_its_frames(tmp_path):
    scene = simple_scene()
    scene.movers = [WalkingMover()]
    out = tmp_path / "drive.gif"
    frames = save_drive_animation(out, scene, tiny_drive(), fps=4.0, dpi=40)
    assert frames == 9 and out.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    with Image.open(out) as im:
        assert im.n_frames == frames
        im.seek(2)
        a = np.asarray(im.convert("RGB"))
        im.seek(6)
        b = np.asarray(im.convert("RGB"))
    assert a.shape == b.shape and (a != b).any()  # the car has moved
    assert sorted(p.name for p in tmp_path.iterdir()) == ["drive.gif"]  # no temporary file left


def test_animation_paths_are_checked_before_any_work(tmp_path):
    with pytest.raises(InputError, match=".gif or .mp4"):
        check_animation_path(tmp_path / "drive.png")
    with pytest.raises(InputError, match="does not exist"):
        check_animation_path(tmp_path / "nowhere" / "drive.gif")
    if not animation.writers.is_available("ffmpeg"):
        with pytest.raises(InputError, match="ffmpeg.*write a .gif instead"):
            check_animation_path(tmp_path / "drive.mp4")


def test_show_drives_verb(capsys, tmp_path):
    scenes = tmp_path / "scenes.json"
    scenes.write_text(json.dumps({"version": 1, "scenes": [scene_dict(), scene_dict("test-001")]}))
    drives = tmp_path / "drives.json"
    write_drives(drives, "test", [tiny_drive(seconds=1.0)])
    code, out, err = run(capsys, "show", scenes, "--drives", drives, "--out", tmp_path / "d.gif", "--fps", "2")
    assert code == 0, err
    assert "3 frames" in out and (tmp_path / "d.gif").read_bytes()[:3] == b"GIF"
    for args, words in [(["--out", tmp_path / "d.png"], [".gif or .mp4"]),
                        (["--index", "1", "--out", tmp_path / "e.gif"], ["drives.json", "test-001", "no drive"]),
                        (["--plans", drives, "--out", tmp_path / "e.gif"], ["--plans"]),
                        (["--out", tmp_path / "e.gif", "--fps", "0"], ["--fps"])]:
        line = assert_one_line_error(*run(capsys, "show", scenes, "--drives", drives, *args)[::2])
        assert all(w in line for w in words), line
    assert not (tmp_path / "e.gif").exists()
    # without --drives, show draws its PNG as before
    code, _, err = run(capsys, "show", scenes, "--out", tmp_path / "s.png")
    assert code == 0 and (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG", err
