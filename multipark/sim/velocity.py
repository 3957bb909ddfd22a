"""The speed profile of one gear segment: jerk-limited, to parking speeds, stopping at its end.

A segment is driven from standstill to standstill (a gear shift or the goal at each end). Its
speed limit ``u(σ)`` along the distance ``σ`` driven is the least of

- the gear's parking speed (``forward_speed`` / ``reverse_speed``);
- the steering-rate limit: over any window of ``steer_window`` metres the wheel angle
  ``δ = atan(L κ)`` of the path changes by ``Δδ``; driving the window must take at least
  ``Δδ / steer_rate``, so ``u ≤ steer_rate · window / Δδ``. Curvature steps (a Reeds–Shepp
  word's arc-to-line joints, a learned path's chunk pieces) are driven slowly enough for the
  wheels to follow; ``steer_rate`` is a share of the actuator's rate, the rest is the
  tracker's for corrections;
- the lateral acceleration limit ``u ≤ sqrt(max_lateral_accel / |κ|)``;

floored at ``min_speed`` (so the car never stalls on the path) and rounded down to
``speed_quantum`` on bins of ``bin_length``. Runs of bins with one limit are *zones*.

Within the limit the profile is a chain of S-curves: each speed change starts and ends at zero
acceleration, with ``|jerk| ≤ max_jerk`` and ``|a| ≤ max_accel``, so it takes
``T = |Δv| / A + A / J`` (or ``2 sqrt(|Δv| / J)`` when ``A`` is not reached) over the distance
``(v₁ + v₂) / 2 · T``. Zone boundaries are crossed at zero acceleration at speeds no higher than
either zone's limit, chosen by a backward and a forward pass (each pair of neighbouring boundary
speeds must be joinable by one S-curve within the zone between them); within each zone the
profile rises to the highest cruise speed that still fits, cruises and falls to the next
boundary speed. Speed changes never cross a boundary, so the speed never exceeds the limit of
the zone it is in, the profile starts and ends at rest, and its distance is exactly the
segment's length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from multipark.sim.reference import SegmentReference


@dataclass(frozen=True)
class VelocityConfig:
    """Speeds and comfort limits of the segment speed profiles."""

    forward_speed: float = 1.5  # cruise speed in forward gear [m/s] (5.4 km/h)
    reverse_speed: float = 1.0  # cruise speed in reverse [m/s] (3.6 km/h)
    max_accel: float = 0.8  # |a| of the profile [m/s²] (the vehicle allows 2.0: headroom for the tracker)
    max_jerk: float = 1.5  # |jerk| of the profile [m/s³] (the vehicle allows 4.0)
    max_lateral_accel: float = 1.0  # [m/s²]
    steer_rate: float = 0.3  # wheel-angle rate the profile plans with [rad/s]: 60 % of the actuator's 0.5
    steer_window: float = 1.0  # window over which the wheel-angle change is measured [m]
    min_speed: float = 0.2  # floor of the speed limit on curvy stretches [m/s]
    bin_length: float = 0.1  # resolution of the speed limit along the segment [m]
    speed_quantum: float = 0.05  # limits are rounded down to multiples of this [m/s] (fewer zones)
    sample_dt: float = 0.01  # time step of the profile's stored samples [s]

    def cruise_speed(self, gear: int) -> float:
        """The gear's parking speed [m/s]."""
        return self.forward_speed if gear > 0 else self.reverse_speed


def s_curve_time(v1: float, v2: float, accel: float, jerk: float) -> float:
    """Duration [s] of the jerk-limited speed change ``v1 → v2`` with zero acceleration at both ends."""
    dv = abs(v2 - v1)
    if dv >= accel * accel / jerk:
        return dv / accel + accel / jerk
    return 2.0 * math.sqrt(dv / jerk)


def s_curve_distance(v1: float, v2: float, accel: float, jerk: float) -> float:
    """Distance [m] driven during :func:`s_curve_time`: the mean of the end speeds times the duration."""
    return 0.5 * (v1 + v2) * s_curve_time(v1, v2, accel, jerk)


def _s_curve_phases(v1: float, v2: float, accel: float, jerk: float) -> list[tuple[float, float]]:
    """``[(duration, jerk), ...]`` of the S-curve ``v1 → v2``."""
    dv = v2 - v1
    if dv == 0.0:
        return []
    sgn = 1.0 if dv > 0 else -1.0
    if abs(dv) >= accel * accel / jerk:
        ramp = accel / jerk
        return [(ramp, sgn * jerk), (max(abs(dv) / accel - ramp, 0.0), 0.0), (ramp, -sgn * jerk)]
    ramp = math.sqrt(abs(dv) / jerk)
    return [(ramp, sgn * jerk), (ramp, -sgn * jerk)]


def _highest(lo: float, hi: float, fits) -> float:
    """The largest ``w`` in ``[lo, hi]`` with ``fits(w)`` (monotone; ``fits(lo)`` assumed), by bisection."""
    if fits(hi):
        return hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if fits(mid):
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12:
            break
    return lo


def _cruise_speed(v_in: float, v_out: float, length: float, cap: float, accel: float, jerk: float) -> float:
    """The highest speed ≤ ``cap`` reachable from ``v_in`` that still falls to ``v_out`` within ``length``."""
    return _highest(max(v_in, v_out), cap, lambda x: s_curve_distance(v_in, x, accel, jerk)
                    + s_curve_distance(x, v_out, accel, jerk) <= length)


def speed_limits(reference: SegmentReference, wheelbase: float, config: VelocityConfig | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The speed limit of a segment on bins along it.

    Args:
        reference: the segment.
        wheelbase: [m], for the wheel angle of the path's curvature.
        config: speeds and limits.

    Returns:
        ``(edges, limits)``: ``(B + 1,)`` bin edges from 0 to the length [m] and ``(B,)`` limits [m/s].
    """
    c = config or VelocityConfig()
    length = reference.length
    nb = max(int(math.ceil(length / c.bin_length - 1e-9)), 1)
    edges = np.linspace(0.0, length, nb + 1)
    cap = c.cruise_speed(reference.gear)
    if length <= 0.0:
        return edges, np.full(nb, cap)
    per_bin = 4
    fine = (edges[:-1, None] + (np.arange(per_bin) + 0.5)[None, :] / per_bin * np.diff(edges)[:, None]).reshape(-1)
    step = length / (nb * per_bin)
    pad = int(math.ceil(0.5 * c.steer_window / step))
    kappa = reference.curvature_at(fine)
    delta = np.pad(np.arctan(wheelbase * kappa), pad, mode="edge")  # the car steers at standstill before the start
    win = sliding_window_view(delta, per_bin + 2 * pad)[::per_bin]  # (B, samples of bin ± window/2)
    change = np.ptp(win, axis=1)
    span = (per_bin + 2 * pad) * step
    steer_lim = np.where(change > 1e-9, c.steer_rate * span / np.maximum(change, 1e-9), np.inf)
    k_bin = np.abs(kappa).reshape(nb, per_bin).max(axis=1)
    lat_lim = np.where(k_bin > 1e-9, np.sqrt(c.max_lateral_accel / np.maximum(k_bin, 1e-9)), np.inf)
    lim = np.minimum(np.minimum(steer_lim, lat_lim), cap)
    lim = np.floor(lim / c.speed_quantum + 1e-9) * c.speed_quantum
    lim = np.minimum(np.maximum(lim, min(c.min_speed, cap)), cap)
    return edges, lim


class VelocityProfile:
    """A rest-to-rest speed profile over a segment of length ``length`` (S-curves through zones).

    Stored as samples every ``sample_dt`` (and at every phase end) of time ``t``, distance
    ``sigma``, speed ``v`` (unsigned, m/s) and acceleration ``a``; between samples the values
    are interpolated linearly, which for ``sample_dt = 0.01`` s and the default limits is within
    0.01 mm and 0.02 mm/s of the exact piecewise-cubic profile (h² |a| / 8 and h² |jerk| / 8).

    Args:
        edges: ``(Z + 1,)`` zone boundaries from 0 to the length [m].
        limits: ``(Z,)`` speed limit of each zone [m/s], > 0.
        accel, jerk: the profile's limits [m/s², m/s³].
        sample_dt: sample spacing [s].
    """

    def __init__(self, edges: np.ndarray, limits: np.ndarray, accel: float, jerk: float, sample_dt: float = 0.01):
        edges = np.asarray(edges, dtype=float)
        limits = np.asarray(limits, dtype=float)
        keep = np.concatenate([[True], limits[1:] != limits[:-1]])  # merge runs of one limit into zones
        starts = np.flatnonzero(keep)
        lengths = np.diff(np.append(edges[starts], edges[-1]))
        u = limits[starts]
        self.length = float(edges[-1] - edges[0])
        self.zone_edges = np.append(edges[starts], edges[-1])  # (Z + 1,)
        self.zone_limits = u  # (Z,)
        z = len(u)
        w = np.zeros(z + 1)  # speed at each zone boundary, zero acceleration there
        w[1:-1] = np.minimum(u[:-1], u[1:])

        def reach(v: float, dist: float, cap: float) -> float:
            return _highest(v, cap, lambda x: s_curve_distance(v, x, accel, jerk) <= dist)

        for j in range(z - 1, -1, -1):  # backward: slow down in time for the next boundary
            if w[j] > w[j + 1]:
                w[j] = reach(w[j + 1], lengths[j], w[j])
        for j in range(z):  # forward: speed up no faster than the limits allow
            if w[j + 1] > w[j]:
                w[j + 1] = reach(w[j], lengths[j], w[j + 1])
        self.boundary_speeds = w
        phases: list[tuple[float, float]] = []
        marks: list[tuple[int, float]] = []  # (phase index after which v is exact, that speed)
        for j in range(z):
            a, b, d = w[j], w[j + 1], lengths[j]
            top = _cruise_speed(a, b, d, u[j], accel, jerk)
            phases += _s_curve_phases(a, top, accel, jerk)
            marks.append((len(phases), top))
            rest = d - s_curve_distance(a, top, accel, jerk) - s_curve_distance(top, b, accel, jerk)
            if rest > 0.0 and top > 0.0:
                phases.append((rest / top, 0.0))
            phases += _s_curve_phases(top, b, accel, jerk)
            marks.append((len(phases), b))
        self._sample(phases, dict(marks), sample_dt)

    def _sample(self, phases: list[tuple[float, float]], exact_v: dict[int, float], sample_dt: float) -> None:
        n = len(phases)
        t0, s0, v0, a0 = np.zeros(n + 1), np.zeros(n + 1), np.zeros(n + 1), np.zeros(n + 1)
        dur = np.array([p[0] for p in phases]) if n else np.zeros(0)
        jer = np.array([p[1] for p in phases]) if n else np.zeros(0)
        for i in range(n):
            h, j = dur[i], jer[i]
            t0[i + 1] = t0[i] + h
            s0[i + 1] = s0[i] + v0[i] * h + a0[i] * h * h / 2 + j * h ** 3 / 6
            v0[i + 1] = v0[i] + a0[i] * h + j * h * h / 2
            a0[i + 1] = a0[i] + j * h
            if i + 1 in exact_v:  # an S-curve's end: zero acceleration at its target speed, exactly
                v0[i + 1], a0[i + 1] = exact_v[i + 1], 0.0
        s0 *= self.length / s0[-1] if s0[-1] > 0 else 1.0  # rounding and the bisections only (far below 1 µm)
        self.duration = float(t0[-1])
        t = np.union1d(np.arange(0.0, self.duration, sample_dt), t0)
        k = np.clip(np.searchsorted(t0, t, side="right") - 1, 0, max(n - 1, 0))
        if n:
            tau = t - t0[k]
            j = jer[k]
            self.t = t
            self.sigma = np.minimum(s0[k] + v0[k] * tau + a0[k] * tau ** 2 / 2 + j * tau ** 3 / 6, self.length)
            self.v = np.maximum(v0[k] + a0[k] * tau + j * tau ** 2 / 2, 0.0)
            self.a = a0[k] + j * tau
            self.sigma[-1], self.v[-1], self.a[-1] = self.length, 0.0, 0.0
            self.sigma = np.maximum.accumulate(self.sigma)
        else:
            self.t, self.sigma, self.v, self.a = np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1)

    def at_time(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Distance [m] and speed [m/s] at times ``t`` (s from the start; clamped to the profile): shapes of ``t``."""
        t = np.asarray(t, dtype=float)
        return np.interp(t, self.t, self.sigma), np.interp(t, self.t, self.v)

    def time_at(self, sigma) -> np.ndarray:
        """Time [s] at which the profile reaches ``sigma`` [m] (clamped to ``[0, duration]``)."""
        return np.interp(np.asarray(sigma, dtype=float), self.sigma, self.t)

    def speed_at(self, sigma) -> np.ndarray:
        """Reference speed [m/s] (unsigned) at distance ``sigma`` [m] along the segment; 0 at both ends."""
        return np.interp(np.asarray(sigma, dtype=float), self.sigma, self.v)


def plan_velocity(reference: SegmentReference, wheelbase: float, config: VelocityConfig | None = None
                  ) -> VelocityProfile:
    """The speed profile of one gear segment (:func:`speed_limits`, then :class:`VelocityProfile`).

    Args:
        reference: the segment.
        wheelbase: [m].
        config: speeds and limits.

    Returns:
        The profile; its ``duration`` is the time to drive the segment [s].
    """
    c = config or VelocityConfig()
    edges, lim = speed_limits(reference, wheelbase, c)
    return VelocityProfile(edges, lim, c.max_accel, c.max_jerk, c.sample_dt)
