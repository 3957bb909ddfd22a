"""Scene and plan JSON v1: round trips, clean refusals naming file/scene/field, atomic writes."""

import copy
import json
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from multipark.io import InputError, read_plans, read_scenes, write_plans, write_scenes
from multipark.io.plan_io import plan_from_dict
from multipark.io.scene_io import scene_from_dict
from tests.helpers import plan_file_dict, scene_dict, simple_scene


def _write(path, obj):
    path.write_text(json.dumps(obj))
    return path


def test_scene_roundtrip(tmp_path):
    s = simple_scene()
    write_scenes(tmp_path / "s.json", [s])
    (r,) = read_scenes(tmp_path / "s.json")
    assert r.id == s.id and r.difficulty == s.difficulty
    assert np.allclose(r.start, s.start) and np.allclose(r.target.corners, s.target.corners)
    assert len(r.obstacles) == 3 and r.obstacles[2].kind == "wall"
    assert [sl.occupied for sl in r.slots] == [True, False, True]
    assert r.to_dict() == s.to_dict()


def test_plan_roundtrip(tmp_path):
    s = simple_scene()
    pf = read_plans(_write(tmp_path / "p.json", plan_file_dict(s)))
    write_plans(tmp_path / "q.json", pf)
    assert read_plans(tmp_path / "q.json").to_dict() == pf.to_dict()
    assert pf.plans[0].path.segments[0].gear == 1


def _scene_file(mutate):
    d = {"version": 1, "scenes": [scene_dict("a-1"), scene_dict("a-2")]}
    mutate(d)
    return d


@pytest.mark.parametrize("mutate, field, scene", [
    (lambda d: d.update(version=3), "version", None),
    (lambda d: d["scenes"][1].pop("start"), "start", "a-2"),
    (lambda d: d["scenes"][0]["target"].update(pose=[1, 2]), "target.pose", "a-1"),
    (lambda d: d["scenes"][1]["obstacles"][0].update(polygon=[[0, 0], [1, 1]]), "obstacles[0].polygon", "a-2"),
    (lambda d: d["scenes"][0]["obstacles"][1].update(polygon=[[0, 0], [2, 2], [2, 0], [0, 2]]),
     "obstacles[1].polygon", "a-1"),
    (lambda d: d["scenes"][0].update(difficulty="hard"), "difficulty", "a-1"),
    (lambda d: d["scenes"][0]["obstacles"][0].update(kind="tree"), "obstacles[0].kind", "a-1"),
    (lambda d: d["scenes"][1]["start"].__setitem__(0, "x"), "start[0]", "a-2"),
    (lambda d: d["scenes"][1].update(bounds=[5, 0, 1, 1]), "bounds", "a-2"),
    (lambda d: d["scenes"][1].update(id="a-1"), "id", "a-1"),
])
def test_bad_scene_files_name_file_scene_field(tmp_path, mutate, field, scene):
    f = _write(tmp_path / "bad.json", _scene_file(mutate))
    with pytest.raises(InputError) as e:
        read_scenes(f)
    msg = str(e.value)
    assert "\n" not in msg and str(f) in msg and repr(field) in msg
    if scene:
        assert repr(scene) in msg


def test_non_finite_numbers_refused(tmp_path):
    text = json.dumps(_scene_file(lambda d: None)).replace("-6.0, 3.0", "NaN, 3.0", 1)
    f = tmp_path / "nan.json"
    f.write_text(text)
    with pytest.raises(InputError, match="non-finite"):
        read_scenes(f)
    f.write_text(json.dumps(_scene_file(lambda d: None)).replace("-6.0, 3.0", "1e999, 3.0", 1))
    with pytest.raises(InputError, match="non-finite"):
        read_scenes(f)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_scenes(tmp_path / "nope.json")
    f = tmp_path / "broken.json"
    f.write_text('{"version": 1, "scenes": [')
    with pytest.raises(InputError, match="malformed JSON"):
        read_scenes(f)


def test_unknown_gear_refused(tmp_path):
    d = plan_file_dict(simple_scene())
    d["plans"][0]["path"]["segments"][0]["gear"] = 0
    with pytest.raises(InputError) as e:
        read_plans(_write(tmp_path / "p.json", d))
    assert "path.segments[0].gear" in str(e.value) and "test-000" in str(e.value)


def test_ok_plan_needs_path():
    with pytest.raises(InputError, match="path"):
        plan_from_dict({"scene_id": "x", "ok": True})
    p = plan_from_dict({"scene_id": "x", "ok": False, "error": "time limit"})
    assert p.path is None and p.error == "time limit"


def test_reading_never_modifies(tmp_path):
    f = _write(tmp_path / "s.json", _scene_file(lambda d: None))
    before = (f.read_bytes(), os.stat(f).st_mtime_ns)
    read_scenes(f)
    assert (f.read_bytes(), os.stat(f).st_mtime_ns) == before


def test_atomic_write_keeps_old_file_on_failure(tmp_path):
    f = tmp_path / "s.json"
    write_scenes(f, [simple_scene()])
    before = f.read_bytes()
    bad = simple_scene()
    bad.start = np.array([np.nan, 0.0, 0.0])
    with pytest.raises(ValueError):
        write_scenes(f, [bad])
    assert f.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["s.json"]  # no temporary left behind


# --- random corruption: refused cleanly or accepted, never a crash -----------------------------

def _leaves(obj, path=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _leaves(v, path + (i,))
    yield path


json_values = st.recursive(st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=4),
                           lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=3), c, max_size=3),
                           max_leaves=5)


@settings(max_examples=150, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_random_corruption_is_refused_cleanly(data):
    base = {"version": 1, "scenes": [scene_dict("a-1")]}
    paths = list(_leaves(base))
    obj = copy.deepcopy(base)
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from(paths))
        action = data.draw(st.sampled_from(["replace", "delete"]))
        if not path:
            obj = data.draw(json_values)
            continue
        parent = obj
        try:
            for k in path[:-1]:
                parent = parent[k]
            if action == "delete" and isinstance(parent, dict):
                parent.pop(path[-1], None)
            else:
                parent[path[-1]] = data.draw(json_values)
        except (KeyError, IndexError, TypeError):
            pass
    try:
        from multipark.io.scene_io import scenes_from_obj
        scenes, _ = scenes_from_obj(obj, file="x.json")
    except InputError as e:
        assert "\n" not in str(e) and str(e).startswith("x.json")
    else:
        for s in scenes:
            assert np.all(np.isfinite(s.start))


@settings(max_examples=100)
@given(st.binary(max_size=200))
def test_random_bytes_refused_cleanly(tmp_path_factory, blob):
    f = tmp_path_factory.mktemp("rb") / "x.json"
    f.write_bytes(blob)
    with pytest.raises(InputError):
        read_scenes(f)
    with pytest.raises(InputError):
        read_plans(f)


def test_scene_from_dict_rejects_non_objects():
    with pytest.raises(InputError):
        scene_from_dict([1, 2, 3])


def test_atomic_writes_get_the_usual_file_permissions(tmp_path):
    import os
    import stat

    from multipark.io.atomic import write_bytes_atomic

    write_bytes_atomic(tmp_path / "a.bin", b"x")
    mask = os.umask(0o022)
    os.umask(mask)
    assert stat.S_IMODE((tmp_path / "a.bin").stat().st_mode) == 0o666 & ~mask
