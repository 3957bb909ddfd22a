"""The paper's metrics: validity, per-scene scores, aggregation, evaluation and the table."""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely

from multipark.checks import cover_rate, path_problems
from multipark.geometry import compose, integrate_chunk, wrap_angle
from multipark.io import InputError, read_scenes
from multipark.metrics import aggregate, evaluate, format_table, score_plan
from multipark.plan import Path, Plan, PlanFile, Segment
from multipark.scenes.model import Obstacle, Scene, Target
from multipark.vehicle import DEFAULT_VEHICLE

KMAX = DEFAULT_VEHICLE.max_curvature


def box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def slot_around(pose: np.ndarray, margin: float = 0.3) -> np.ndarray:
    """The parked footprint grown by ``margin`` (a rectangle, ``(4, 2)``)."""
    grown = shapely.Polygon(DEFAULT_VEHICLE.footprint(pose)).buffer(margin, join_style="mitre")
    return np.asarray(grown.exterior.coords)[:-1]


def make_scene(start, target, obstacles=(), sid: str = "s0", difficulty: str = "normal") -> Scene:
    target = np.asarray(target, dtype=float)
    return Scene(id=sid, difficulty=difficulty, slot_type="perpendicular", start=np.asarray(start, dtype=float),
                 target=Target(pose=target, corners=slot_around(target)),
                 obstacles=[Obstacle(kind="box", polygon=p) for p in obstacles])


def straight(x0: float, x1: float, n: int, yaw: float = 0.0) -> np.ndarray:
    return np.column_stack([np.linspace(x0, x1, n), np.zeros(n), np.full(n, yaw)])


def one_segment(poses: np.ndarray, gear: int = 1) -> Path:
    return Path([Segment(gear, poses)])


# ---------------------------------------------------------------- validity

def arc_path(start, kappas: list[float], gears: list[int], pieces: int = 16, ds: float = 0.5) -> Path:
    segs, pose = [], np.asarray(start, dtype=float)
    for k, g in zip(kappas, gears):
        poses = integrate_chunk(pose, ds, np.full(pieces, k), g)
        segs.append(Segment(g, poses))
        pose = poses[-1]
    return Path(segs)


def test_valid_arcs_and_cusp_pass() -> None:
    start = np.array([1.0, -2.0, 0.4])
    scene = make_scene(start, [10, 0, 0])
    assert path_problems(arc_path(start, [0.95 * KMAX], [-1]), scene) == []
    assert path_problems(arc_path(start, [0.95 * KMAX, -0.95 * KMAX, 0.0], [-1, 1, -1]), scene) == []
    # a short last segment (0.3 m, shorter than the 0.5 m window) at full curvature
    path = arc_path(start, [-0.95 * KMAX], [1])
    last = path.final_pose()
    path.segments.append(Segment(-1, integrate_chunk(last, 0.1, np.full(3, 0.95 * KMAX), -1)))
    assert path_problems(path, scene) == []
    # within the 15 % tolerance, and yaw wrapping across ±pi inside a segment
    loop = arc_path(start, [1.1 * KMAX], [1], pieces=60)
    loop.segments[0].poses[:, 2] = wrap_angle(loop.segments[0].poses[:, 2])
    assert path_problems(loop, scene) == []


def test_tight_curvature_is_flagged() -> None:
    start = np.zeros(3)
    problems = path_problems(arc_path(start, [0.5 * KMAX, -1.3 * KMAX], [1, -1]), make_scene(start, [10, 0, 0]))
    assert len(problems) == 1 and "segment 1" in problems[0] and "curvature" in problems[0]


def test_kink_inside_a_segment_is_flagged() -> None:
    poses = straight(0, 5, 11)
    poses[6:, 2] = 0.2  # a 0.2 rad heading jump between two 0.5 m steps
    problems = path_problems(one_segment(poses), make_scene(poses[0], [10, 0, 0]))
    assert any("segment 0" in p and "curvature" in p for p in problems)


def test_wrong_start_is_flagged() -> None:
    path = one_segment(straight(0, 5, 11))
    assert path_problems(path, make_scene([0, 0, 0], [10, 0, 0])) == []
    assert path_problems(path, make_scene([0.0005, 0, 0.0005], [10, 0, 0])) == []
    problems = path_problems(path, make_scene([0.05, 0, 0], [10, 0, 0]))
    assert len(problems) == 1 and "start" in problems[0] and "segment 0" in problems[0]
    assert path_problems(path, make_scene([0, 0, 0.01], [10, 0, 0])) != []


def test_disjoint_segments_are_flagged() -> None:
    a = straight(0, 5, 11)
    b = straight(5.2, 3, 6)
    problems = path_problems(Path([Segment(1, a), Segment(-1, b)]), make_scene(a[0], [10, 0, 0]))
    assert len(problems) == 1 and "segment 1" in problems[0] and "segment 0's last" in problems[0]


def test_same_gear_twice_is_flagged() -> None:
    a, b = straight(0, 5, 11), straight(5, 8, 7)
    problems = path_problems(Path([Segment(1, a), Segment(1, b)]), make_scene(a[0], [10, 0, 0]))
    assert len(problems) == 1 and "segment 1" in problems[0] and "same gear" in problems[0]


def test_sparse_waypoints_are_flagged() -> None:
    problems = path_problems(one_segment(straight(0, 4, 6)), make_scene([0, 0, 0], [10, 0, 0]))  # 0.8 m apart
    assert len(problems) == 1 and "segment 0" in problems[0] and "0.800 m apart" in problems[0]
    assert path_problems(one_segment(straight(0, 5, 11)), make_scene([0, 0, 0], [10, 0, 0])) == []


def test_motion_against_the_gear_is_flagged() -> None:
    scene = make_scene([5, 0, 0], [10, 0, 0])
    backward = straight(5, 0, 11)  # heading +x, moving -x
    assert path_problems(one_segment(backward, gear=-1), scene) == []
    problems = path_problems(one_segment(backward, gear=1), scene)
    assert len(problems) == 1 and "against its gear" in problems[0] and "segment 0" in problems[0]
    sideways = np.column_stack([np.full(6, 5.0), np.linspace(0, 2.5, 6), np.zeros(6)])
    problems = path_problems(one_segment(sideways), scene)
    assert len(problems) == 1 and "off its heading" in problems[0]


def test_tiny_steps_are_ignored() -> None:
    poses = straight(0, 5, 11)
    poses = np.insert(poses, 3, poses[3] + [-0.0004, 0.0, 0.0], axis=0)  # 0.4 mm jitter backwards
    assert path_problems(one_segment(poses), make_scene([0, 0, 0], [10, 0, 0])) == []


# ---------------------------------------------------------------- per-scene scores

def test_path_ending_at_target_is_a_success() -> None:
    scene = make_scene([0, 0, 0], [10, 0, 0])
    row = score_plan(scene, Plan(scene_id="s0", ok=True, time_ms=3.0, path=one_segment(straight(0, 10, 21))))
    assert row["planned"] and row["valid"] and row["success"] and not row["collision"]
    assert row["long_offset"] == pytest.approx(0, abs=1e-12)
    assert row["lat_offset"] == pytest.approx(0, abs=1e-12)
    assert row["orie_offset_deg"] == pytest.approx(0, abs=1e-12)
    assert row["cover_rate"] == pytest.approx(1.0)
    assert row["poses"] == 101 and row["colliding_poses"] == 0
    assert row["path_length"] == pytest.approx(10.0) and row["gear_shifts"] == 0 and row["time_ms"] == 3.0


def test_offsets_are_in_the_target_frame() -> None:
    target = np.array([10.0, 5.0, 0.7])
    final = compose(target, [0.3, -0.2, 0.05])
    first = compose(final, [-0.4, 0.0, 0.0])
    scene = make_scene(first, target)
    row = score_plan(scene, Plan(scene_id="s0", ok=True, path=one_segment(np.stack([first, final]))))
    assert row["long_offset"] == pytest.approx(0.3)
    assert row["lat_offset"] == pytest.approx(0.2)
    assert row["orie_offset_deg"] == pytest.approx(np.degrees(0.05))
    assert row["valid"]


def test_cover_rate_of_a_lateral_shift() -> None:
    target = np.array([3.0, -2.0, 1.2])
    scene = make_scene(target, target)
    # slot half width 0.97 + 0.3 = 1.27; a 1 m shift leaves 1.27 - 0.03 = 1.24 of 1.94 m inside
    assert cover_rate(scene, compose(target, [0.0, 1.0, 0.0])) == pytest.approx(1.24 / 1.94)
    assert cover_rate(scene, compose(target, [0.0, 0.0, np.pi])) < 0.9
    final = compose(target, [0.0, 1.0, 0.0])
    row = score_plan(make_scene(final, target), Plan(scene_id="s0", ok=True, path=one_segment(final[None])))
    assert row["valid"] and not row["collision"] and not row["success"]


def test_collision_through_an_obstacle() -> None:
    obstacle = box(6.0, -0.2, 6.4, 0.2)
    scene = make_scene([0, 0, 0], [10, 0, 0], obstacles=[obstacle])
    row = score_plan(scene, Plan(scene_id="s0", ok=True, path=one_segment(straight(0, 10, 21))))
    x = np.linspace(0, 10, 101)
    want = int(np.sum((x + 3.76 >= 6.0) & (x - 0.93 <= 6.4)))
    assert want == 51
    assert row["collision"] and not row["success"] and row["valid"]
    assert row["poses"] == 101 and row["colliding_poses"] == want
    clean = score_plan(make_scene([0, 0, 0], [10, 0, 0], sid="s1"),
                       Plan(scene_id="s1", ok=True, path=one_segment(straight(0, 10, 21))))
    m = aggregate([row, clean])
    assert m["coll_prop"] == pytest.approx(want / 202)
    assert m["coll_rate"] == pytest.approx(0.5) and m["succ_rate"] == pytest.approx(0.5)


def test_no_plan_and_failed_plan() -> None:
    scene = make_scene([0, 0, 0], [10, 0, 0])
    for plan in (None, Plan(scene_id="s0", ok=False, time_ms=50.0, error="gave up")):
        row = score_plan(scene, plan)
        assert not row["planned"] and not row["success"] and not row["collision"]
        assert row["long_offset"] is None and row["cover_rate"] is None and row["poses"] == 0
    broken = straight(0, 10, 21)
    broken[5, 1] = np.nan
    row = score_plan(scene, Plan(scene_id="s0", ok=True, path=one_segment(broken)))
    assert row["planned"] and not row["valid"] and not row["success"] and row["problems"]
    json.dumps(aggregate([row]), allow_nan=False)


# ---------------------------------------------------------------- aggregation and evaluation

def three_scenes() -> tuple[list[Scene], PlanFile]:
    scenes = [make_scene([0, 0, 0], [10, 0, 0], sid="a"),
              make_scene([0, 0, 0], [10, 0, 0], sid="b", difficulty="complex"),
              make_scene([0, 0, 0], [10, 0, 0], sid="c", difficulty="complex")]
    shifted = straight(0, 10.3, 22)  # ends 0.3 m past the target
    plans = PlanFile(planner="test", plans=[
        Plan(scene_id="a", ok=True, time_ms=10.0, path=one_segment(straight(0, 10, 21))),
        Plan(scene_id="b", ok=True, time_ms=30.0, path=one_segment(shifted)),
        # "c" has no plan
    ])
    return scenes, plans


def test_aggregate_with_unplanned_scenes() -> None:
    scenes, plans = three_scenes()
    rows = [score_plan(s, p) for s, p in zip(scenes, plans.plans + [None])]
    rows.append(score_plan(make_scene([0, 0, 0], [10, 0, 0], sid="d"), Plan(scene_id="d", ok=False, time_ms=99.0)))
    m = aggregate(rows)
    assert m["scenes"] == 4 and m["planned"] == 2
    assert m["long_offset"] == pytest.approx(0.15) and m["lat_offset"] == pytest.approx(0.0)
    assert m["succ_rate"] == pytest.approx(0.5) and m["coll_rate"] == 0.0 and m["coll_prop"] == 0.0
    assert m["no_plan_rate"] == pytest.approx(0.5) and m["valid_rate"] == pytest.approx(0.5)
    assert m["time_ms_median"] == pytest.approx(20.0) and m["time_ms_p95"] == pytest.approx(29.0)
    assert m["gear_shifts"] == 0.0 and m["path_length"] == pytest.approx(10.15)
    none = aggregate(rows[2:])
    assert none["planned"] == 0 and none["succ_rate"] == 0.0
    assert all(none[k] is None for k in ("long_offset", "cover_rate", "coll_prop", "time_ms_median", "gear_shifts"))
    empty = aggregate([])
    assert empty["scenes"] == 0 and empty["succ_rate"] is None
    json.dumps([m, none, empty], allow_nan=False)


def test_evaluate_groups_and_serialises() -> None:
    scenes, plans = three_scenes()
    result = evaluate(scenes, plans, progress=False)
    assert result["planner"] == "test"
    assert list(result["by_difficulty"]) == ["normal", "complex"]
    assert result["overall"]["succ_rate"] == pytest.approx(2 / 3)
    assert result["by_difficulty"]["complex"]["planned"] == 1
    assert result["by_difficulty"]["complex"]["no_plan_rate"] == pytest.approx(0.5)
    assert [r["scene_id"] for r in result["scenes"]] == ["a", "b", "c"]
    assert {"difficulty", "slot_type", "success", "cover_rate", "problems"} <= set(result["scenes"][0])
    json.loads(json.dumps(result, allow_nan=False))
    table = format_table(result)
    lines = table.splitlines()
    assert any(line.startswith("| normal") for line in lines) and lines[-1].startswith("| overall")
    assert "66.7%" in lines[-1] and "succ" in table and "time p95" in table


def test_evaluate_refuses_an_unknown_scene() -> None:
    scenes, plans = three_scenes()
    plans.plans.append(Plan(scene_id="nowhere-7", ok=False))
    with pytest.raises(InputError) as err:
        evaluate(scenes, plans, progress=False)
    assert "nowhere-7" in str(err.value) and "scene_id" in str(err.value)


def test_dlp_targets_are_free_and_covered() -> None:
    from tests.helpers import dlp_file

    scenes = read_scenes(dlp_file())[:20]
    plans = PlanFile(planner="at-target", plans=[
        Plan(scene_id=s.id, ok=True, path=one_segment(np.stack([s.start, s.target.pose]))) for s in scenes])
    result = evaluate(scenes, plans, progress=False)
    assert result["overall"]["cover_rate"] == pytest.approx(1.0)
    assert result["overall"]["long_offset"] == pytest.approx(0.0, abs=1e-9)
    assert list(result["by_difficulty"]) == ["real"]
    json.dumps(result, allow_nan=False)
