"""Drive files (DESIGN §2, closed loop): round trip, rounding, and every refusal naming file, scene and field."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from multipark.io.drive_io import Drive, drive_to_dict, read_drives, write_drives
from multipark.io.errors import InputError


def straight_rows(n: int = 21, dt: float = 0.05, speed: float = 1.0) -> np.ndarray:
    """``(n, 7)`` rows of a car driving forward along x from the origin, at rest in the last row."""
    t = dt * np.arange(n)
    v = np.full(n, speed)
    v[-1] = 0.0
    x = speed * t
    return np.column_stack([t, x, np.zeros(n), np.zeros(n), v, np.zeros(n), np.ones(n)])


def make_drive(sid: str = "d-000") -> Drive:
    rows = straight_rows()
    path = {"segments": [{"gear": 1, "poses": [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [1.0, 0.0, 0.0]]}]}
    return Drive(scene_id=sid, ok=True, reason="parked", dt=0.05, trajectory=rows,
                 replans=[{"t": 0.0, "pose": [0.0, 0.0, 0.0], "time_ms": 12.3456789, "why": "start", "ok": True},
                          {"t": 0.5, "pose": rows[10, 1:4].tolist(), "time_ms": 3.0, "why": "drift", "ok": False,
                           "error": "no path", "attempt": 1}],
                 events=[{"t": 0.2, "kind": "yield", "mover": 0}, {"t": 0.4, "kind": "resume", "mover": 0}],
                 plans=[{"t": 0.0, "path": path, "candidates": [{"score": 0.7, **path}]},
                        {"t": 0.5, "path": {"segments": [{"gear": 1, "poses": [[0.5, 0.0, 0.0], [1.0, 0.0, 0.0]]}]}}],
                 extra={"note": "kept"})


@pytest.fixture
def drive_file(tmp_path):
    path = tmp_path / "drives.json"
    write_drives(path, "test-planner", [make_drive("d-000"), make_drive("d-001")], extra={"settings": {"a": 1}})
    return path


def test_round_trip(drive_file):
    planner, drives = read_drives(drive_file)
    assert planner == "test-planner" and [d.scene_id for d in drives] == ["d-000", "d-001"]
    back, orig = drives[0], make_drive()
    np.testing.assert_allclose(back.trajectory, orig.trajectory, atol=1e-5)
    assert back.trajectory.shape == (21, 7) and back.ok and back.reason == "parked" and back.dt == 0.05
    assert back.replans[0]["time_ms"] == 12.34568  # rounded like plan files
    assert back.replans[1] == {**orig.replans[1], "pose": [0.5, 0.0, 0.0]}
    assert back.events == orig.events and back.extra == {"note": "kept"} and back.error is None
    assert back.plans[0]["candidates"][0]["score"] == 0.7
    obj = json.loads(drive_file.read_text())
    assert obj["version"] == 1 and obj["settings"] == {"a": 1}
    assert obj["drives"][0]["trajectory"][3][6] == 1 and isinstance(obj["drives"][0]["trajectory"][3][6], int)
    assert sorted(p.name for p in drive_file.parent.iterdir()) == ["drives.json"]  # no temporary file left
    # written again, the same text
    write_drives(drive_file.parent / "again.json", planner, drives, extra={"settings": {"a": 1}})
    assert (drive_file.parent / "again.json").read_text() == drive_file.read_text()


def test_plan_at_gives_the_latest_plan_at_or_before():
    d = make_drive()
    assert d.plan_at(-0.1) is None
    first, second = d.plan_at(0.3), d.plan_at(0.5)
    assert len(first.path.segments[0].poses) == 3 and len(first.candidates) == 1
    assert len(second.path.segments[0].poses) == 2 and not second.candidates
    assert d.duration == pytest.approx(1.0)


def _with(mutate):
    obj = {"version": 1, "planner": "p", "drives": [drive_to_dict(make_drive())]}
    obj = copy.deepcopy(obj)
    mutate(obj, obj["drives"][0])
    return obj


def _set(key, value):
    def m(obj, d):
        d[key] = value
    return m


def _row(i, j, value):
    def m(obj, d):
        d["trajectory"][i][j] = value
    return m


REFUSALS = [
    (lambda o, d: o.update(version=2), "'version'"),
    (lambda o, d: o.pop("planner"), "'planner'"),
    (lambda o, d: o.update(drives={}), "'drives'"),
    (lambda o, d: d.pop("reason"), "'reason'"),
    (_set("reason", "crashed"), "'reason'"),
    (_set("ok", "yes"), "'ok'"),
    (_set("reason", "timeout"), "'ok'"),  # ok true, but not parked
    (_set("dt", 0), "'dt'"),
    (_set("dt", True), "'dt'"),
    (_set("trajectory", {}), "'trajectory'"),
    (_set("trajectory", []), "'trajectory'"),  # a parked drive without rows
    (lambda o, d: d["trajectory"][1].pop(), "'trajectory[1]'"),
    (_row(2, 3, "x"), "'trajectory[2][3]'"),
    (_row(0, 4, True), "'trajectory[0][4]'"),
    (_row(4, 1, 1e300), "'trajectory[4][1]'"),
    (_row(2, 0, 0.0), "'trajectory[2][0]'"),  # time goes back
    (_row(3, 0, 0.1), "'trajectory[3][0]'"),  # time stands still
    (_row(1, 6, 0), "'trajectory[1][6]'"),
    (_row(1, 6, 2.0), "'trajectory[1][6]'"),
    (_set("replans", {}), "'replans'"),
    (lambda o, d: d["replans"][0].pop("pose"), "'replans[0].pose'"),
    (lambda o, d: d["replans"][0].update(pose=[0, 0]), "'replans[0].pose'"),
    (lambda o, d: d["replans"][0].update(time_ms=-1), "'replans[0].time_ms'"),
    (lambda o, d: d["replans"][1].update(why="bored"), "'replans[1].why'"),
    (lambda o, d: d["replans"][1].update(attempt=-1), "'replans[1].attempt'"),
    (lambda o, d: d["replans"][1].update(ok="no"), "'replans[1].ok'"),
    (lambda o, d: d["replans"][1].update(t=5.0), "'replans[1].t'"),  # after the last row
    (lambda o, d: d["replans"][1].update(t=-0.5), "'replans[1].t'"),
    (lambda o, d: d["events"][0].pop("kind"), "'events[0].kind'"),
    (lambda o, d: d["events"][1].update(t=0.1), "'events[1].t'"),  # before the previous event
    (lambda o, d: d["events"][0].update(mover=-1), "'events[0].mover'"),
    (lambda o, d: d["plans"][0].pop("t"), "'plans[0].t'"),
    (lambda o, d: d["plans"][0]["path"]["segments"][0].update(gear=2), "'plans[0].path.segments[0].gear'"),
    (lambda o, d: d["plans"][0]["candidates"][0].pop("score"), "'plans[0].candidates[0].score'"),
    (lambda o, d: d["plans"][1].update(scene_id="other"), "'plans[1].scene_id'"),
    (_set("error", 3), "'error'"),
]


@pytest.mark.parametrize("mutate, field", REFUSALS)
def test_refusals_name_file_scene_and_field(tmp_path, mutate, field):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_with(mutate)))
    with pytest.raises(InputError) as e:
        read_drives(path)
    msg = str(e.value)
    assert "bad.json" in msg and f"field {field}" in msg and "\n" not in msg, msg
    if "version" not in field and "planner" not in field and "'drives'" not in field:
        assert "scene 'd-000'" in msg, msg


def test_refusals_of_the_file(tmp_path):
    path = tmp_path / "bad.json"
    obj = _with(lambda o, d: None)
    obj["drives"].append(copy.deepcopy(obj["drives"][0]))
    path.write_text(json.dumps(obj))
    with pytest.raises(InputError, match="duplicate drive.*") as e:
        read_drives(path)
    assert "scene 'd-000'" in str(e.value)
    obj["drives"] = [[1, 2]]
    path.write_text(json.dumps(obj))
    with pytest.raises(InputError, match="scene '#0'"):
        read_drives(path)
    text = json.dumps(_with(lambda o, d: None)).replace("[0.1, 0.1,", "[0.1, 1" + "0" * 400 + ",", 1)
    path.write_text(text)
    with pytest.raises(InputError, match="'trajectory"):  # an integer too large for a float: no traceback
        read_drives(path)
    with pytest.raises(InputError, match="no such file"):
        read_drives(tmp_path / "missing.json")


def test_a_no_plan_drive_may_have_no_rows(tmp_path):
    d = Drive(scene_id="n", ok=False, reason="no_plan", dt=0.05, trajectory=np.zeros((0, 7)),
              replans=[{"t": 0.0, "pose": [0, 0, 0], "time_ms": 5.0, "ok": False, "error": "nothing"}], events=[],
              error="nothing")
    write_drives(tmp_path / "n.json", "p", [d])
    _, (back,) = read_drives(tmp_path / "n.json")
    assert back.trajectory.shape == (0, 7) and back.error == "nothing" and back.duration == 0.0


def test_write_refuses_what_would_not_read_back_and_keeps_the_old_file(drive_file):
    before = drive_file.read_text()
    bad = make_drive()
    bad.trajectory = bad.trajectory.copy()
    bad.trajectory[3, 2] = np.nan
    with pytest.raises(InputError, match="trajectory"):
        write_drives(drive_file, "p", [bad])
    bad = make_drive()
    bad.reason = "collision"
    with pytest.raises(InputError, match="'ok'"):
        write_drives(drive_file, "p", [bad])
    with pytest.raises(InputError, match="the file's own"):
        write_drives(drive_file, "p", [make_drive()], extra={"drives": []})
    assert drive_file.read_text() == before
