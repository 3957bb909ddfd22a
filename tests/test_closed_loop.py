"""The closed loop: plan, drive, replan from the executed pose (forced stops, gear shifts, drift), collisions, the verb."""

from __future__ import annotations

import json

import numpy as np

from multipark.checks.cover import cover_rate
from multipark.io.drive_io import read_drives
from multipark.io.scene_io import write_scenes
from multipark.plan import Candidate, Path, Plan, Segment
from multipark.scenes.model import Obstacle, Scene, Target
from multipark.sim.closed_loop import ClosedLoopDriver, DriveConfig, _choose
from tests.helpers import box, run_cli, simple_scene

GOAL_X = 12.0


def straight_scene(sid: str = "straight-000", wall: bool = True) -> Scene:
    """Start at the origin facing +x; the slot straight ahead, its rear-axle pose at (12, 0, 0); a wall beyond."""
    centre = GOAL_X + (3.76 - 0.93) / 2
    obstacles = [Obstacle("wall", box(GOAL_X + 3.76 + 1.2, 0.0, 0.3, 8.0))] if wall else []
    return Scene(id=sid, difficulty="normal", slot_type="perpendicular", start=np.array([0.0, 0.0, 0.0]),
                 target=Target(pose=np.array([GOAL_X, 0.0, 0.0]), corners=box(centre, 0.0, 4.69 + 0.6, 1.94 + 0.6)),
                 obstacles=obstacles, bounds=np.array([-10.0, -10.0, 25.0, 10.0]))


def line(start, end_x: float, gear: int = 1, step: float = 0.2) -> Segment:
    """A straight segment from ``start`` along its heading to x = ``end_x`` (heading +x)."""
    x0, y0, _ = start
    xs = np.linspace(x0, end_x, max(int(abs(end_x - x0) / step), 1) + 1)
    ys = np.linspace(y0, 0.0, len(xs))  # back onto y = 0
    return Segment(gear, np.stack([xs, ys, np.zeros_like(xs)], axis=1))


class Scripted:
    """A planner that answers plan k with ``script[k](scene)`` (the last one repeats) and counts its calls."""

    name = "scripted"

    def __init__(self, *script):
        self.script = script
        self.starts: list[np.ndarray] = []

    def plan(self, scene: Scene) -> Plan:
        k = min(len(self.starts), len(self.script) - 1)
        self.starts.append(np.asarray(scene.start, dtype=float).copy())
        path = self.script[k](scene)
        if path is None:
            return Plan(scene_id=scene.id, ok=False, error="nothing", time_ms=1.0)
        return Plan(scene_id=scene.id, ok=True, time_ms=1.0, path=path)


def to(x: float):
    return lambda s: Path([line(s.start, x)])


def test_a_stop_short_of_the_slot_is_followed_by_a_replan_from_where_the_car_stands():
    scene = straight_scene()
    planner = Scripted(to(GOAL_X - 2.5), to(GOAL_X))
    drive = ClosedLoopDriver(planner).drive(scene)
    assert drive.reason == "parked" and drive.ok
    assert [r["why"] for r in drive.replans] == ["start", "stopped_short"]
    # the second plan starts where the first left the car: about 2.5 m short, standing
    assert abs(planner.starts[1][0] - (GOAL_X - 2.5)) < 0.1
    k = int(np.argmin(np.abs(drive.trajectory[:, 0] - drive.replans[1]["t"])))
    assert abs(drive.trajectory[k, 4]) < 1e-9
    assert cover_rate(scene, drive.trajectory[-1, 1:4]) > 0.9
    # the car never went past the goal by much, and time only moves forward
    assert drive.trajectory[:, 1].max() < GOAL_X + 0.2
    assert np.all(np.diff(drive.trajectory[:, 0]) > 0)


def test_stopping_short_again_and_again_ends_after_the_allowed_attempts():
    scene = straight_scene()
    def creep(s):  # each plan 0.5 m further: never there
        return Path([line(s.start, s.start[0] + 0.5)])

    planner = Scripted(to(GOAL_X - 4.0), creep)
    drive = ClosedLoopDriver(planner, DriveConfig(stop_short_attempts=2)).drive(scene)
    assert drive.reason == "stopped_short" and not drive.ok
    assert [r["why"] for r in drive.replans] == ["start", "stopped_short", "stopped_short"]
    assert abs(drive.trajectory[-1, 1] - (GOAL_X - 3.0)) < 0.1
    # a replan that gives nothing to drive ends the drive at once (the planner would answer the same)
    drive = ClosedLoopDriver(Scripted(to(GOAL_X - 3.0), to(GOAL_X - 3.0))).drive(scene)
    assert drive.reason == "stopped_short" and len(drive.replans) == 2


def test_no_first_plan_is_no_plan_and_a_failed_replan_keeps_the_previous_plan():
    scene = straight_scene()
    drive = ClosedLoopDriver(Scripted(lambda s: None)).drive(scene)
    assert drive.reason == "no_plan" and drive.error == "nothing" and len(drive.trajectory) == 1
    # forward to 6 m, then reverse to 3 m, then forward to the goal; every replan fails: the first plan is driven
    def first(s):
        return Path([line(s.start, 6.0), line((6.0, 0.0, 0.0), 3.0, -1), line((3.0, 0.0, 0.0), GOAL_X)])

    drive = ClosedLoopDriver(Scripted(first, lambda s: None)).drive(scene)
    assert drive.reason == "parked"
    assert [r["why"] for r in drive.replans] == ["start", "gear_shift", "gear_shift"]
    assert [r["ok"] for r in drive.replans] == [True, False, False]
    assert set(drive.trajectory[:, 6]) == {1.0, -1.0}


def test_gear_shift_replans_keep_the_gear_the_previous_plan_was_about_to_drive():
    fwd = Path([Segment(1, np.array([[0.0, 0, 0], [1.0, 0, 0]]))])
    rev = Path([Segment(-1, np.array([[0.0, 0, 0], [-1.0, 0, 0]]))])
    plan = Plan(scene_id="s", ok=True, path=fwd, candidates=[Candidate(0.3, rev)])
    assert _choose(plan, -1, keep_gear=True) is rev
    assert _choose(plan, 1, keep_gear=True) is fwd
    assert _choose(plan, -1, keep_gear=False) is fwd
    assert _choose(Plan(scene_id="s", ok=True, path=fwd), -1, keep_gear=True) is fwd  # nothing keeps it: the new plan


def test_drifting_from_the_path_brakes_and_replans():
    scene = straight_scene(wall=False)

    def kinked(s):  # a path with a 1.2 m sideways jump half-way: no car follows it
        a = line(s.start, 5.0).poses
        b = a[-1] + np.array([0.2, 1.2, 0.0]) + np.linspace(0, 4, 21)[:, None] * np.array([1.0, 0.0, 0.0])
        return Path([Segment(1, np.concatenate([a, b]))])

    planner = Scripted(kinked, to(GOAL_X))
    drive = ClosedLoopDriver(planner).drive(scene)
    assert [r["why"] for r in drive.replans][:2] == ["start", "drift"]
    k = int(np.argmin(np.abs(drive.trajectory[:, 0] - drive.replans[1]["t"])))
    assert abs(drive.trajectory[k, 4]) < 1e-9  # standing when it replanned
    assert drive.reason == "parked"


def test_a_path_into_a_wall_ends_the_drive_at_the_contact():
    scene = straight_scene()
    drive = ClosedLoopDriver(Scripted(to(GOAL_X + 3.0))).drive(scene)
    assert drive.reason == "collision" and not drive.ok
    from multipark.collision.exact import ExactCollisionChecker

    hits = ExactCollisionChecker(scene).collides(drive.trajectory[:, 1:4])
    assert hits[-1] and not hits[:-1].any()


def test_the_expert_parks_in_closed_loop():
    from multipark.expert.planner import ExpertPlanner

    scene = simple_scene()
    drive = ClosedLoopDriver(ExpertPlanner()).drive(scene)
    assert drive.reason == "parked", drive.replans
    assert cover_rate(scene, drive.trajectory[-1, 1:4]) > 0.9
    assert drive.replans[0]["why"] == "start" and all(r["ok"] for r in drive.replans)
    assert len(drive.plans) == len(drive.replans)


def test_drive_verb_writes_drives_and_resumes(tmp_path, capsys):
    scenes = [simple_scene("a"), simple_scene("b")]
    write_scenes(tmp_path / "s.json", scenes)
    out = tmp_path / "d.json"
    code, stdout, _ = run_cli(capsys, "drive", str(tmp_path / "s.json"), "--out", str(out), "--expert",
                              "--no-progress")
    assert code == 0 and "parked 2/2" in stdout
    planner, drives = read_drives(out)
    assert planner == "expert" and [d.scene_id for d in drives] == ["a", "b"]
    # a killed run left its first drive in the partial file: --resume keeps it and drives the rest
    partial = tmp_path / "d.json.partial.jsonl"
    obj = json.load(open(out))
    settings = {k: v for k, v in obj.items() if k not in ("version", "planner", "drives")}
    kept = dict(obj["drives"][0], events=[{"t": 0.0, "kind": "marker"}])
    partial.write_text(json.dumps({"settings": settings}) + "\n" + json.dumps(kept) + "\n" + '{"scene_id": "b", "ok')
    code, stdout, _ = run_cli(capsys, "drive", str(tmp_path / "s.json"), "--out", str(out), "--expert",
                              "--no-progress", "--resume")
    assert code == 0
    _, again = read_drives(out)
    assert again[0].events == [{"t": 0.0, "kind": "marker"}]  # reused, not driven again
    assert again[1].reason == "parked" and not partial.exists()
    code, _, err = run_cli(capsys, "drive", str(tmp_path / "s.json"), "--out", str(out), "--expert",
                           "--checkpoint", "x.pt")
    assert code == 2 and "--expert" in err


def test_without_replanning_a_stop_short_stays_short():
    scene = straight_scene()
    drive = ClosedLoopDriver(Scripted(to(GOAL_X - 2.5), to(GOAL_X)),
                             DriveConfig(replan_at_gear_shift=False, stop_short_attempts=0)).drive(scene)
    assert drive.reason == "stopped_short" and len(drive.replans) == 1


def test_the_car_yields_to_a_pedestrian_crossing_its_path_and_still_parks():
    import shapely

    from multipark.scenes.movers import Mover

    walker = Mover(kind="pedestrian", size=np.array([0.5, 0.5]),
                   trajectory=np.array([[0.0, 6.0, -5.0, np.pi / 2], [7.0, 6.0, 5.0, np.pi / 2]]))
    scene = straight_scene()
    alone = ClosedLoopDriver(Scripted(to(GOAL_X))).drive(scene)
    scene.movers = [walker]
    planner = Scripted(to(GOAL_X))
    drive = ClosedLoopDriver(planner).drive(scene)
    assert drive.reason == "parked"
    assert [e["kind"] for e in drive.events][:2] == ["yield", "resume"]
    assert drive.trajectory[-1, 0] > alone.trajectory[-1, 0] + 0.5  # it waited
    for row in drive.trajectory:
        poly = walker.polygon_at(row[0])
        if poly is not None:
            car = shapely.Polygon(scene.vehicle.footprint(row[1:4][None])[0])
            assert not car.intersects(shapely.Polygon(poly))
