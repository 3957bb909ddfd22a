"""MPC path tracking in the simulator: lines, circles, hand-built multi-segment paths and expert paths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from multipark.expert import ExpertPlanner
from multipark.expert.pieces import sample_pieces
from multipark.expert.reeds_shepp import rs_path
from multipark.geometry.se2 import wrap_angle
from multipark.plan import Path, Segment
from multipark.sim import (
    MPCConfig,
    SegmentReference,
    SegmentTracker,
    SimConfig,
    VehicleSimulator,
    VehicleState,
    drive_path,
    plan_velocity,
)
from multipark.vehicle import DEFAULT_VEHICLE

KAPPA = 1.0 / (1.1 * DEFAULT_VEHICLE.min_turning_radius)  # the expert plans at 1.1 R_min: headroom to correct


def _pieces(pieces, start=(0.0, 0.0, 0.0)) -> Path:
    return Path([Segment(g, p) for g, p in sample_pieces(np.asarray(start, dtype=float), pieces, 0.25)])


def _rs(start, goal) -> Path:
    segs = rs_path(np.asarray(start, dtype=float), np.asarray(goal, dtype=float), 1.0 / KAPPA, 0.25)
    return Path([Segment(g, p) for g, p in segs])


def _check_drive(path: Path, result, p95: float = 0.10, pos: float = 0.10, yaw_deg: float = 2.0) -> None:
    """Finished, tracked within ``p95`` (m), ended within ``pos`` (m) and ``yaw_deg`` of the path's end, rows well-formed."""
    assert result.reason == "done"
    assert np.percentile(np.abs(result.cross_track), 95) <= p95
    end, final = path.final_pose(), result.final_pose
    assert math.hypot(*(final[:2] - end[:2])) <= pos
    assert abs(math.degrees(wrap_angle(final[2] - end[2]))) <= yaw_deg
    tr = result.trajectory
    assert tr.shape[1] == 7 and len(result.cross_track) == len(tr)
    assert np.allclose(np.diff(tr[:, 0]), SimConfig().dt)
    assert np.allclose(tr[0, 1:4], path.segments[0].poses[0]) and tr[0, 4] == 0.0
    assert (tr[:, 4] * tr[:, 6] >= 0.0).all()  # the speed always along the gear
    shifts = np.flatnonzero(np.diff(tr[:, 6]) != 0)
    assert len(shifts) == len(path.segments) - 1 and (tr[shifts, 4] == 0.0).all()  # shifts at standstill
    assert len(result.segment_ends) == len(path.segments)
    sim = SimConfig()
    dmax = sim.steer_limit(DEFAULT_VEHICLE)
    assert np.abs(tr[:, 5]).max() <= dmax + 1e-12
    assert np.abs(np.diff(tr[:, 5])).max() <= sim.max_steer_rate * sim.dt + 1e-12
    assert np.abs(np.diff(tr[:, 4])).max() <= sim.max_accel * sim.dt + 1e-9


@pytest.mark.parametrize("gear", [1, -1])
def test_straight_line(gear):
    path = _pieces([(gear * 8.0, 0.0)])
    res = drive_path(path)
    _check_drive(path, res, p95=1e-6, pos=0.03, yaw_deg=0.01)
    assert res.modes.get("fallback", 0) == 0
    assert np.abs(res.trajectory[:, 4]).max() == pytest.approx(1.5 if gear > 0 else 1.0, abs=0.05)


@pytest.mark.parametrize("gear", [1, -1])
def test_circle(gear):
    path = _pieces([(gear * 1.5 * math.pi / KAPPA, KAPPA)])  # three quarters of a circle
    res = drive_path(path)
    _check_drive(path, res, p95=0.01, pos=0.03, yaw_deg=0.5)
    centre = np.array([0.0, 1.0 / KAPPA])
    radius = np.hypot(*(res.trajectory[:, 1:3] - centre).T)
    assert np.abs(radius - 1.0 / KAPPA).max() < 0.01


HAND_BUILT = {
    "arc-line-arc": lambda: _pieces([(3.0, 0.0), (4.0, KAPPA), (-2.0, 0.0), (-3.0, -KAPPA), (2.5, 0.15)]),
    "s-flip": lambda: _pieces([(4.0, KAPPA), (4.0, -KAPPA)]),
    "rs-reverse-in": lambda: _rs([0.0, 0.0, 0.0], [6.0, -4.0, math.pi / 2]),
    "rs-turnaround": lambda: _rs([0.0, 0.0, 0.0], [-3.0, 3.0, math.pi]),
}


@pytest.mark.parametrize("name", sorted(HAND_BUILT))
def test_multi_segment_hand_built_paths(name):
    path = HAND_BUILT[name]()
    res = drive_path(path)
    _check_drive(path, res)
    assert res.modes.get("fallback", 0) == 0
    assert max(res.overshoots) < 0.05


@pytest.fixture(scope="module")
def expert_paths():
    from multipark.scenes import generator as gen

    planner = ExpertPlanner(time_limit=5.0)
    out = {}
    for difficulty, slot_type in (("normal", "parallel"), ("complex", "perpendicular"), ("normal", "angled")):
        scene = gen.generate_scenes(difficulty, slot_type, 1, 11)[0]
        plan = planner.plan(scene)
        assert plan.ok, (scene.id, plan.error)
        out[scene.id] = plan.path
    return out


def test_expert_paths_of_generated_scenes(expert_paths):
    assert sum(len(p.segments) for p in expert_paths.values()) >= 6  # multi-segment
    pooled = []
    for path in expert_paths.values():
        res = drive_path(path)
        _check_drive(path, res)
        pooled.append(np.abs(res.cross_track))
    assert np.percentile(np.concatenate(pooled), 95) <= 0.10


def test_delay_is_compensated_and_noise_is_reproducible():
    path = HAND_BUILT["arc-line-arc"]()
    clean = drive_path(path)
    late = drive_path(path, sim=SimConfig(delay_steps=3))
    _check_drive(path, late)
    assert np.percentile(np.abs(late.cross_track), 95) <= np.percentile(np.abs(clean.cross_track), 95) + 0.01
    noisy = SimConfig(delay_steps=2, steer_noise=0.005, accel_noise=0.05, seed=5)
    a, b = drive_path(path, sim=noisy), drive_path(path, sim=noisy)
    _check_drive(path, a)
    assert np.array_equal(a.trajectory, b.trajectory)
    other = drive_path(path, sim=SimConfig(delay_steps=2, steer_noise=0.005, accel_noise=0.05, seed=6))
    assert not np.array_equal(a.trajectory, other.trajectory)


def test_segment_tracker_reports_the_end():
    (seg,) = _pieces([(5.0, 0.1)]).segments
    ref = SegmentReference(seg.poses, seg.gear)
    prof = plan_velocity(ref, DEFAULT_VEHICLE.wheelbase)
    car = VehicleSimulator(VehicleState.at_rest(seg.poses[0], gear=1))
    tracker = SegmentTracker()
    tracker.start(ref, prof, car.state)
    assert not tracker.finished(car.state)
    modes = []
    for _ in range(400):
        if tracker.finished(car.state):
            break
        cmd = tracker.control(car.state)
        modes.append(cmd.mode)
        car.step(cmd.accel, cmd.steer)
    assert tracker.finished(car.state) and car.state.standstill
    assert math.hypot(car.state.x - seg.poses[-1, 0], car.state.y - seg.poses[-1, 1]) <= MPCConfig().end_tolerance
    assert modes[0] == "align" and "track" in modes and modes[-1] == "stop"
    assert car.state.t == pytest.approx(prof.duration, abs=2.0)


def test_timeout():
    path = _pieces([(8.0, 0.0)])
    res = drive_path(path, time_limit=2.0)
    assert res.reason == "timeout" and res.duration == pytest.approx(2.0, abs=0.051)
    assert res.segment_ends == []
