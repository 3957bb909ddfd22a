"""Movers (scene v2): interpolation, rectangles, files (v1 unchanged, v2 round trip, refusals), the generator."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely

from multipark.io import InputError, read_scenes, write_scenes
from multipark.scenes.generator import generate_scenes
from multipark.scenes.movers import MOVER_KINDS, Mover, add_movers, likely_path
from tests.helpers import run_cli, scene_dict, simple_scene


def _walker() -> Mover:
    """A pedestrian walking +x from (0, 0) at 1 m/s during [1, 3] s, then turning across ±π until 4 s."""
    return Mover("pedestrian", [0.5, 0.4], [[1.0, 0.0, 0.0, 3.0], [3.0, 2.0, 0.0, 3.0], [4.0, 2.0, 1.0, -3.0]])


def test_pose_interpolation_and_absence():
    m = _walker()
    assert np.allclose(m.pose_at(2.0), [1.0, 0.0, 3.0])
    assert np.allclose(m.pose_at(1.0), [0.0, 0.0, 3.0]) and np.allclose(m.pose_at(4.0), [2.0, 1.0, -3.0])
    mid = m.pose_at(3.5)  # 3.0 -> -3.0 the short way, through ±π
    assert np.allclose(mid[:2], [2.0, 0.5])
    assert math.isclose(abs(mid[2]), math.pi, abs_tol=1e-9)
    for t in (0.999, 4.001, -5.0, 100.0):
        assert m.pose_at(t) is None and m.polygon_at(t) is None and m.speed_at(t) is None
    poses, present = m.poses_at([0.0, 2.0, 5.0])
    assert present.tolist() == [False, True, False] and np.isnan(poses[0]).all() and np.isnan(poses[2]).all()


def test_speed_per_interval():
    m = _walker()
    assert m.speed_at(1.5) == pytest.approx(1.0) and m.speed_at(3.0) == pytest.approx(1.0)  # the interval from 3 s
    assert m.speed_at(4.0) == pytest.approx(1.0) and m.speed_at(2.999) == pytest.approx(1.0)
    assert Mover("car", [4.5, 1.8], [[0, 0, 0, 0], [2, 0, 0, 0]]).speed_at(1.0) == 0.0


def test_polygon_is_the_rectangle_at_the_pose():
    m = Mover("car", [4.0, 2.0], [[0.0, 10.0, 5.0, math.pi / 2], [1.0, 10.0, 6.0, math.pi / 2]])
    poly = m.polygon_at(0.5)
    assert poly.shape == (4, 2)
    assert np.allclose(poly.mean(axis=0), [10.0, 5.5])
    assert shapely.Polygon(poly).area == pytest.approx(8.0)
    assert np.allclose(np.sort(poly[:, 0]), [9.0, 9.0, 11.0, 11.0])  # long side along y
    assert np.allclose(np.sort(poly[:, 1]), [3.5, 3.5, 7.5, 7.5])
    assert shapely.Polygon(poly).exterior.is_ccw


@pytest.mark.parametrize("kind, size, trajectory", [
    ("bicycle", [1, 1], [[0, 0, 0, 0], [1, 0, 0, 0]]),
    ("car", [0, 1], [[0, 0, 0, 0], [1, 0, 0, 0]]),
    ("car", [1, 1], [[0, 0, 0, 0], [0, 1, 0, 0]]),
    ("car", [1, 1], [[0, 0, 0], [1, 0, 0]]),
    ("car", [1, 1], [[0, 0, 0, 0]]),
    ("car", [1, 1], [[0, 0, 0, 0], [1, np.nan, 0, 0]]),
])
def test_mover_refuses_bad_values(kind, size, trajectory):
    with pytest.raises(ValueError):
        Mover(kind, size, trajectory)


def test_v1_files_round_trip_byte_identically(tmp_path):
    f = tmp_path / "s.json"
    write_scenes(f, [simple_scene("a"), simple_scene("b")], extra={"generator": {"seed": 1}})
    obj = json.loads(f.read_text())
    assert obj["version"] == 1 and all(s["version"] == 1 and "movers" not in s for s in obj["scenes"])
    scenes = read_scenes(f)
    assert all(s.movers == [] and "movers" not in s.extra for s in scenes)
    g = tmp_path / "t.json"
    write_scenes(g, scenes, extra={"generator": {"seed": 1}})
    assert g.read_bytes() == f.read_bytes()


def _with_movers(sid: str = "m-1"):
    s = simple_scene(sid)
    s.movers = [_walker(), Mover("car", [4.5, 1.8], [[0.0, -8.0, 1.5, 0.0], [6.0, 8.0, 1.5, 0.0]])]
    s.extra = {"note": "kept"}
    return s


def test_v2_round_trip(tmp_path):
    f = tmp_path / "s.json"
    write_scenes(f, [simple_scene("plain"), _with_movers()])
    obj = json.loads(f.read_text())
    assert obj["version"] == 2
    plain, moving = obj["scenes"]
    assert plain["version"] == 1 and "movers" not in plain
    assert moving["version"] == 2 and [m["kind"] for m in moving["movers"]] == ["pedestrian", "car"]
    assert moving["movers"][0]["size"] == [0.5, 0.4] and len(moving["movers"][0]["trajectory"][0]) == 4
    a, b = read_scenes(f)
    assert a.movers == [] and len(b.movers) == 2 and b.extra == {"note": "kept"}
    for m, w in zip(b.movers, _with_movers().movers):
        assert m.kind == w.kind and np.allclose(m.size, w.size) and np.allclose(m.trajectory, w.trajectory)
    assert np.allclose(b.movers[0].pose_at(3.5)[:2], [2.0, 0.5])
    g = tmp_path / "t.json"
    write_scenes(g, [a, b])
    assert g.read_bytes() == f.read_bytes()


def _movers_file(mutate) -> dict:
    d = {"version": 2, "scenes": [scene_dict("a-1"), _with_movers("a-2").to_dict()]}
    mutate(d["scenes"][1]["movers"])
    return d


@pytest.mark.parametrize("mutate, field", [
    (lambda ms: ms[0].update(kind="bicycle"), "movers[0].kind"),
    (lambda ms: ms[1].pop("size"), "movers[1].size"),
    (lambda ms: ms[1].update(size=[4.5, 0.0]), "movers[1].size[1]"),
    (lambda ms: ms[0].update(size=[-1.0, 0.5]), "movers[0].size[0]"),
    (lambda ms: ms[0].update(size=[1.0]), "movers[0].size"),
    (lambda ms: ms[0]["trajectory"][1].__setitem__(0, 1.0), "movers[0].trajectory[1][0]"),
    (lambda ms: ms[0]["trajectory"][2].__setitem__(0, 2.0), "movers[0].trajectory[2][0]"),
    (lambda ms: ms[1]["trajectory"][1].pop(), "movers[1].trajectory[1]"),
    (lambda ms: ms[1]["trajectory"][0].append(0.0), "movers[1].trajectory[0]"),
    (lambda ms: ms[1].update(trajectory=[[0.0, 1.0, 2.0, 0.0]]), "movers[1].trajectory"),
    (lambda ms: ms[0]["trajectory"][0].__setitem__(2, "y"), "movers[0].trajectory[0][2]"),
    (lambda ms: ms.append("a pedestrian"), "movers[2]"),
    (lambda ms: ms[0].update(trajectory="soon"), "movers[0].trajectory"),
])
def test_bad_movers_are_refused_naming_file_scene_field(tmp_path, mutate, field):
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(_movers_file(mutate)))
    with pytest.raises(InputError) as e:
        read_scenes(f)
    msg = str(e.value)
    assert "\n" not in msg and str(f) in msg and repr("a-2") in msg and repr(field) in msg, msg


def test_non_finite_mover_numbers_and_bad_versions_refused(tmp_path):
    f = tmp_path / "bad.json"
    text = json.dumps(_movers_file(lambda ms: ms[1]["trajectory"][1].__setitem__(1, 12345.5)))
    f.write_text(text.replace("12345.5", "NaN"))
    with pytest.raises(InputError, match="non-finite"):  # refused by the JSON reader
        read_scenes(f)
    f.write_text(text.replace("12345.5", "1e999"))
    with pytest.raises(InputError, match="non-finite") as e:
        read_scenes(f)
    assert "'movers[1].trajectory[1][1]'" in str(e.value) and "'a-2'" in str(e.value)
    f.write_text(json.dumps(_movers_file(lambda ms: None)).replace('{"version": 2, "scenes"', '{"version": 3, "scenes"'))
    with pytest.raises(InputError, match="version") as e:
        read_scenes(f)
    d = _movers_file(lambda ms: None)
    d["scenes"][1]["version"] = 7
    f.write_text(json.dumps(d))
    with pytest.raises(InputError, match="version") as e:
        read_scenes(f)
    assert "a-2" in str(e.value)
    d = _movers_file(lambda ms: None)
    d["scenes"][1]["movers"] = {"kind": "car"}
    f.write_text(json.dumps(d))
    with pytest.raises(InputError, match="expected a list"):
        read_scenes(f)


@pytest.fixture(scope="module")
def generated():
    return [s for t in ("perpendicular", "parallel", "angled") for s in generate_scenes("complex", t, 3, 4)]


def _crosses(m: Mover, lines: np.ndarray) -> bool:
    path = shapely.LineString(m.trajectory[:, 1:3])
    return any(path.intersects(shapely.LineString(seg)) for seg in lines)


def test_add_movers_is_seeded_and_crosses_the_likely_path(generated):
    for i, scene in enumerate(generated):
        a = add_movers(scene, np.random.default_rng([3, i]), 3)
        b = add_movers(scene, np.random.default_rng([3, i]), 3)
        c = add_movers(scene, np.random.default_rng([4, i]), 3)
        assert scene.movers == []  # the input is not changed
        assert [m.to_dict() for m in a.movers] == [m.to_dict() for m in b.movers]
        assert [m.to_dict() for m in a.movers] != [m.to_dict() for m in c.movers]
        assert a.to_dict()["version"] == 2 and len(a.movers) == 3
        lines = likely_path(scene)
        start_fp = shapely.Polygon(scene.vehicle.footprint(scene.start))
        obstacles = shapely.union_all([shapely.Polygon(o.polygon) for o in scene.obstacles])
        for m in a.movers:
            assert m.kind in MOVER_KINDS
            assert _crosses(m, lines), (scene.id, m.trajectory)
            t_c = m.trajectory[1, 0]  # the crossing point's row
            assert 5.0 <= t_c <= 15.0 and m.start_time >= 0.0
            v = m.speed_at(t_c)
            assert (1.0 <= v <= 1.6) if m.kind == "pedestrian" else (1.5 <= v <= 15 / 3.6)
            times = np.linspace(m.start_time, m.end_time, 50)
            polys, _ = m.polygons_at(times)
            rects = shapely.polygons(polys)
            assert not shapely.intersects(rects, start_fp).any()  # neither at its start nor later
            assert not shapely.intersects(rects, obstacles).any()


def test_add_movers_mixes_kinds_and_keeps_existing_movers(generated):
    scene = add_movers(generated[0], np.random.default_rng(0), 1)
    more = add_movers(scene, np.random.default_rng(1), 2)
    assert more.movers[0] is scene.movers[0] and len(more.movers) == 3
    kinds = {m.kind for i, s in enumerate(generated) for m in add_movers(s, np.random.default_rng(i), 4,
                                                                          car_share=0.9).movers}
    assert kinds == {"pedestrian", "car"}
    assert add_movers(generated[0], np.random.default_rng(0), 0).movers == []
    with pytest.raises(ValueError):
        add_movers(generated[0], np.random.default_rng(0), -1)


def test_scenes_verb_adds_movers(tmp_path, capsys):
    plain, moving = tmp_path / "plain.json", tmp_path / "moving.json"
    args = ["scenes", "--difficulty", "normal", "--type", "perpendicular", "--count", "2", "--seed", "5"]
    assert run_cli(capsys, *args, "--out", plain)[0] == 0
    assert run_cli(capsys, *args, "--movers", "2", "--out", moving)[0] == 0
    p, m = json.loads(plain.read_text()), json.loads(moving.read_text())
    assert p["version"] == 1 and "movers" not in p["generator"] and all("movers" not in s for s in p["scenes"])
    assert m["version"] == 2 and m["generator"]["movers"] == 2
    assert all(len(s["movers"]) == 2 for s in m["scenes"])
    for s in m["scenes"]:  # the static scene is the same
        s.pop("movers")
        s["version"] = 1
    assert m["scenes"] == p["scenes"]
    again = tmp_path / "again.json"
    assert run_cli(capsys, *args, "--movers", "2", "--out", again)[0] == 0
    assert again.read_bytes() == moving.read_bytes()
    assert len(read_scenes(moving)[1].movers) == 2
