"""The simulated vehicle (kinematic bicycle with actuator limits, delay, noise) and the segment speed profiles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from multipark.expert.pieces import sample_pieces
from multipark.geometry import exact_arc, integrate_chunk
from multipark.sim import (
    BicycleModel,
    GearChangeError,
    SegmentReference,
    SimConfig,
    VehicleSimulator,
    VehicleState,
    VelocityConfig,
    plan_velocity,
    speed_limits,
)
from multipark.sim.velocity import s_curve_distance, s_curve_time
from multipark.vehicle import DEFAULT_VEHICLE

WB = DEFAULT_VEHICLE.wheelbase
DT = SimConfig().dt


def _run(sim: VehicleSimulator, commands) -> np.ndarray:
    """``(T + 1, 7)`` rows of the states after each ``(accel, steer)`` command, the start first."""
    rows = [sim.state.row() + [sim.state.accel]]
    for a, d in commands:
        s = sim.step(a, d)
        rows.append(s.row() + [s.accel])
    return np.asarray(rows)


# ---------------------------------------------------------------------- the model against the RK2 integration
@pytest.mark.parametrize("gear,kappa", [(1, 0.2), (-1, 0.2), (1, -0.25), (-1, -0.1), (1, 0.0)])
def test_constant_curvature_reproduces_the_rk2_chunk_integration(gear, kappa):
    start = np.array([1.0, -2.0, 0.3])
    v = gear * 1.2
    d = math.atan(WB * kappa)
    state = VehicleState(x=start[0], y=start[1], yaw=start[2], v=v, steer=d, gear=gear)
    model = BicycleModel()
    poses = [state.pose()]
    for _ in range(100):  # 5 s, 6 m
        state = model.step(state, 0.0, d)
        poses.append(state.pose())
    poses = np.asarray(poses)
    rk2 = integrate_chunk(start, abs(v) * DT, np.full(100, kappa), gear)  # one RK2 piece per step
    assert np.abs(poses - rk2).max() < 1e-3  # RK2's own error: Δs (Δs κ)² / 24 per piece, 5e-5 m here
    exact = exact_arc(start, v * DT * np.arange(101), kappa)
    assert np.abs(poses - exact).max() < 1e-9
    assert state.v == pytest.approx(v) and state.steer == pytest.approx(d)


def test_open_loop_steering_from_rest_stays_on_its_circle():
    """A fixed wheel angle from standstill, speeding up and slowing down: every pose on one circle."""
    d = 0.4
    radius = WB / math.tan(d)
    sim = VehicleSimulator(VehicleState.at_rest([0.0, 0.0, 0.0], steer=d))
    rows = _run(sim, [(1.0, d)] * 40 + [(-1.0, d)] * 60)
    centre = np.array([0.0, radius])  # left of the start for d > 0
    dist = np.hypot(rows[:, 1] - centre[0], rows[:, 2] - centre[1])
    assert np.abs(dist - radius).max() < 1e-9
    assert rows[-1, 4] == 0.0 and np.ptp(rows[:, 1]) > 1.0  # it moved, then stopped and held


# ---------------------------------------------------------------------- limits
def test_steering_angle_and_rate_limits():
    cfg = SimConfig()
    dmax = cfg.steer_limit(DEFAULT_VEHICLE)
    assert dmax == pytest.approx(math.atan(WB / DEFAULT_VEHICLE.min_turning_radius))
    sim = VehicleSimulator(VehicleState.at_rest([0.0, 0.0, 0.0]), config=SimConfig(steer_noise=0.3, seed=1))
    rows = _run(sim, [(0.5, 2.0)] * 60 + [(0.0, -2.0)] * 80)
    steer = rows[:, 5]
    assert np.abs(steer).max() <= dmax + 1e-12
    assert np.abs(np.diff(steer)).max() <= cfg.max_steer_rate * DT + 1e-12
    assert steer.max() == pytest.approx(dmax) and steer.min() == pytest.approx(-dmax)  # both locks reached


def test_acceleration_jerk_and_speed_limits():
    cfg = SimConfig(max_speed=1.5)
    sim = VehicleSimulator(VehicleState.at_rest([0.0, 0.0, 0.0]), config=cfg)
    rows = _run(sim, [(9.0, 0.0)] * 60 + [(-9.0, 0.0)] * 40)
    v, a = rows[:, 4], rows[:, 7]
    assert np.abs(a).max() <= cfg.max_accel + 1e-12
    moving = (v[1:] != 0.0) & (v[:-1] != 0.0)
    assert np.abs(np.diff(a))[moving].max() <= cfg.max_jerk * DT + 1e-9
    assert np.abs(np.diff(v)).max() <= cfg.max_accel * DT + 1e-9
    assert v.max() == pytest.approx(1.5) and v.max() <= 1.5
    assert (v >= 0.0).all() and v[-1] == 0.0  # braking stops at zero and holds: no rolling back in forward gear


def test_gear_changes_only_at_standstill():
    sim = VehicleSimulator(VehicleState.at_rest([0.0, 0.0, 0.0], gear=1))
    _run(sim, [(1.0, 0.0)] * 20)
    assert sim.state.v > 0.0
    with pytest.raises(GearChangeError):
        sim.shift(-1)
    assert sim.state.gear == 1
    rows = _run(sim, [(-2.0, 0.0)] * 40)
    assert (rows[:, 4] >= 0.0).all() and sim.state.standstill  # never below zero in forward gear
    sim.shift(-1)
    rows = _run(sim, [(-1.0, 0.0)] * 20)
    assert (rows[1:, 4] < 0.0).all() and (rows[:, 6] == -1).all()  # backing up now
    rows = _run(sim, [(1.0, 0.0)] * 40)  # "accelerate forward" in reverse gear: brakes to a stop and holds
    assert (rows[:, 4] <= 0.0).all() and sim.state.standstill


# ---------------------------------------------------------------------- delay and noise
def test_actuator_delay_shifts_the_response():
    commands = [(0.8, 0.3)] * 30 + [(-0.5, -0.2)] * 30
    plain = _run(VehicleSimulator(VehicleState.at_rest([0.0, 0.0, 0.0])), commands)
    late = _run(VehicleSimulator(VehicleState.at_rest([0.0, 0.0, 0.0]), config=SimConfig(delay_steps=3)), commands)
    assert np.all(late[:4, 1:6] == late[0, 1:6])  # nothing happens for three steps
    assert np.allclose(late[3:, 1:6], plain[:-3, 1:6], atol=1e-12)  # then the same response, three steps later


def test_noise_is_seeded_and_reproducible():
    commands = [(0.6, 0.2)] * 40
    noisy = SimConfig(steer_noise=0.02, accel_noise=0.2, seed=7)

    def drive(cfg: SimConfig) -> np.ndarray:
        return _run(VehicleSimulator(VehicleState.at_rest([0.0, 0.0, 0.0]), config=cfg), commands)

    a, b = drive(noisy), drive(noisy)
    c = drive(SimConfig(steer_noise=0.02, accel_noise=0.2, seed=8))
    clean = drive(SimConfig())
    assert np.array_equal(a, b)
    assert not np.allclose(a, c) and not np.allclose(a, clean)
    assert np.abs(a[:, 1:3] - clean[:, 1:3]).max() < 0.2  # noise, not a different manoeuvre


# ---------------------------------------------------------------------- speed profiles
def _segments(pieces, start=(0.0, 0.0, 0.0)):
    return [SegmentReference(p, g) for g, p in sample_pieces(np.asarray(start, dtype=float), pieces, 0.25)]


PROFILE_CASES = {
    "straight": [(8.0, 0.0)],
    "arc-line": [(3.0, 0.0), (4.0, 0.22), (2.0, 0.0)],
    "s-flip-reverse": [(-4.0, 0.22), (-4.0, -0.22)],
    "short": [(0.3, 0.0)],
}


@pytest.mark.parametrize("name", sorted(PROFILE_CASES))
def test_velocity_profile_stops_at_both_ends_within_its_limits(name):
    cfg = VelocityConfig()
    (ref,) = _segments(PROFILE_CASES[name])
    prof = plan_velocity(ref, WB, cfg)
    assert prof.v[0] == 0.0 and prof.v[-1] == 0.0 and prof.a[0] == 0.0 and prof.a[-1] == 0.0
    assert prof.sigma[0] == 0.0 and prof.sigma[-1] == pytest.approx(ref.length, abs=1e-9)
    assert (np.diff(prof.sigma) >= 0.0).all() and (np.diff(prof.t) > 0.0).all()  # monotone arc length
    assert np.abs(prof.a).max() <= cfg.max_accel + 1e-9
    assert np.abs(np.diff(prof.a) / np.diff(prof.t)).max() <= cfg.max_jerk * (1 + 1e-6)
    edges, lim = speed_limits(ref, WB, cfg)
    bins = np.clip(np.searchsorted(edges, prof.sigma, side="right") - 1, 0, len(lim) - 1)
    assert (prof.v <= lim[bins] + 1e-9).all()
    assert prof.v.max() <= cfg.cruise_speed(ref.gear)
    # the time to drive it: the samples' last time, the time at the end, and ∫ dσ / v along the way
    assert prof.duration == pytest.approx(prof.t[-1]) and float(prof.time_at(ref.length)) == pytest.approx(prof.duration)
    mid = np.linspace(0.0, ref.length, 2001)[1:-1]
    assert np.all(prof.speed_at(mid) > 0.0)  # it never stalls on the way
    sig, v = prof.at_time(prof.t)
    assert np.allclose(sig, prof.sigma) and np.allclose(np.trapezoid(v, prof.t), ref.length, rtol=1e-4)


def test_velocity_profile_reaches_the_gear_speeds_and_slows_for_steering():
    cfg = VelocityConfig()
    fwd = plan_velocity(_segments([(10.0, 0.0)])[0], WB, cfg)
    rev = plan_velocity(_segments([(-10.0, 0.0)])[0], WB, cfg)
    assert fwd.v.max() == pytest.approx(cfg.forward_speed) and rev.v.max() == pytest.approx(cfg.reverse_speed)
    # straight 10 m: two S-curves 0 -> 1.5 m/s and a cruise in between
    ramp = s_curve_distance(0.0, cfg.forward_speed, cfg.max_accel, cfg.max_jerk)
    t_ramp = s_curve_time(0.0, cfg.forward_speed, cfg.max_accel, cfg.max_jerk)
    assert fwd.duration == pytest.approx(2 * t_ramp + (10.0 - 2 * ramp) / cfg.forward_speed, rel=1e-9)
    flip = _segments([(4.0, 0.22), (4.0, -0.22)])[0]  # the wheels swing across 2 atan(2.8 · 0.22) rad at 4 m
    prof = plan_velocity(flip, WB, cfg)
    swing = 2 * math.atan(WB * 0.22)
    slow = cfg.steer_rate * (cfg.steer_window + cfg.bin_length) / swing
    assert float(prof.speed_at(4.0)) <= slow + 1e-9
    assert prof.v.max() > 2 * slow  # and speeds up again away from it
