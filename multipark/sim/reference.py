"""One gear segment of a plan as a continuous reference: arcs between its waypoints.

The segment's poses ``(N, 3)`` are joined by circular arcs: interval ``i`` starts at pose ``i``
with the curvature ``κ_i = Δψ_i / (g · l_i)`` that turns its heading into pose ``i+1``'s over the
arc length ``l_i`` (``l_i`` from the chord and the turn, ``g`` the gear; DESIGN §1: κ = dψ/ds
along the signed arc length, so the wheel angle is ``atan(L κ)`` in either gear). Where the
waypoints are not exactly on one arc, the small end mismatch is spread linearly along the
interval, so the reference is continuous and passes through every waypoint; waypoints sampled
from exact arcs are reproduced exactly.

``σ`` (m) is the distance driven along the segment, 0 at its first pose and :attr:`length` at its
last, increasing in the direction of travel whatever the gear. Before 0 and after the end the
reference continues straight along the end headings, so a vehicle slightly off either end still
has a reference.
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right

import numpy as np

from multipark.geometry.integrate import exact_arc
from multipark.geometry.se2 import wrap_angle


class SegmentReference:
    """The arcs of one gear segment.

    Args:
        poses: ``(N, 3)`` rear-axle poses in driving order, N ≥ 1 (duplicates are dropped).
        gear: +1 forward, −1 reverse.
    """

    def __init__(self, poses: np.ndarray, gear: int):
        poses = np.array(poses, dtype=float).reshape(-1, 3)
        poses[:, 2] = poses[0, 2] + np.concatenate([[0.0], np.cumsum(wrap_angle(np.diff(poses[:, 2])))])
        step = np.hypot(*np.diff(poses[:, :2], axis=0).T)
        keep = np.concatenate([[True], step > 1e-9])
        poses = poses[keep]
        self.gear = 1 if gear > 0 else -1
        self.poses = poses  # (N, 3), yaw continuous
        chord = np.hypot(*np.diff(poses[:, :2], axis=0).T)  # (N-1,)
        dpsi = np.diff(poses[:, 2])
        arc = chord / np.sinc(0.5 * dpsi / np.pi)  # chord = 2 sin(Δψ/2) / κ
        self.arc = arc  # (N-1,) interval arc lengths [m]
        self.kappa = np.where(arc > 0, dpsi / (self.gear * np.maximum(arc, 1e-12)), 0.0)  # (N-1,) [1/m]
        self.sigma = np.concatenate([[0.0], np.cumsum(arc)])  # (N,) distance at each waypoint [m]
        ends = exact_arc(poses[:-1], self.gear * arc, self.kappa) if len(arc) else np.zeros((0, 3))
        self._mismatch = poses[1:, :2] - ends[:, :2] if len(arc) else np.zeros((0, 2))  # (N-1, 2)
        self._chord = np.diff(poses[:, :2], axis=0)  # (N-1, 2) waypoint-to-waypoint vectors
        self._chord2 = np.maximum(np.einsum("ij,ij->i", self._chord, self._chord), 1e-18)
        # plain-float copies for the scalar path (a control step projects a few poses)
        self._sigma, self._arc, self._kappa = self.sigma.tolist(), arc.tolist(), self.kappa.tolist()
        self._poses, self._mismatch_list = poses.tolist(), self._mismatch.tolist()

    @property
    def length(self) -> float:
        """Arc length of the segment [m]."""
        return float(self.sigma[-1])

    @property
    def final_pose(self) -> np.ndarray:
        """The last waypoint ``(3,)``."""
        return self.poses[-1].copy()

    def _interval(self, sigma: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self.sigma, sigma, side="right") - 1, 0, max(len(self.arc) - 1, 0))

    def curvature_at(self, sigma) -> np.ndarray:
        """Curvature ``κ(σ)`` [1/m], piecewise constant per interval, 0 beyond the ends: shape of ``sigma``."""
        sigma = np.asarray(sigma, dtype=float)
        if not len(self.arc):
            return np.zeros_like(sigma)
        k = self.kappa[self._interval(sigma)]
        return np.where((sigma < 0.0) | (sigma > self.length), 0.0, k)

    def poses_at(self, sigma) -> np.ndarray:
        """Reference poses at distances ``sigma`` ``(...)``: ``(..., 3)``, yaw continuous."""
        sigma = np.asarray(sigma, dtype=float)
        flat = sigma.reshape(-1)
        out = np.empty((len(flat), 3))
        g = self.gear
        before, after = flat < 0.0, flat > self.length
        inside = ~(before | after)
        if len(self.arc) and inside.any():
            s = flat[inside]
            i = self._interval(s)
            local = s - self.sigma[i]
            frac = np.where(self.arc[i] > 0, local / np.maximum(self.arc[i], 1e-12), 0.0)
            p = exact_arc(self.poses[i], g * local, self.kappa[i])
            p[:, :2] += frac[:, None] * self._mismatch[i]
            out[inside] = p
        elif inside.any():
            out[inside] = self.poses[0]
        if before.any():
            out[before] = exact_arc(self.poses[0], g * flat[before], 0.0)
        if after.any():
            out[after] = exact_arc(self.poses[-1], g * (flat[after] - self.length), 0.0)
        return out.reshape(sigma.shape + (3,))

    def pose_at(self, sigma: float) -> tuple[float, float, float]:
        """One reference pose ``(x, y, yaw)`` at distance ``sigma`` (the scalar fast path of :meth:`poses_at`)."""
        g = self.gear
        f = mx = my = k = 0.0
        if sigma < 0.0 or not self._arc:
            x, y, psi = self._poses[0]
            h = g * min(sigma, 0.0)
        elif sigma > self._sigma[-1]:
            x, y, psi = self._poses[-1]
            h = g * (sigma - self._sigma[-1])
        else:
            i = min(bisect_right(self._sigma, sigma) - 1, len(self._arc) - 1)
            x, y, psi = self._poses[i]
            local = sigma - self._sigma[i]
            h, k = g * local, self._kappa[i]
            mx, my = self._mismatch_list[i]
            f = local / self._arc[i] if self._arc[i] > 0 else 0.0
        half = 0.5 * h * k
        chord = h * (math.sin(half) / half if abs(half) > 1e-12 else 1.0)
        return x + chord * math.cos(psi + half) + f * mx, y + chord * math.sin(psi + half) + f * my, psi + 2.0 * half

    def project(self, x: float, y: float, yaw: float, hint: float, back: float = 1.0,
                ahead: float = 3.0) -> tuple[float, float, float]:
        """Where a rear-axle pose stands relative to the segment.

        The nearest point of the waypoint polyline within ``[hint − back, hint + ahead]`` (a
        local search, so a path that comes back near itself is not confused), refined twice along
        the reference heading (Newton steps on the longitudinal offset).

        Args:
            x, y, yaw: the pose [m, m, rad].
            hint: the previous distance along the segment [m].
            back, ahead: the search window around ``hint`` [m].

        Returns:
            ``(σ, e_y, e_ψ)``: distance along the segment [m] (may lie outside ``[0, length]``),
            signed lateral offset [m] (positive left of the reference heading) and heading error
            ``wrap(yaw − ψ_ref)`` [rad].
        """
        sig = self.sigma
        if len(self.arc):
            lo = max(bisect_right(self._sigma, hint - back) - 1, 0)
            hi = min(bisect_left(self._sigma, hint + ahead) + 1, len(self._arc))
            p0, d = self.poses[lo:hi, :2], self._chord[lo:hi]
            rel = np.array([x, y]) - p0
            t = np.clip(np.einsum("ij,ij->i", rel, d) / self._chord2[lo:hi], 0.0, 1.0)
            dist = np.hypot(*(rel - t[:, None] * d).T)
            j = int(np.argmin(dist))
            s = float(sig[lo + j] + t[j] * self.arc[lo + j])  # off an end, the Newton steps reach the continuation
        else:
            s = 0.0
        for _ in range(2):
            rx, ry, rpsi = self.pose_at(s)
            c, sn = math.cos(rpsi), math.sin(rpsi)
            s += self.gear * (c * (x - rx) + sn * (y - ry))
        rx, ry, rpsi = self.pose_at(s)
        c, sn = math.cos(rpsi), math.sin(rpsi)
        e_y = -sn * (x - rx) + c * (y - ry)
        e_psi = float((yaw - rpsi + math.pi) % (2.0 * math.pi) - math.pi)
        return s, float(e_y), e_psi
