"""Yielding to movers in the closed loop: a scripted crossing, a mover that never crosses, the stop point."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from multipark.plan import Path, Segment
from multipark.scenes.movers import Mover
from multipark.sim import SegmentReference, SegmentTracker, SimConfig, VehicleSimulator, VehicleState, drive_path
from multipark.sim.velocity import plan_velocity
from multipark.sim.yielding import YieldConfig, Yielder, rectangles_overlap
from multipark.vehicle import DEFAULT_VEHICLE

V = DEFAULT_VEHICLE
CROSS_X = 8.0  # the pedestrian crosses the path there [m]
WALK = 1.4  # [m/s]


def _straight(gear: int = 1, length: float = 15.0) -> Path:
    s = np.arange(0.0, length + 1e-9, 0.25)
    return Path([Segment(gear, np.stack([gear * s, 0 * s, 0 * s], axis=1))])


def _when_at(result, x: float, gear: int) -> float:
    """The time the car's leading bumper reaches ``x`` (in its direction of travel)."""
    tr = result.trajectory
    lead = tr[:, 1] + (V.wheelbase + V.front_overhang if gear > 0 else -V.rear_overhang)
    return float(tr[np.argmax(gear * lead >= gear * x), 0])


def _crossing(t_centre: float, x: float, walk: float = 6.0) -> Mover:
    """A pedestrian walking +y across y = 0 at ``x``, at the path's centre line at ``t_centre``."""
    return Mover("pedestrian", [0.5, 0.5], [[t_centre - walk / WALK, x, -walk, math.pi / 2],
                                           [t_centre + walk / WALK, x, walk, math.pi / 2]])


def _overlaps(result, mover: Mover) -> np.ndarray:
    """For every trajectory row where the mover is present: whether the footprint overlaps it (shapely)."""
    tr = result.trajectory
    poly, present = mover.polygons_at(tr[:, 0])
    feet = shapely.polygons(V.footprint(tr[present, 1:4]))
    return shapely.intersects(feet, shapely.polygons(poly[present]))


@pytest.mark.parametrize("gear", [1, -1])
def test_scripted_crossing_stop_wait_resume(gear):
    path = _straight(gear)
    base = drive_path(path)
    x = gear * CROSS_X
    t_car = _when_at(base, x, gear)
    ped = _crossing(t_car + 0.5, x)  # on the centre line just when the car would be there
    assert _overlaps(base, ped).any()  # without yielding the car would hit it
    res = drive_path(path, movers=[ped])
    tr = res.trajectory
    assert res.reason == "done" and len(res.segment_ends) == 1
    assert abs(res.final_pose[0] - gear * 15.0) < 0.05 and abs(res.final_pose[1]) < 0.01
    assert not _overlaps(res, ped).any()  # never, at any row
    kinds = [(e["kind"], e["mover"]) for e in res.events]
    assert kinds == [("yield", 0), ("resume", 0)]
    t_yield, t_resume = res.events[0]["t"], res.events[1]["t"]
    # it stood still before the crossing while the pedestrian was on the car's corridor
    on_path = np.array([p is not None and abs(p[1]) < 0.5 * V.width + 0.25 for p in map(ped.pose_at, tr[:, 0])])
    lead = tr[:, 1] + (V.wheelbase + V.front_overhang if gear > 0 else -V.rear_overhang)
    assert on_path.any() and (tr[on_path, 4] == 0.0).any()
    assert (gear * (x - lead[on_path]) > 0.25 + 0.3).all()  # short of the pedestrian's side, margin kept
    assert res.modes.get("yield", 0) > 0
    # it resumed after the pedestrian had gone, and went past the crossing only then
    assert t_resume > t_yield and t_resume >= ped.trajectory[0, 0] + (6.0 + 0.5 * V.width) / WALK
    past = gear * lead >= gear * x
    assert tr[past, 0].min() > t_resume
    assert res.duration > base.duration + 1.0  # the time lost yielding
    sim = SimConfig()
    assert np.abs(np.diff(tr[:, 4])).max() <= sim.max_accel * sim.dt + 1e-9
    assert (tr[:, 4] * tr[:, 6] >= 0.0).all()


def test_mover_that_never_crosses_changes_nothing():
    path = _straight()
    base = drive_path(path)
    aside = Mover("pedestrian", [0.5, 0.5], [[0.0, 5.0, 6.0, 0.0], [20.0, 25.0, 6.0, 0.0]])  # along, 6 m aside
    late = _crossing(60.0, CROSS_X)  # crosses long after the car has gone
    res = drive_path(path, movers=[aside, late])
    assert res.events == [] and res.reason == "done"
    assert np.array_equal(res.trajectory, base.trajectory) and np.array_equal(res.cross_track, base.cross_track)
    assert res.modes == base.modes


def test_crossing_at_a_gear_shift():
    """A pedestrian crosses where the car stops to shift gear: it waits before it, not in its way."""
    fwd = np.arange(0.0, 8.0 + 1e-9, 0.25)
    path = Path([Segment(1, np.stack([fwd, 0 * fwd, 0 * fwd], axis=1)),
                 Segment(-1, np.stack([fwd[::-1], 0 * fwd, 0 * fwd], axis=1))])
    base = drive_path(path)
    t_end = base.trajectory[base.segment_ends[0], 0]
    ped = _crossing(t_end + 1.0, 8.0 + V.wheelbase)  # across the car's nose while it shifts and turns its wheels
    assert _overlaps(base, ped).any()
    res = drive_path(path, movers=[ped])
    assert res.reason == "done" and len(res.segment_ends) == 2
    assert not _overlaps(res, ped).any()
    assert [e["kind"] for e in res.events][:2] == ["yield", "resume"]


def test_stop_point_and_surroundings():
    ref = SegmentReference(_straight().segments[0].poses, 1)
    prof = plan_velocity(ref, V.wheelbase)
    cruising = VehicleState(t=5.0, x=0.0, y=0.0, yaw=0.0, v=1.5)
    y = Yielder([], V)
    assert y.stop_point(cruising, ref, 0.0, 5.0) == (None, None)
    # standing across the path 6 m ahead of the nose from now on: stop before it
    block = Mover("car", [4.5, 1.8], [[0.0, 10.0, 0.0, math.pi / 2], [30.0, 10.0, 0.0, math.pi / 2]])
    y = Yielder([block], V)
    for profile in (None, prof):
        stop, k = y.stop_point(cruising, ref, 0.0, 5.0, profile)
        nose = stop + V.wheelbase + V.front_overhang
        edge = 10.0 - 0.9 - 0.2 - 0.3  # the grown mover's near side, less the grown nose's margin
        assert k == 0 and edge - 0.3 - 1e-9 <= nose <= edge - 0.3 + 0.25 + 1e-9
    # a mover beside the car now: stop where it is
    beside = Mover("pedestrian", [0.5, 0.5], [[4.0, 1.0, 1.5, 0.0], [6.0, 1.0, 1.5, 0.0]])
    assert Yielder([block, beside], V).stop_point(cruising, ref, 0.0, 5.0) == (0.0, 1)
    # the same mover is gone later, and one that stays far away never matters
    assert Yielder([beside], V).stop_point(cruising, ref, 0.0, 7.0) == (None, None)
    far = Mover("car", [4.5, 1.8], [[0.0, 0.0, 30.0, 0.0], [30.0, 30.0, 30.0, 0.0]])
    assert Yielder([far], V).stop_point(cruising, ref, 0.0, 5.0) == (None, None)


def test_tracker_holds_at_a_stop_point_then_resumes():
    ref = SegmentReference(_straight().segments[0].poses, 1)
    prof = plan_velocity(ref, V.wheelbase)
    car = VehicleSimulator(VehicleState.at_rest(ref.poses[0]), V)
    tracker = SegmentTracker(V)
    tracker.start(ref, prof, car.state)
    stop_at, sigmas = 6.0, []
    for _ in range(300):  # 15 s with the stop point
        cmd = tracker.control(car.state, stop_at)
        car.step(cmd.accel, cmd.steer)
        sigmas.append(tracker.errors(car.state)[0])
        curve = math.sqrt(2.0 * 2.0 * max(stop_at + 0.05 - sigmas[-1], 0.0))  # the vehicle's braking limit
        assert car.state.v <= curve + 0.05
    # stopped within end_tolerance of it (the jerk limit lags the end of the constant-deceleration curve)
    assert abs(sigmas[-1] - stop_at) <= 0.05 and max(sigmas) == sigmas[-1] and car.state.v == 0.0
    assert cmd.mode == "yield"
    for _ in range(400):
        if tracker.finished(car.state):
            break
        cmd = tracker.control(car.state)
        car.step(cmd.accel, cmd.steer)
    assert tracker.finished(car.state) and abs(car.state.x - 15.0) < 0.05


def test_rectangles_overlap_matches_shapely():
    rng = np.random.default_rng(0)
    from multipark.scenes.movers import rectangles

    a = rectangles(np.column_stack([rng.uniform(-3, 3, (400, 2)), rng.uniform(-4, 4, 400)]),
                   rng.uniform(0.3, 5, 400), rng.uniform(0.3, 2, 400))
    b = rectangles(np.column_stack([rng.uniform(-3, 3, (400, 2)), rng.uniform(-4, 4, 400)]),
                   rng.uniform(0.3, 5, 400), rng.uniform(0.3, 2, 400))
    want = shapely.intersects(shapely.polygons(a), shapely.polygons(b))
    assert 50 < want.sum() < 350
    assert (rectangles_overlap(a, b) == want).all()


def test_bad_yield_settings_refused():
    with pytest.raises(ValueError, match="decel"):
        YieldConfig(decel=0.0)
    with pytest.raises(ValueError, match="check_every"):
        YieldConfig(check_every=0)
    with pytest.raises(ValueError, match="deceleration"):
        drive_path(_straight(), movers=[_crossing(5.0, CROSS_X)], yield_config=YieldConfig(decel=3.0))
