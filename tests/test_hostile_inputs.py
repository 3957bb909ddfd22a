"""Inputs a hostile or careless user gives: absurd numbers and sizes, refused in one line (exit 2), never a traceback."""

from __future__ import annotations

import json
import os

import pytest

from tests.helpers import assert_one_line_error, plan_file_dict, run_cli, scene_dict, simple_scene


def fails(capsys, *argv) -> str:
    try:
        code, _, err = run_cli(capsys, *argv)
    except SystemExit as e:  # pragma: no cover - run_cli turns argparse exits into codes
        code, err = e.code, capsys.readouterr().err
    return assert_one_line_error(code, err)


def _scenes(tmp_path, mutate) -> str:
    d = scene_dict()
    mutate(d)
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"version": 1, "scenes": [d]}))
    return str(path)


@pytest.mark.parametrize("field,mutate", [
    ("start[0]", lambda d: d.update(start=[1e300, 3.0, 0.0])),
    ("target.pose[1]", lambda d: d["target"].update(pose=[0.0, -1e300, 1.57])),
    ("obstacles[0].polygon[0][0]", lambda d: d["obstacles"][0]["polygon"][0].__setitem__(0, 1e300)),
    ("bounds", lambda d: d.update(bounds=[-1e4, -6.0, 1e4, 10.0])),
    ("vehicle.wheelbase", lambda d: d.update(vehicle={"wheelbase": 1e300})),
])
@pytest.mark.parametrize("verb", ["plan", "expert", "evaluate", "show"])
def test_extreme_scene_numbers_are_refused(capsys, tmp_path, verb, field, mutate):
    scenes = _scenes(tmp_path, mutate)
    plans = tmp_path / "p.json"
    plans.write_text(json.dumps(plan_file_dict(simple_scene())))
    args = {"plan": ["plan", scenes, "--out", tmp_path / "o.json"],
            "expert": ["expert", scenes, "--out", tmp_path / "o.json"],
            "evaluate": ["evaluate", scenes, plans],
            "show": ["show", scenes, "--out", tmp_path / "o.png"]}[verb]
    line = fails(capsys, *args)
    assert "test-000" in line and field in line


def test_extreme_plan_numbers_are_refused(capsys, tmp_path):
    scenes = _scenes(tmp_path, lambda d: None)
    p = plan_file_dict(simple_scene())
    p["plans"][0]["path"]["segments"][0]["poses"][3][0] = -1e300
    plans = tmp_path / "p.json"
    plans.write_text(json.dumps(p))
    for argv in (["evaluate", scenes, plans], ["show", scenes, "--plans", plans, "--out", tmp_path / "o.png"]):
        assert "poses[3][0]" in fails(capsys, *argv)


@pytest.mark.parametrize("argv,needle", [
    (["scenes", "--difficulty", "normal", "--count", str(10**12), "--out", "s.json"], "at most 100000"),
    (["suites", "--out", "d", "--count", str(10**9)], "at most 10000"),
    (["plan", "s.json", "--out", "p.json", "--beam-segments", "1000000"], "at most 64"),
    (["plan", "s.json", "--out", "p.json", "--top-k", "100000"], "at most 64"),
    (["plan", "s.json", "--out", "p.json", "--beam-width", "100000"], "at most 256"),
    (["plan", "s.json", "--out", "p.json", "--beam-retry", "1000x6x16"], "within 1..256"),
    (["plan", "s.json", "--out", "p.json", "--beam-retry", "wide"], "WIDTHxBRANCHxSEGMENTS"),
    (["expert", "s.json", "--out", "p.json", "--workers", "100000"], "at most 256"),
    (["expert", "s.json", "--out", "p.json", "--time-limit", "1e300"], "at most 3600"),
    (["dataset", "--out", "d", "--scenes", "1" + "0" * 21], "at most 1000000"),
    (["demo", "--seed", str(2**40)], "at most"),
])
def test_counts_and_sizes_have_upper_bounds(capsys, tmp_path, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)
    assert needle in fails(capsys, *argv)


def test_a_full_disk_is_reported_in_one_line(capsys, tmp_path, monkeypatch):
    import errno

    import multipark.io.atomic as atomic

    def no_space(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    scenes = _scenes(tmp_path, lambda d: None)
    monkeypatch.setattr(atomic.os, "fsync", no_space)
    line = fails(capsys, "show", scenes, "--out", tmp_path / "o.png")
    assert "No space left" in line and "o.png" in line
    assert not list(tmp_path.glob("*.tmp")) and not list(tmp_path.glob(".o.png*"))


def test_a_device_is_not_replaced_by_an_output(capsys, tmp_path):
    if not os.path.exists("/dev/null"):
        pytest.skip("no /dev/null")
    scenes = _scenes(tmp_path, lambda d: None)
    assert "not a regular file" in fails(capsys, "show", scenes, "--out", "/dev/null")
    assert not os.path.isfile("/dev/null")
