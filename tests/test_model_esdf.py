"""EC-ESDF of the footprint and the collision / endpoint losses."""

from __future__ import annotations

import math

import numpy as np
import torch

from multipark.model.ec_esdf import EgoESDF
from multipark.model.outcome import collision_loss, endpoint_loss
from multipark.vehicle import DEFAULT_VEHICLE

OUTLINE = DEFAULT_VEHICLE.body_outline()


def test_grid_matches_the_analytic_rectangle():
    grid, exact = EgoESDF(OUTLINE, "grid", 0.05), EgoESDF(OUTLINE, "analytic")
    pts = torch.rand(4000, 2) * torch.tensor([7.0, 4.0]) - torch.tensor([2.0, 2.0])
    dg, de = grid(pts), exact(pts)
    assert (de <= 0).all() and (dg <= 1e-6).all()
    assert (dg - de).abs().max() < 0.05  # bilinear interpolation of a 5 cm grid
    # deepest point: the footprint centre, half the width in
    c = torch.tensor([[DEFAULT_VEHICLE.center_offset, 0.0]])
    assert math.isclose(float(exact(c)), -DEFAULT_VEHICLE.width / 2, abs_tol=1e-6)
    assert abs(float(grid(c)) + DEFAULT_VEHICLE.width / 2) < 0.03
    far = torch.tensor([[10.0, 0.0], [0.0, 5.0], [-3.0, -3.0]])
    assert torch.equal(grid(far), torch.zeros(3)) and torch.equal(exact(far), torch.zeros(3))


def _straight_path(y: float, requires_grad: bool = False) -> torch.Tensor:
    x = torch.linspace(0.0, 4.0, 9)
    wp = torch.stack([x, torch.full_like(x, y), torch.zeros_like(x)], dim=-1).view(1, 1, 1, 9, 3).clone()
    return wp.requires_grad_(requires_grad)


def test_collision_loss_zero_far_positive_through_and_gradient_pushes_away():
    for mode in ("grid", "analytic"):
        esdf = EgoESDF(OUTLINE, mode)
        points = torch.tensor([[[3.0, 0.3]]])  # one obstacle point
        pmask = torch.ones(1, 1, dtype=torch.bool)
        seg = torch.ones(1, 1, 1, dtype=torch.bool)
        far = collision_loss(esdf, _straight_path(5.0), seg, points, pmask)
        assert float(far) == 0.0
        wp = _straight_path(0.0, requires_grad=True)
        hit = collision_loss(esdf, wp, seg, points, pmask)
        assert float(hit.detach()) > 0.1
        hit.sum().backward()
        # the point is at +y: the loss falls when the waypoints move to -y (away from it)
        assert wp.grad[..., 1].sum() > 0
        moved = collision_loss(esdf, _straight_path(-0.2), seg, points, pmask)
        assert float(moved) < float(hit.detach())
        # masked points and masked segments do not count
        assert float(collision_loss(esdf, _straight_path(0.0), seg, points, ~pmask)) == 0.0
        assert float(collision_loss(esdf, _straight_path(0.0), ~seg, points, pmask)) == 0.0


def test_collision_loss_sees_rotated_poses():
    esdf = EgoESDF(OUTLINE, "analytic")
    pose = torch.tensor([0.0, 0.0, math.pi / 2]).view(1, 1, 1, 1, 3)
    seg = torch.ones(1, 1, 1, dtype=torch.bool)
    pmask = torch.ones(1, 1, dtype=torch.bool)
    ahead = torch.tensor([[[0.0, 2.0]]])  # 2 m ahead of a car facing +y
    side = torch.tensor([[[2.0, 0.0]]])
    assert float(collision_loss(esdf, pose, seg, ahead, pmask)) > 0.5
    assert float(collision_loss(esdf, pose, seg, side, pmask)) == 0.0


def test_endpoint_loss_is_target_centric():
    target = torch.tensor([[5.0, -3.0, math.pi / 2]])
    at = target.view(1, 1, 3)
    assert float(endpoint_loss(at, target, 4.0)) < 1e-10
    # 1 m along the target's own x axis (world +y here) and 0 heading error
    off = torch.tensor([[[5.0, -2.0, math.pi / 2]]])
    assert abs(float(endpoint_loss(off, target, 4.0)) - 1.0) < 1e-6
    turned = torch.tensor([[[5.0, -3.0, math.pi / 2 + 2 * math.pi]]])  # same heading, unwrapped
    assert float(endpoint_loss(turned, target, 4.0)) < 1e-9
    flipped = torch.tensor([[[5.0, -3.0, -math.pi / 2]]])
    assert abs(float(endpoint_loss(flipped, target, 4.0)) - 16.0) < 1e-5


def test_esdf_grid_of_a_non_convex_outline():
    """The grid mode handles any outline: an L-shaped body."""
    ell = np.array([[0, 0], [3, 0], [3, 1], [1, 1], [1, 2], [0, 2]], dtype=float)
    esdf = EgoESDF(ell, "grid", 0.02)
    inside = torch.tensor([[0.5, 1.5], [2.5, 0.5]])
    notch = torch.tensor([[2.0, 1.6]])
    assert (esdf(inside) < -0.3).all()
    assert float(esdf(notch)) == 0.0


def test_endpoint_huber_is_half_square_near_and_linear_far():
    target = torch.zeros(1, 3)
    near = torch.tensor([[[0.6, 0.0, 0.0]]])
    far = torch.tensor([[[3.0, 4.0, 0.0]], [[6.0, 8.0, 0.0]]]).view(1, 2, 3)
    assert abs(float(endpoint_loss(near, target, 4.0, delta=1.0)) - 0.18) < 1e-6
    lf = endpoint_loss(far, target, 4.0, delta=1.0)[0]
    assert torch.allclose(lf, torch.tensor([4.5, 9.5]))  # delta * (e - delta / 2)
    p = far.clone().requires_grad_(True)
    endpoint_loss(p, target, 4.0, delta=1.0).sum().backward()
    assert float(p.grad[..., :2].norm(dim=-1).max()) <= 1.0 + 1e-6  # bounded gradient far away


def test_collision_loss_per_pose_is_the_mean_over_driven_waypoints():
    esdf = EgoESDF(OUTLINE, "analytic")
    points = torch.tensor([[[3.0, 0.3]]])
    pmask = torch.ones(1, 1, dtype=torch.bool)
    wp = _straight_path(0.0)
    seg = torch.ones(1, 1, 1, dtype=torch.bool)
    total = collision_loss(esdf, wp, seg, points, pmask)
    mean = collision_loss(esdf, wp, seg, points, pmask, per_pose=True)
    assert float(total) > 0.0 and torch.allclose(mean, total / wp.shape[-2])


def test_pair_sum_sq_equals_the_dense_sum_and_its_gradient():
    """The pruned evaluation (pairs inside the support box only) is the dense one, value and gradient."""
    gen = torch.Generator().manual_seed(0)
    for mode in ("grid", "analytic"):
        esdf = EgoESDF(OUTLINE, mode)
        poses = (torch.randn(3, 4, 40, 3, generator=gen) * torch.tensor([3.0, 3.0, 1.5])).requires_grad_()
        points = torch.randn(3, 70, 2, generator=gen) * 3.0
        pmask = torch.rand(3, 70, generator=gen) > 0.2
        weight = torch.rand(3, 4, 40, generator=gen) * (torch.rand(3, 4, 40, generator=gen) > 0.3)
        dense = ((esdf.at_poses(poses, points, pmask) ** 2).sum(-1) * weight).sum(-1)
        (g_dense,) = torch.autograd.grad(dense.sum(), poses)
        pruned = esdf.pair_sum_sq(poses, points, pmask, weight)
        (g_pruned,) = torch.autograd.grad(pruned.sum(), poses)
        assert float(dense.detach().max()) > 1.0  # the test has collisions to find
        assert torch.allclose(pruned, dense, rtol=1e-5, atol=1e-4)
        assert torch.allclose(g_pruned, g_dense, rtol=1e-5, atol=1e-5)
        # nothing near: zeros that are still part of the graph
        empty = esdf.pair_sum_sq(poses, points + 100.0, pmask, weight)
        assert torch.equal(empty.detach(), torch.zeros(3, 4)) and empty.requires_grad
