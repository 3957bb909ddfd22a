"""The command line: every verb refuses bad input with one stderr line and exit code 2."""

import json
import subprocess
import sys

import pytest

from tests.helpers import assert_one_line_error, plan_file_dict, scene_dict, simple_scene, write_scene_and_plans
from tests.helpers import run_cli as run


@pytest.fixture
def files(tmp_path):
    return write_scene_and_plans(tmp_path)


def test_scenes_writes_valid_file(capsys, tmp_path):
    out = tmp_path / "s.json"
    code, stdout, _ = run(capsys, "scenes", "--difficulty", "complex", "--type", "angled", "--count", "3",
                          "--seed", "7", "--out", str(out))
    assert code == 0 and "3 scenes" in stdout
    from multipark.io import read_scenes
    scenes = read_scenes(out)
    assert len(scenes) == 3 and all(s.slot_type == "angled" and s.difficulty == "complex" for s in scenes)


@pytest.mark.parametrize("args", [
    ["scenes", "--difficulty", "hard", "--count", "2", "--out", "x.json"],
    ["scenes", "--difficulty", "normal", "--type", "diagonal", "--count", "2", "--out", "x.json"],
    ["scenes", "--difficulty", "normal", "--count", "0", "--out", "x.json"],
    ["scenes", "--difficulty", "normal", "--count", "-3", "--out", "x.json"],
    ["scenes", "--difficulty", "normal", "--count", "2", "--out", "/nonexistent-dir/x.json"],
    ["scenes", "--difficulty", "normal", "--count", "2"],
    ["nosuchverb"],
])
def test_bad_arguments(capsys, args):
    assert_one_line_error(*run(capsys, *args)[::2])


def test_show_and_evaluate(capsys, files, tmp_path):
    s, p = files
    code, _, err = run(capsys, "show", str(s), "--plans", str(p), "--out", str(tmp_path / "x.png"))
    assert code == 0, err
    assert (tmp_path / "x.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code, out, err = run(capsys, "evaluate", str(s), str(p), "--out", str(tmp_path / "m.json"), "--no-progress")
    assert code == 0, err
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["overall"]["scenes"] == 1 and "normal" in m["by_difficulty"]
    assert "overall" in out


def test_bad_files(capsys, files, tmp_path):
    s, p = files
    missing = tmp_path / "missing.json"
    assert_one_line_error(*run(capsys, "show", str(missing), "--out", str(tmp_path / "x.png"))[::2])
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    code, _, err = run(capsys, "evaluate", str(bad), str(p))
    assert_one_line_error(code, err)
    assert "bad.json" in err
    d = {"version": 1, "scenes": [scene_dict()]}
    d["scenes"][0]["obstacles"][0]["polygon"] = [[0, 0], [1, 0]]
    bad.write_text(json.dumps(d))
    code, _, err = run(capsys, "show", str(bad), "--out", str(tmp_path / "x.png"))
    assert_one_line_error(code, err)
    assert "obstacles[0].polygon" in err and "test-000" in err
    assert_one_line_error(*run(capsys, "show", str(s), "--out", str(tmp_path / "nodir" / "x.png"))[::2])
    assert_one_line_error(*run(capsys, "show", str(s), "--index", "5", "--out", str(tmp_path / "x.png"))[::2])


def test_evaluate_refuses_plan_for_unknown_scene(capsys, files, tmp_path):
    s, _ = files
    d = plan_file_dict(simple_scene("other-scene"))
    p = tmp_path / "p2.json"
    p.write_text(json.dumps(d))
    code, _, err = run(capsys, "evaluate", str(s), str(p), "--no-progress")
    assert_one_line_error(code, err)
    assert "other-scene" in err and "p2.json" in err


def test_demo(capsys, tmp_path):
    from pathlib import Path

    import multipark

    shipped = Path(multipark.__file__).resolve().parent / "assets" / "multipark_default.pt"
    assert shipped.is_file(), f"the shipped checkpoint is missing: {shipped}"
    code, out, err = run(capsys, "demo", "--out", str(tmp_path / "demo"))
    assert code == 0, err
    assert (tmp_path / "demo" / "plans-expert.png").exists() and "overall" in out
    assert (tmp_path / "demo" / "plans-multipark.png").exists()


def test_console_entry_point_help():
    r = subprocess.run([sys.executable, "-m", "multipark", "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "scenes" in r.stdout and "evaluate" in r.stdout


def test_expert_plans_and_reports_unsolvable_scenes(capsys, tmp_path):
    from multipark.io import read_plans
    from multipark.scenes.model import Obstacle
    from tests.helpers import box

    good = simple_scene("good")
    walled = simple_scene("walled")  # a wall across the slot entrance: the target cannot be reached
    walled.obstacles.append(Obstacle("wall", box(0.0, 0.4, 4.0, 0.3)))
    f = tmp_path / "s.json"
    from multipark.io import write_scenes
    write_scenes(f, [good, walled])
    code, out, err = run(capsys, "expert", str(f), "--out", str(tmp_path / "p.json"), "--time-limit", "2",
                         "--no-progress")
    assert code == 0, err
    plans = {p.scene_id: p for p in read_plans(tmp_path / "p.json").plans}
    assert plans["good"].ok and plans["good"].path is not None
    assert not plans["walled"].ok and plans["walled"].error
    code, out, err = run(capsys, "evaluate", str(f), str(tmp_path / "p.json"), "--no-progress")
    assert code == 0 and "50.0%" in out  # one of two scenes parked
