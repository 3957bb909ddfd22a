"""Integration of curvature chunks (paper Eq. 3) and a kinematic bicycle step.

A curvature chunk of a gear segment is ``{Δs, κ_1 … κ_Np}``: ``N_p`` pieces of equal arc
length ``Δs > 0`` driven in gear ``g ∈ {+1, -1}``, piece ``l`` at curvature ``κ_l``
(``dψ/ds`` with ``s`` the signed arc length, so a positive κ turns left when driving
forward). The paper names RK2 (Rößler 2009); we use the explicit midpoint rule on the
unicycle ODE ``ẋ = cos ψ, ẏ = sin ψ, ψ̇ = κ`` with signed step ``h = g·Δs``:

    ψ_m = ψ + ½ h κ,   x' = x + h cos ψ_m,   y' = y + h sin ψ_m,   ψ' = ψ + h κ

For a constant κ this lands on the exact arc's chord direction; the position error per
piece is ``h·(hκ)²/24`` (0.3 mm for h = 0.5 m, κ = 0.25 m⁻¹).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from multipark.geometry.se2 import wrap_angle

if TYPE_CHECKING:  # torch is imported where it is used, so numpy-only users do not load it
    import torch


def integrate_chunk(start, ds, kappa, gear) -> np.ndarray:
    """Integrate curvature chunks with RK2 (numpy).

    Args:
        start: ``(..., 3)`` start poses.
        ds: ``(...)`` piece length Δs > 0 [m].
        kappa: ``(..., Np)`` curvatures [1/m].
        gear: ``(...)`` +1 forward, -1 backward.

    Returns:
        ``(..., Np + 1, 3)`` poses, the first being ``start``; yaw is not wrapped, so it is
        continuous along the chunk.
    """
    start = np.asarray(start, dtype=float)
    kappa = np.asarray(kappa, dtype=float)
    h = np.asarray(gear, dtype=float) * np.asarray(ds, dtype=float)
    h = np.broadcast_to(h, kappa.shape[:-1])[..., None]
    dpsi = h * kappa  # (..., Np)
    psi0 = start[..., 2:3]
    psi = psi0 + np.concatenate([np.zeros_like(dpsi[..., :1]), np.cumsum(dpsi, axis=-1)], axis=-1)
    mid = psi[..., :-1] + 0.5 * dpsi
    dx = h * np.cos(mid)
    dy = h * np.sin(mid)
    zero = np.zeros_like(dx[..., :1])
    x = start[..., 0:1] + np.concatenate([zero, np.cumsum(dx, axis=-1)], axis=-1)
    y = start[..., 1:2] + np.concatenate([zero, np.cumsum(dy, axis=-1)], axis=-1)
    return np.stack([x, y, psi], axis=-1)


def integrate_chunk_torch(start: torch.Tensor, ds: torch.Tensor, kappa: torch.Tensor,
                          gear: torch.Tensor) -> torch.Tensor:
    """Batched, differentiable RK2 integration of curvature chunks (torch).

    Same convention and result as :func:`integrate_chunk`.

    Args:
        start: ``(..., 3)`` start poses.
        ds: ``(...)`` piece length Δs > 0.
        kappa: ``(..., Np)`` curvatures.
        gear: ``(...)`` +1 or -1 (any float tensor broadcastable to ``ds``).

    Returns:
        ``(..., Np + 1, 3)`` poses including the start.
    """
    import torch

    h = (gear * ds).expand(kappa.shape[:-1]).unsqueeze(-1)
    dpsi = h * kappa
    zero = torch.zeros_like(dpsi[..., :1])
    psi = start[..., 2:3] + torch.cat([zero, torch.cumsum(dpsi, dim=-1)], dim=-1)
    mid = psi[..., :-1] + 0.5 * dpsi
    x = start[..., 0:1] + torch.cat([zero, torch.cumsum(h * torch.cos(mid), dim=-1)], dim=-1)
    y = start[..., 1:2] + torch.cat([zero, torch.cumsum(h * torch.sin(mid), dim=-1)], dim=-1)
    return torch.stack([x, y, psi], dim=-1)


def exact_arc(start, length, kappa) -> np.ndarray:
    """Exact end pose after a signed arc ``length`` at constant curvature ``kappa``.

    Args:
        start: ``(..., 3)`` poses.
        length: ``(...)`` signed arc length (negative drives backward).
        kappa: ``(...)`` curvature.

    Returns:
        ``(..., 3)`` end poses (yaw not wrapped).
    """
    start = np.asarray(start, dtype=float)
    length = np.asarray(length, dtype=float)
    kappa = np.asarray(kappa, dtype=float)
    psi0 = start[..., 2]
    dpsi = length * kappa
    # sin(a+d)-sin(a) = 2 cos(a + d/2) sin(d/2); divide by κ stably via sinc.
    half = 0.5 * dpsi
    chord = length * np.sinc(half / np.pi)  # = 2 sin(dpsi/2)/kappa, stable at kappa=0
    x = start[..., 0] + chord * np.cos(psi0 + half)
    y = start[..., 1] + chord * np.sin(psi0 + half)
    return np.stack([x, y, psi0 + dpsi], axis=-1)


def bicycle_step(state, speed, steer, dt: float, wheelbase: float) -> np.ndarray:
    """One step of the kinematic bicycle model about the rear axle.

    Inputs are held constant over ``dt``, so the step is the exact arc of curvature
    ``tan(steer) / wheelbase`` and signed length ``speed * dt``.

    Args:
        state: ``(..., 3)`` rear-axle poses.
        speed: ``(...)`` signed speed [m/s] (negative reverses).
        steer: ``(...)`` front-wheel steering angle [rad].
        dt: time step [s].
        wheelbase: [m].

    Returns:
        ``(..., 3)`` next poses, yaw wrapped to ``[-pi, pi)``.
    """
    kappa = np.tan(np.asarray(steer, dtype=float)) / wheelbase
    end = exact_arc(state, np.asarray(speed, dtype=float) * dt, kappa)
    end[..., 2] = wrap_angle(end[..., 2])
    return end
