"""SE(2) algebra, footprint and curvature-chunk integration (numpy vs torch vs exact arcs)."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from multipark.geometry import (
    bicycle_step,
    compose,
    exact_arc,
    integrate_chunk,
    integrate_chunk_torch,
    inverse,
    relative,
    transform_points,
    wrap_angle,
)
from multipark.geometry.se2 import to_frame
from multipark.vehicle import DEFAULT_VEHICLE, Vehicle

coord = st.floats(-100, 100, allow_nan=False)
angle = st.floats(-10, 10, allow_nan=False)
pose = st.tuples(coord, coord, angle).map(np.array)


def _close_pose(a, b, tol=1e-7):
    assert np.allclose(a[..., :2], b[..., :2], atol=tol)
    assert np.allclose(wrap_angle(a[..., 2] - b[..., 2]), 0.0, atol=tol)


@given(pose, pose)
def test_compose_inverse_roundtrip(a, b):
    _close_pose(compose(inverse(a), compose(a, b)), b, 1e-6)
    _close_pose(compose(a, inverse(a)), np.zeros(3), 1e-6)
    _close_pose(relative(a, compose(a, b)), b, 1e-6)


@given(pose, st.lists(st.tuples(coord, coord), min_size=1, max_size=5))
def test_points_roundtrip(frame, pts):
    pts = np.array(pts)
    assert np.allclose(to_frame(frame, transform_points(frame, pts)), pts, atol=1e-6)


def test_wrap_angle_range():
    a = np.linspace(-20, 20, 1001)
    w = wrap_angle(a)
    assert np.all(w >= -np.pi) and np.all(w < np.pi)
    assert np.allclose(np.sin(w), np.sin(a)) and np.allclose(np.cos(w), np.cos(a))


@given(pose)
def test_footprint_area_and_shape(p):
    v = DEFAULT_VEHICLE
    fp = v.footprint(p)
    x, y = fp[:, 0], fp[:, 1]
    area = 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))  # CCW → positive
    assert area == pytest.approx(v.length * v.width, rel=1e-9)
    # the rear axle lies inside, rear_overhang from the rear edge
    local = to_frame(p, fp)
    assert local[:, 0].min() == pytest.approx(-v.rear_overhang, abs=1e-6)
    assert local[:, 0].max() == pytest.approx(v.wheelbase + v.front_overhang, abs=1e-6)


def test_vehicle_defaults():
    v = Vehicle()
    assert v.length == pytest.approx(4.69)
    assert v.max_curvature == pytest.approx(0.25)
    assert Vehicle.from_dict(v.to_dict()) == v


@settings(max_examples=60)
@given(pose, st.floats(0.05, 0.6), st.floats(-0.3, 0.3), st.sampled_from([1, -1]), st.integers(1, 30))
def test_rk2_matches_exact_arc_for_constant_curvature(start, ds, kappa, gear, n):
    poses = integrate_chunk(start, ds, np.full(n, kappa), gear)
    end = exact_arc(start, gear * ds * n, kappa)
    # midpoint rule: per-piece error ≤ h (hκ)² / 24, accumulating along the chunk
    bound = n * ds * (ds * abs(kappa)) ** 2 / 24 * 1.01 + 1e-9
    assert np.linalg.norm(poses[-1, :2] - end[:2]) <= bound * n + 1e-9
    assert poses[-1, 2] == pytest.approx(end[2], abs=1e-9)
    assert np.allclose(poses[0], start)
    steps = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
    assert np.allclose(steps, ds, rtol=1e-12)


@settings(max_examples=40)
@given(pose, st.floats(0.05, 0.6), st.lists(st.floats(-0.3, 0.3), min_size=1, max_size=20),
       st.sampled_from([1, -1]))
def test_rk2_numpy_and_torch_agree(start, ds, kappas, gear):
    k = np.array(kappas)
    a = integrate_chunk(start, ds, k, gear)
    b = integrate_chunk_torch(torch.tensor(start, dtype=torch.float64), torch.tensor(ds, dtype=torch.float64),
                              torch.tensor(k), torch.tensor(float(gear), dtype=torch.float64)).numpy()
    assert np.allclose(a, b, atol=1e-9)


def test_rk2_torch_batched_and_differentiable():
    B, Np = 5, 10
    start = torch.zeros(B, 3, dtype=torch.float64)
    ds = torch.full((B,), 0.4, dtype=torch.float64, requires_grad=True)
    kappa = torch.zeros(B, Np, dtype=torch.float64, requires_grad=True)
    gear = torch.tensor([1.0, -1.0, 1.0, -1.0, 1.0], dtype=torch.float64)
    poses = integrate_chunk_torch(start, ds, kappa, gear)
    assert poses.shape == (B, Np + 1, 3)
    assert torch.allclose(poses[:, -1, 0], gear * 4.0)
    # more left curvature moves the end point to +y when driving forward and backward alike
    poses[:, -1, 1].sum().backward()
    assert torch.all(kappa.grad[gear > 0] > 0) and torch.all(kappa.grad[gear < 0] > 0)
    assert torch.allclose(ds.grad, torch.zeros_like(ds.grad))  # straight: y does not depend on length
    ok = torch.autograd.gradcheck(
        lambda d, k: integrate_chunk_torch(start[:1], d, k, gear[:1]),
        (torch.tensor([0.3], dtype=torch.float64, requires_grad=True),
         torch.rand(1, 4, dtype=torch.float64, requires_grad=True) * 0.2))
    assert ok


def test_exact_arc_quarter_circle():
    end = exact_arc([0, 0, 0], np.pi / 2 * 4.0, 0.25)
    assert np.allclose(end, [4.0, 4.0, np.pi / 2])
    back = exact_arc([0, 0, 0], -np.pi / 2 * 4.0, 0.25)  # reversing, steering left
    assert np.allclose(back, [-4.0, 4.0, -np.pi / 2])


def test_bicycle_step_turns_on_steering_radius():
    v = DEFAULT_VEHICLE
    state = np.zeros(3)
    n, speed = 600, 2.0
    dt = np.pi * 4.0 / speed / n  # n steps drive half a circle of radius 4 m
    for _ in range(n):
        state = bicycle_step(state, speed, v.max_steer, dt, v.wheelbase)
    assert np.allclose(state[:2], [0.0, 8.0], atol=1e-6)
    assert abs(wrap_angle(state[2] - np.pi)) < 1e-6
