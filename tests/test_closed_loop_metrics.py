"""Closed-loop metrics (DESIGN §3): the paper's metrics on executed trajectories, movers at their time, and
`multipark evaluate` on a drive file."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import shapely

from multipark.expert import ExpertPlanner
from multipark.io.drive_io import Drive, write_drives
from multipark.io.errors import InputError
from multipark.metrics import evaluate, score_plan
from multipark.metrics.closed_loop import (
    aggregate_drives,
    densify_trajectory,
    drive_metrics,
    evaluate_drives,
    trajectory_problems,
)
from multipark.plan import PlanFile
from multipark.scenes.model import Obstacle
from tests.helpers import assert_one_line_error, box, scene_dict, simple_scene
from tests.helpers import run_cli as run


def rows_through(poses: np.ndarray, gears: np.ndarray | int, speed: float = 1.0, t0: float = 0.0,
                 rest: int = 0) -> np.ndarray:
    """``(N + rest, 7)`` drive rows visiting ``poses`` ``(N, 3)`` at ``speed`` (times from the distance driven),
    at rest at every gear change and at the end, then ``rest`` more rows standing at the last pose (0.05 s apart)."""
    poses = np.asarray(poses, dtype=float)
    gears = np.broadcast_to(np.asarray(gears, dtype=float), (len(poses),)).copy()
    step = np.maximum(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1), 1e-3)
    t = t0 + np.concatenate([[0.0], np.cumsum(step / speed)])
    v = gears * speed
    v[np.flatnonzero(np.diff(gears))] = 0.0  # the row before a gear change stands
    v[-1] = 0.0
    rows = np.column_stack([t, poses, v, np.zeros(len(poses)), gears])
    if rest:
        extra = np.repeat(rows[-1:], rest, axis=0)
        extra[:, 0] = t[-1] + 0.05 * np.arange(1, rest + 1)
        rows = np.vstack([rows, extra])
    return rows


def line(a, b, n: int) -> np.ndarray:
    return np.linspace(np.asarray(a, dtype=float), np.asarray(b, dtype=float), n)


def drive_of(scene, rows, reason: str = "parked", replans=None) -> Drive:
    return Drive(scene_id=scene.id, ok=reason == "parked", reason=reason, dt=0.05, trajectory=rows,
                 replans=replans if replans is not None else [{"t": 0.0, "pose": list(rows[0, 1:4]),
                                                                "time_ms": 10.0, "why": "start"}], events=[])


class StandingMover:
    """A stand-in mover (only ``polygon_at``): a square standing at ``centre`` from ``t_on`` to ``t_off``."""

    kind = "pedestrian"

    def __init__(self, centre, t_on: float, t_off: float, side: float = 0.5):
        self.square = box(centre[0], centre[1], side, side)
        self.t_on, self.t_off = t_on, t_off

    def polygon_at(self, t: float):
        return self.square.copy() if self.t_on <= t <= self.t_off else None


# The slot of simple_scene: between parked cars at x = ±2.8 (1.9 m wide), target pose (0, -3.95, pi/2).
FINAL = np.array([0.1, -3.8, np.pi / 2 + 0.02])


def reverse_in(rest: int = 10) -> np.ndarray:
    """Straight backwards from above the slot into it, ending at FINAL, then standing."""
    return rows_through(line([0.0, 3.0, np.pi / 2], FINAL, 137), -1, rest=rest)


def test_a_trajectory_ending_in_the_slot_succeeds_with_its_offsets():
    scene = simple_scene()
    rows = reverse_in()
    replans = [{"t": 0.0, "pose": [0.0, 3.0, np.pi / 2], "time_ms": 20.0, "why": "start"},
               {"t": 3.0, "pose": list(rows[60, 1:4]), "time_ms": 4.0, "why": "drift"}]
    m = drive_metrics(scene, drive_of(scene, rows, replans=replans))
    assert m["planned"] and m["success"] and m["valid"] and not m["collision"] and not m["mover_collision"]
    assert m["long_offset"] == pytest.approx(0.15, abs=1e-9)
    assert m["lat_offset"] == pytest.approx(0.1, abs=1e-9)
    assert m["orie_offset_deg"] == pytest.approx(np.degrees(0.02), abs=1e-9)
    assert m["cover_rate"] > 0.9
    moving_end = rows[136, 0]  # the first row of the final standstill
    assert m["time_to_park"] == pytest.approx(moving_end) and m["duration"] == pytest.approx(rows[-1, 0])
    assert m["replans"] == 1 and m["plans"] == 2 and m["time_ms"] == 20.0 and m["gear_shifts"] == 0
    assert m["path_length"] == pytest.approx(np.hypot(0.1, 6.8), rel=1e-6)
    feet = [shapely.Polygon(scene.vehicle.footprint(p)) for p in rows[:, 1:4]]
    brute = min(shapely.distance(f, shapely.Polygon(o.polygon)) for f in feet for o in scene.obstacles)
    assert m["min_clearance"] == pytest.approx(brute, abs=1e-9) and 0.5 < m["min_clearance"] < 0.9
    assert m["min_mover_clearance"] is None
    # the same drive ending as a timeout: still scored on where the car stands, but no time to park
    assert drive_metrics(scene, drive_of(scene, rows, reason="timeout"))["time_to_park"] is None


def test_a_trajectory_through_an_obstacle_collides():
    scene = simple_scene()
    rows = rows_through(line([-8.0, -1.0, 0.0], [6.0, -1.0, 0.0], 141), 1)  # through the parked cars' noses
    m = drive_metrics(scene, drive_of(scene, rows, reason="collision"))
    assert m["collision"] and m["obstacle_collision"] and not m["mover_collision"] and not m["success"]
    assert 0 < m["colliding_poses"] < m["poses"] and m["min_clearance"] == 0.0
    agg = aggregate_drives([m])
    assert agg["coll_rate"] == 1.0 and agg["coll_prop"] == m["colliding_poses"] / m["poses"]


def test_collisions_between_rows_are_found_by_densifying():
    scene = simple_scene()
    scene.obstacles = [Obstacle("pillar", box(2.0, 3.0, 0.1, 0.1))]
    rows = rows_through(np.array([[-6.0, 3.0, 0.0], [6.0, 3.0, 0.0]]), 1)  # 12 m in one step
    assert not any(shapely.Polygon(scene.vehicle.footprint(p)).intersects(shapely.Polygon(scene.obstacles[0].polygon))
                   for p in rows[:, 1:4])
    poses, times = densify_trajectory(rows)
    assert len(poses) == 121 and np.allclose(np.diff(poses[:, 0]), 0.1) and np.allclose(times, poses[:, 0] + 6.0)
    m = drive_metrics(scene, drive_of(scene, rows, reason="collision"))
    assert m["collision"] and m["poses"] == 121 and m["colliding_poses"] > 40


def test_a_mover_collides_only_where_it_is_at_that_time():
    scene = simple_scene()
    rows = reverse_in()
    i = 70  # the car's rear axle at row 70: a pedestrian standing right there from t[i] - 0.5 to t[i] + 0.5
    t_hit = rows[i, 0]
    scene.movers = [StandingMover(rows[i, 1:3], t_hit - 0.5, t_hit + 0.5)]
    m = drive_metrics(scene, drive_of(scene, rows))
    assert m["mover_collision"] and m["collision"] and not m["obstacle_collision"] and not m["success"]
    assert m["mover_colliding_poses"] == m["colliding_poses"] > 0 and m["min_mover_clearance"] == 0.0
    assert aggregate_drives([m])["mover_coll_rate"] == 1.0
    # the same path 30 s later: the pedestrian has gone by then
    later = rows.copy()
    later[:, 0] += 30.0
    m = drive_metrics(scene, drive_of(scene, later))
    assert not m["mover_collision"] and not m["collision"] and m["success"]
    assert m["min_mover_clearance"] is None  # it was never there while the car drove
    # standing there in the first half second, while the car has not yet come: near, but no contact
    scene.movers = [StandingMover(rows[i, 1:3], 0.0, 0.5)]
    m = drive_metrics(scene, drive_of(scene, rows))
    assert not m["mover_collision"] and m["min_mover_clearance"] > 1.0
    assert m["min_clearance"] == min(m["min_mover_clearance"], drive_metrics(simple_scene(), drive_of(
        scene, rows))["min_clearance"])


def test_kinematic_problems_fail_the_drive():
    rows = reverse_in()
    assert trajectory_problems(rows) == []
    bad = rows.copy()
    bad[5, 4] = 0.8  # moving forward in reverse gear
    bad[20:, 6] = 1.0  # a gear change while moving (v -1 at row 19), then forward
    bad[20:136, 4] = 1.0
    bad[30:34, 4] = -0.5  # backwards in forward gear
    problems = trajectory_problems(bad)
    assert "row 5 " in problems[0] and "against gear" in problems[0]
    assert "row 20 " in problems[1] and "gear change while moving" in problems[1]
    assert "row 30 " in problems[2] and problems[3] == "and 3 more" and len(problems) == 4
    scene = simple_scene()
    m = drive_metrics(scene, drive_of(scene, bad))
    assert not m["valid"] and not m["success"] and m["problems"] == problems


@pytest.fixture(scope="module")
def expert_plan():
    return ExpertPlanner(time_limit=5.0).plan(simple_scene())


@pytest.mark.parametrize("blocked", [False, True])
def test_replaying_an_expert_plan_agrees_with_its_open_loop_metrics(expert_plan, blocked):
    scene = simple_scene()
    path = expert_plan.path
    if blocked:  # a box across the path's middle, so that both count colliding poses
        mid = path.poses()[len(path.poses()) // 3]
        scene.obstacles.append(Obstacle("box", box(mid[0], mid[1], 0.4, 0.4)))
    rows = rows_through(path.poses(), path.gears())
    drive = drive_of(scene, rows, reason="collision" if blocked else "parked",
                     replans=[{"t": 0.0, "pose": list(scene.start), "time_ms": expert_plan.time_ms, "why": "start"}])
    closed, opened = drive_metrics(scene, drive), score_plan(scene, expert_plan)
    for key in ("success", "valid", "collision", "colliding_poses", "poses", "gear_shifts", "time_ms"):
        assert closed[key] == opened[key], key
    for key in ("long_offset", "lat_offset", "orie_offset_deg", "cover_rate", "path_length"):
        assert closed[key] == pytest.approx(opened[key], abs=1e-9), key
    assert closed["collision"] == blocked and closed["success"] == (not blocked)


def test_evaluate_drives_has_the_open_loop_keys_and_refuses_unknown_scenes(expert_plan):
    scenes = [simple_scene("a"), simple_scene("b"), simple_scene("c")]
    scenes[2].difficulty = "complex"
    drives = [drive_of(scenes[0], reverse_in()),
              drive_of(scenes[2], rows_through(line([-8.0, -1.0, 0.0], [6.0, -1.0, 0.0], 141), 1), "collision")]
    result = evaluate_drives(scenes, "test", drives, progress=False)
    opened = evaluate(scenes, PlanFile("expert", [replace(expert_plan, scene_id="a")]), progress=False)
    assert set(result) >= set(opened) and result["mode"] == "closed_loop"
    closed_keys = {"time_to_park_median", "replans_mean", "min_clearance_median", "mover_coll_rate", "succ_rate_ci"}
    for group in ("overall", "by_difficulty"):
        a = result[group] if group == "overall" else result[group]["normal"]
        b = opened[group] if group == "overall" else opened[group]["normal"]
        assert set(a) >= set(b) | closed_keys
    o = result["overall"]
    assert o["scenes"] == 3 and o["planned"] == 2 and o["succ_rate"] == pytest.approx(1 / 3)
    assert o["coll_rate"] == pytest.approx(1 / 3) and o["no_plan_rate"] == pytest.approx(1 / 3)
    assert o["reasons"] == {"parked": 1, "collision": 1, "no_drive": 1} and o["mover_coll_rate"] == 0.0
    assert o["succ_rate_ci"][0] < 1 / 3 < o["succ_rate_ci"][1]
    assert list(result["by_difficulty"]) == ["normal", "complex"]
    json.dumps(result, allow_nan=False)
    with pytest.raises(InputError, match="scene 'zzz'.*scene_id"):
        evaluate_drives(scenes, "test", [drive_of(simple_scene("zzz"), reverse_in())], progress=False)


def test_evaluate_verb_scores_a_drive_file(capsys, tmp_path):
    scenes = tmp_path / "scenes.json"
    scenes.write_text(json.dumps({"version": 1, "scenes": [scene_dict()]}))
    drives = tmp_path / "drives.json"
    write_drives(drives, "test", [drive_of(simple_scene(), reverse_in())])
    code, out, err = run(capsys, "evaluate", scenes, drives, "--out", tmp_path / "m.json", "--no-progress")
    assert code == 0, err
    m = json.loads((tmp_path / "m.json").read_text())
    assert set(m) >= {"overall", "by_difficulty", "scenes"} and m["overall"]["succ_rate"] == 1.0
    assert m["scenes"][0]["time_to_park"] > 0 and "closed loop" in out and "time to park" in out
    write_drives(drives, "test", [drive_of(simple_scene("elsewhere"), reverse_in())])
    code, _, err = run(capsys, "evaluate", scenes, drives, "--no-progress")
    line_ = assert_one_line_error(code, err)
    assert "drives.json" in line_ and "elsewhere" in line_ and "scene_id" in line_


def _crossing(t_cross: float, y: float):
    """A real mover (scene v2): a pedestrian walking along x at 1 m/s through (0, y) at ``t_cross``."""
    movers = pytest.importorskip("multipark.scenes.movers")
    return movers.Mover(kind="pedestrian", size=[0.5, 0.5],
                        trajectory=[[t_cross - 4.0, -4.0, y, 0.0], [t_cross + 4.0, 4.0, y, 0.0]])


def test_scene_movers_collide_at_their_time():
    rows = reverse_in()
    t30, y30 = rows[30, 0], rows[30, 2]  # the pedestrian crosses the car's rear axle at row 30 ...
    scene = simple_scene()
    scene.movers = [_crossing(t30, y30)]
    m = drive_metrics(scene, drive_of(scene, rows))
    assert m["mover_collision"] and not m["obstacle_collision"] and not m["success"]
    scene.movers = [_crossing(t30 + 7.0, y30)]  # ... or 7 s later, behind the parked car's nose
    m = drive_metrics(scene, drive_of(scene, rows))
    assert not m["mover_collision"] and m["success"] and m["min_mover_clearance"] > 0.0


def test_evaluate_verb_places_the_movers_of_a_v2_scene_file(capsys, tmp_path):
    rows = reverse_in()
    mover = _crossing(rows[30, 0], rows[30, 2])
    d = scene_dict()
    d.update(version=2, movers=[mover.to_dict()])
    scenes = tmp_path / "scenes.json"
    scenes.write_text(json.dumps({"version": 2, "scenes": [d]}))
    drives = tmp_path / "drives.json"
    write_drives(drives, "test", [drive_of(simple_scene(), rows, reason="collision")])
    code, _, err = run(capsys, "evaluate", scenes, drives, "--out", tmp_path / "m.json", "--no-progress")
    assert code == 0, err
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["overall"]["mover_coll_rate"] == 1.0 and m["scenes"][0]["mover_collision"]
