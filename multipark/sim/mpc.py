"""Path tracking of one gear segment by a linear time-varying MPC, solved with OSQP.

The reference over the horizon is the segment's speed profile continued in time from where the
car stands: with ``σ`` the car's distance along the segment and ``t₀`` the profile's time at
``σ``, step ``k`` of the horizon refers to the profile's distance ``σ̄_k`` and speed ``v̄_k``
at ``t₀ + k·dt`` (signed by the gear) and to the path's curvature ``κ_k`` there, with the
feed-forward wheel angle ``δ̄_k = atan(L κ_k)``. Re-anchoring ``t₀`` at the car's own
progress every step means a car that falls behind is never asked to catch up, and a car that
stands still at the start is asked to move off.

State (error coordinates about the reference, the path's Frenet frame):
``ξ = [e_s, e_y, e_ψ, v, δ]`` — progress error along the segment (m), lateral offset (m,
positive left of the reference heading), heading error (rad), signed speed (m/s), wheel angle
(rad). Inputs ``u = [a, ω]``: acceleration (m/s², signed like v) and wheel-angle rate (rad/s).
The bicycle model linearised about ``e = 0, v = v̄_k, δ = δ̄_k`` (g the gear):

    ė_s = g (v − v̄_k)
    ė_y = v̄_k e_ψ
    ė_ψ = v̄_k / (L cos² δ̄_k) · (δ − δ̄_k) − v̄_k κ_k² e_y
    v̇ = a,   δ̇ = ω

discretised per step with the second-order (``I + hA + h²A²/2``) transition, the speed taking
the mean ``(a_{k−1} + a_k) / 2`` of consecutive acceleration commands over step ``k`` (``a_{−1}``
the measured acceleration): the vehicle's acceleration ramps from one command to the next. The QP over
``z = [ξ_0 … ξ_N, u_0 … u_{N−1}]`` minimises

    Σ_{k=1..N} w_s e_s² + w_y e_y² + w_ψ e_ψ² + w_v (v − v̄_k)² + w_δ (δ − δ̄_k)²   (× terminal at N)
    + Σ_k w_a a² + w_ω ω² + w_j ((a_k − a_{k−1}) / dt)² + w_ω̇ ((ω_k − ω_{k−1}) / dt)²

subject to the dynamics, ``ξ_0`` = the measured state, ``|δ_k| ≤ δ_max``, ``|ω_k| ≤ ω_max``,
``|a_k| ≤ a_max`` and ``0 ≤ g v_k ≤ v_max`` (the gear's direction only). These constraints are
always jointly feasible from a state the vehicle can be in. Jerk is a cost here, the vehicle's
actuator enforces its limit. The problem's sparsity is fixed, so each step only updates the
dynamics values, the linear cost and the bounds (``OSQP.update``) and warm-starts from the
previous solution, shifted by the whole MPC steps elapsed since it (none when, as by default,
the MPC step of 0.1 s is longer than the simulation's 0.05 s).

Around the MPC: before moving off a segment the car turns its wheels at standstill to the
segment's first curvature (``align_tolerance``); near the end (within ``end_tolerance`` of the
segment's length) and slower than ``stop_speed`` it brakes to a hold; the segment is finished when
the car stands still no more than ``end_tolerance`` before the segment's end along it, or past the
end (an overshoot: the gear does not allow going back; :meth:`SegmentTracker.overshoot` says how far).
The alignment gives up after ``align_time`` (noise may keep the wheels from settling).

A stop point (``stop_at`` of :meth:`SegmentTracker.control`, a distance along the segment; the
yielding of :mod:`multipark.sim.yielding` gives it) caps the reference: the speeds over the horizon
stay under the braking curve ``v ≤ sqrt(2 a_stop (stop_at − σ̄))`` at the reference's own distances
``σ̄`` (integrated from the capped speeds, so the curvature is looked up where the capped reference
is). Standing within ``end_tolerance`` of it, or having passed it, the car is braked to a hold (at
the vehicle's limit where it still moves, mode ``yield``). After a stop point the reference speed
rises from the car's own speed at no more than ``resume_accel`` until it meets the profile again.
Without a stop point, and before the first one, none of this runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import osqp
from scipy import sparse

from multipark.sim.reference import SegmentReference
from multipark.sim.vehicle_model import SimConfig, VehicleState
from multipark.sim.velocity import VelocityProfile
from multipark.vehicle import DEFAULT_VEHICLE, Vehicle

NX, NU = 5, 2  # error state [e_s, e_y, e_psi, v, steer], input [accel, steer_rate]


@dataclass(frozen=True)
class MPCConfig:
    """Horizon, weights and the segment logic of the tracking MPC."""

    horizon: int = 20  # steps N
    dt: float = 0.1  # MPC step [s]: the horizon N·dt = 2 s previews a full steering reversal (2.4 s at 0.5 rad/s)
    # weights: 1 / (acceptable error)² (Bryson's rule) — 2 cm lateral, 5 cm progress, 0.05 rad heading,
    # 0.1 m/s speed, 0.3 rad off the feed-forward angle, 1 m/s², 0.5 rad/s, 4 m/s³, 2 rad/s²
    w_progress: float = 400.0  # (e_s)² [1/m²]
    w_lateral: float = 2500.0  # (e_y)² [1/m²]
    w_heading: float = 400.0  # (e_ψ)² [1/rad²]
    w_speed: float = 100.0  # (v − v̄)² [s²/m²]
    w_steer: float = 10.0  # (δ − δ̄)², the feed-forward [1/rad²]
    w_accel: float = 1.0  # a² [s⁴/m²]
    w_steer_rate: float = 4.0  # ω² [s²/rad²]
    w_jerk: float = 0.06  # ((a_k − a_{k−1}) / dt)² [s⁶/m²]
    w_steer_accel: float = 0.25  # ((ω_k − ω_{k−1}) / dt)² [s⁴/rad²]
    terminal: float = 5.0  # factor on the state weights at step N
    end_tolerance: float = 0.05  # segment finished when standing within this of its last pose [m]
    stop_speed: float = 0.05  # within end_tolerance of the end and slower than this: brake to a hold [m/s]
    align_tolerance: float = 0.02  # wheel angle error to reach at standstill before moving off [rad]
    align_time: float = 3.5  # longest alignment [s] (lock to lock takes 2.4 s at 0.5 rad/s)
    stop_decel: float = 1.5  # deceleration of the braking curve to a stop point (control's stop_at) [m/s²]
    resume_accel: float = 0.8  # after a stop point, the reference speed rises no faster than this [m/s²]
    eps: float = 1e-4  # OSQP absolute and relative tolerance
    max_iter: int = 400  # OSQP iterations per solve


@dataclass(frozen=True)
class Control:
    """One step's commands and what the tracker saw."""

    accel: float  # acceleration command [m/s²], signed like the speed
    steer: float  # front-wheel angle command [rad]
    mode: str  # "align" | "track" | "stop" | "yield" (held at or braking past a stop point) | "fallback"
    # (OSQP found no solution: brake, keep the wheels)
    sigma: float  # distance along the segment [m]
    lateral: float  # signed lateral offset from the reference [m]
    heading: float  # heading error [rad]


class SegmentMPC:
    """The OSQP problem of the tracking MPC (fixed sparsity; values updated every solve).

    Args:
        vehicle: wheelbase and turning limit.
        sim: the vehicle's actuator limits (the MPC constrains the same ones).
        config: horizon and weights.
    """

    def __init__(self, vehicle: Vehicle = DEFAULT_VEHICLE, sim: SimConfig | None = None,
                 config: MPCConfig | None = None):
        self.vehicle = vehicle
        self.sim = sim or SimConfig()
        self.config = config or MPCConfig()
        self.max_steer = self.sim.steer_limit(vehicle)
        self.solves = 0
        self.iterations = 0
        self.failures = 0
        self._setup()

    # -------------------------------------------------------------- problem structure
    def _ix(self, k: int) -> int:
        return NX * k

    def _iu(self, k: int) -> int:
        return NX * (self.config.horizon + 1) + NU * k

    def _setup(self) -> None:
        c = self.config
        n = c.horizon
        nz = NX * (n + 1) + NU * n
        self._nz = nz
        rows: list[int] = []
        cols: list[int] = []
        vals: list[float] = []

        def put(r: int, col: int, v: float) -> None:
            rows.append(r)
            cols.append(col)
            vals.append(v)

        for i in range(NX):  # ξ_0 = measured
            put(i, i, 1.0)
        self._dyn_start = len(vals)
        for k in range(n):  # A_k ξ_k − ξ_{k+1} + B_k u_k (+ the previous acceleration's half) = −c_k
            for i in range(NX):
                r = NX + NX * k + i
                for j in range(NX):
                    put(r, self._ix(k) + j, 1.0)
                put(r, self._ix(k + 1) + i, -1.0)
                for j in range(NU):
                    put(r, self._iu(k) + j, 1.0)
                if k > 0:
                    put(r, self._iu(k - 1), 1.0)
        self._dyn_end = len(vals)
        r0 = NX + NX * n
        for k in range(1, n + 1):
            put(r0 + (k - 1), self._ix(k) + 3, 1.0)  # speed
            put(r0 + n + (k - 1), self._ix(k) + 4, 1.0)  # wheel angle
        for k in range(n):
            put(r0 + 2 * n + k, self._iu(k) + 0, 1.0)  # acceleration
            put(r0 + 3 * n + k, self._iu(k) + 1, 1.0)  # wheel-angle rate
        m = r0 + 4 * n
        self._m = m
        self._rows_v = slice(r0, r0 + n)
        order = np.arange(1, len(vals) + 1, dtype=float)
        a = sparse.csc_matrix((order, (rows, cols)), shape=(m, nz))
        self._perm = a.data.astype(int) - 1  # CSC slot -> entry index
        self._vals = np.asarray(vals)
        a.data = self._vals[self._perm]
        # cost (½ zᵀ P z + qᵀ z), constant
        diag = np.zeros(nz)
        q_state = np.array([c.w_progress, c.w_lateral, c.w_heading, c.w_speed, c.w_steer])
        for k in range(1, n + 1):
            diag[self._ix(k):self._ix(k) + NX] = 2.0 * q_state * (c.terminal if k == n else 1.0)
        self._q_state = q_state
        rate = np.array([c.w_jerk, c.w_steer_accel]) / c.dt ** 2
        self._rate = rate
        p = sparse.lil_matrix((nz, nz))
        for k in range(n):
            iu = self._iu(k)
            for j in range(NU):
                d = 2.0 * ([c.w_accel, c.w_steer_rate][j] + rate[j] * (2.0 if k < n - 1 else 1.0))
                p[iu + j, iu + j] = d
                if k > 0:
                    p[iu - NU + j, iu + j] = -2.0 * rate[j]
        for i in range(nz):
            if diag[i]:
                p[i, i] = diag[i]
        self._p = sparse.triu(p.tocsc()).tocsc()
        self._a = a
        lo, hi = np.zeros(m), np.zeros(m)
        self._lo_fixed, self._hi_fixed = lo, hi
        r = r0 + n
        lo[r:r + n], hi[r:r + n] = -self.max_steer, self.max_steer
        lo[r + n:r + 2 * n], hi[r + n:r + 2 * n] = -self.sim.max_accel, self.sim.max_accel
        lo[r + 2 * n:r + 3 * n], hi[r + 2 * n:r + 3 * n] = -self.sim.max_steer_rate, self.sim.max_steer_rate
        self._solver = osqp.OSQP()
        self._solver.setup(self._p, np.zeros(nz), a, lo.copy(), hi.copy(), verbose=False, eps_abs=c.eps,
                           eps_rel=c.eps, max_iter=c.max_iter, polishing=False, warm_starting=True)
        self._last: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the warm start (a new segment)."""
        self._last = None

    # -------------------------------------------------------------- one solve
    def solve(self, xi0: np.ndarray, accel: float, gear: int, v_ref: np.ndarray, kappa: np.ndarray,
              u_prev: tuple[float, float], shift: int = 1) -> np.ndarray | None:
        """Solve the MPC for one step.

        Args:
            xi0: ``(5,)`` measured error state ``[e_s, e_y, e_ψ, v, δ]``.
            accel: the measured acceleration [m/s²] (the first step's speed change starts from it).
            gear: +1 or −1.
            v_ref: ``(N + 1,)`` signed reference speeds at the horizon's steps [m/s].
            kappa: ``(N + 1,)`` path curvature at the horizon's steps [1/m].
            u_prev: ``(a, ω)`` before the first step, for the rate costs: the measured acceleration
                and the last wheel-angle rate.
            shift: horizon steps elapsed since the last solve (for the warm start).

        Returns:
            ``(N, 2)`` inputs ``[a, ω]``, or None where OSQP found no solution.
        """
        c = self.config
        n, h, wb = c.horizon, c.dt, self.vehicle.wheelbase
        g = 1.0 if gear > 0 else -1.0
        vb, kb = v_ref[:n], kappa[:n]
        db = np.arctan(wb * kb)
        b = vb / (wb * np.cos(db) ** 2)
        ac = np.zeros((n, NX, NX))
        ac[:, 0, 3] = g
        ac[:, 1, 2] = vb
        ac[:, 2, 1] = -vb * kb * kb
        ac[:, 2, 4] = b
        bc = np.zeros((NX, NU))
        bc[3, 0] = bc[4, 1] = 1.0
        cc = np.zeros((n, NX))
        cc[:, 0] = -g * vb
        cc[:, 2] = -b * db
        a2 = ac @ ac
        ad = np.eye(NX)[None] + h * ac + 0.5 * h * h * a2
        bd = h * bc[None] + 0.5 * h * h * (ac @ bc)
        cd = h * cc + 0.5 * h * h * np.einsum("kij,kj->ki", ac, cc)
        # the speed integrates the step's mean acceleration, (a_{k-1} + a_k) / 2 (a_{-1}: the measured one)
        half = 0.5 * bd[:, :, 0]
        first = np.concatenate([ad[0], -np.ones((NX, 1)), half[0][:, None], bd[0, :, 1:]], axis=1).reshape(-1)
        rest = np.concatenate([ad[1:], -np.ones((n - 1, NX, 1)), half[1:, :, None], bd[1:, :, 1:],
                               half[1:, :, None]], axis=2).reshape(-1)
        self._vals[self._dyn_start:self._dyn_end] = np.concatenate([first, rest])
        cd[0] += half[0] * accel
        lo, hi = self._lo_fixed.copy(), self._hi_fixed.copy()
        lo[:NX] = hi[:NX] = xi0
        lo[NX:NX + NX * n] = hi[NX:NX + NX * n] = -cd.reshape(-1)
        vmax = self.sim.max_speed
        lo[self._rows_v], hi[self._rows_v] = (0.0, vmax) if g > 0 else (-vmax, 0.0)
        q = np.zeros(self._nz)
        w = self._q_state
        f = np.ones(n)
        f[-1] = c.terminal
        q[self._ix(1) + 3:self._ix(n + 1):NX] = -2.0 * f * w[3] * v_ref[1:]
        q[self._ix(1) + 4:self._ix(n + 1):NX] = -2.0 * f * w[4] * np.arctan(wb * kappa[1:])
        iu0 = self._iu(0)
        q[iu0:iu0 + NU] = -2.0 * self._rate * np.asarray(u_prev, dtype=float)
        self._solver.update(q=q, l=lo, u=hi, Ax=self._vals[self._perm])
        if self._last is not None and shift >= 0:
            self._solver.warm_start(x=self._shifted(self._last, shift, xi0))
        res = self._solver.solve(raise_error=False)
        self.solves += 1
        self.iterations += int(res.info.iter)
        x = None if res.x is None else np.asarray(res.x)
        if x is None or res.info.status not in ("solved", "solved inaccurate", "maximum iterations reached") \
                or not np.all(np.isfinite(x)):
            self.failures += 1
            self._last = None
            return None
        self._last = x
        return x[self._iu(0):].reshape(n, NU)

    def _shifted(self, z: np.ndarray, s: int, xi0: np.ndarray) -> np.ndarray:
        """The last solution moved ``s`` steps earlier (the tail repeated), starting at ``xi0``."""
        n = self.config.horizon
        xs = z[:NX * (n + 1)].reshape(n + 1, NX)
        us = z[NX * (n + 1):].reshape(n, NU)
        s = min(s, n)
        xs = np.concatenate([xs[s:], np.repeat(xs[-1:], s, axis=0)])
        us = np.concatenate([us[s:], np.repeat(us[-1:], s, axis=0)])
        xs[0] = xi0
        return np.concatenate([xs.reshape(-1), us.reshape(-1)])


class SegmentTracker:
    """Drives one gear segment at a time: alignment at standstill, the MPC, the stop at the end.

    Args:
        vehicle: the vehicle.
        sim: the vehicle's step and limits.
        config: the MPC.
    """

    def __init__(self, vehicle: Vehicle = DEFAULT_VEHICLE, sim: SimConfig | None = None,
                 config: MPCConfig | None = None):
        self.vehicle = vehicle
        self.sim = sim or SimConfig()
        self.config = config or MPCConfig()
        self.mpc = SegmentMPC(vehicle, self.sim, self.config)
        self.reference: SegmentReference | None = None
        self.profile: VelocityProfile | None = None

    def start(self, reference: SegmentReference, profile: VelocityProfile, state: VehicleState) -> None:
        """Begin tracking ``reference`` with ``profile`` from ``state`` (standing, in the segment's gear)."""
        self.reference, self.profile = reference, profile
        self._sigma = 0.0
        self._moved = False
        self._aligning = 0.0  # time spent aligning the wheels [s]
        self._u_prev = (float(state.accel), 0.0)
        self._t_last: float | None = None
        self._resuming = False  # a stop point was given: the reference speed ramps up from the car's
        self.mpc.reset()

    def errors(self, state: VehicleState) -> tuple[float, float, float]:
        """``(σ, e_y, e_ψ)`` of ``state`` on the current segment (the search starts at the last ``σ``)."""
        return self.reference.project(state.x, state.y, state.yaw, self._sigma)

    def finished(self, state: VehicleState) -> bool:
        """True when ``state`` stands still at most ``end_tolerance`` before the segment's end (along it), or past it."""
        if not state.standstill or not self._moved and self.reference.length > self.config.end_tolerance:
            return False
        return self.errors(state)[0] >= self.reference.length - self.config.end_tolerance

    def overshoot(self, state: VehicleState) -> float:
        """How far past the segment's end ``state`` stands [m] (0 when not past it)."""
        return max(self.errors(state)[0] - self.reference.length, 0.0)

    def control(self, state: VehicleState, stop_at: float | None = None, decel: float | None = None) -> Control:
        """The commands for the next simulation step from ``state`` (the state the commands will act on).

        Args:
            state: the vehicle (after any actuator delay has been predicted away by the caller).
            stop_at: a distance along the segment [m] at which to stand still (a yield), or None to
                follow the profile (exactly as without the argument).
            decel: the braking curve's deceleration [m/s²]; None: ``MPCConfig.stop_decel``.

        Returns:
            The commands, the mode and the errors.
        """
        c, ref, prof = self.config, self.reference, self.profile
        g = ref.gear
        sigma, e_y, e_psi = self.errors(state)
        self._sigma = sigma
        length = ref.length
        if not state.standstill:
            self._moved = True
        brake = -g * self.sim.max_accel
        if not self._moved and self._aligning < c.align_time:
            self._aligning += self.sim.dt
            target = math.atan(self.vehicle.wheelbase * float(ref.curvature_at(min(max(sigma, 0.0), length) + 1e-6)))
            target = min(max(target, -self.mpc.max_steer), self.mpc.max_steer)
            if abs(state.steer - target) > c.align_tolerance:
                return Control(brake, target, "align", sigma, e_y, e_psi)
        if sigma >= length - c.end_tolerance and abs(state.v) < c.stop_speed and (self._moved or length <= 0.0):
            self._u_prev = (0.0, 0.0)
            return Control(brake, state.steer, "stop", sigma, e_y, e_psi)
        if stop_at is not None:
            self._resuming = True
            if sigma >= stop_at or sigma >= stop_at - c.end_tolerance and abs(state.v) < c.stop_speed:
                self._u_prev = (0.0, 0.0)
                self.mpc.reset()
                return Control(brake, state.steer, "yield", sigma, e_y, e_psi)
        n, h = c.horizon, c.dt
        t0 = float(prof.time_at(min(max(sigma, 0.0), length)))
        s_ref, v_ref = prof.at_time(t0 + h * np.arange(n + 1))
        if self._resuming:
            s_ref, v_ref = self._capped(s_ref, v_ref, abs(state.v), stop_at,
                                        c.stop_decel if decel is None else float(decel))
        kappa = ref.curvature_at(s_ref)
        xi0 = np.array([sigma - s_ref[0], e_y, e_psi, state.v, state.steer])
        shift = 0 if self._t_last is None else int(round((state.t - self._t_last) / h))
        self._t_last = state.t
        u = self.mpc.solve(xi0, state.accel, g, g * v_ref, kappa, (state.accel, self._u_prev[1]), shift)
        if u is None:
            self._u_prev = (0.0, 0.0)
            return Control(brake, state.steer, "fallback", sigma, e_y, e_psi)
        a, w = float(u[0, 0]), float(u[0, 1])
        self._u_prev = (a, w)
        steer = min(max(state.steer + w * self.sim.dt, -self.mpc.max_steer), self.mpc.max_steer)
        return Control(a, steer, "track", sigma, e_y, e_psi)

    def _capped(self, s_ref: np.ndarray, v_ref: np.ndarray, speed: float, stop_at: float | None,
                decel: float) -> tuple[np.ndarray, np.ndarray]:
        """The horizon's reference under the braking curve to ``stop_at`` and the resume ramp.

        Args:
            s_ref, v_ref: ``(N + 1,)`` the profile's distances [m] and (unsigned) speeds [m/s].
            speed: the car's speed [m/s] (unsigned), where the ramp starts.
            stop_at: the stop point [m], or None (the ramp only).
            decel: the braking curve's deceleration [m/s²].

        Returns:
            ``(N + 1,)`` distances and speeds: ``v_k ≤ v_ref_k``, ``v_k ≤ speed + resume_accel · k h``
            and, with a stop point, ``v_{k+1}² ≤ 2 a (stop_at − s_{k+1})`` with
            ``s_{k+1} = s_k + h (v_k + v_{k+1}) / 2`` (exact on the curve: constant deceleration ``a``).
        """
        h, n = self.config.dt, len(s_ref) - 1
        ramp = speed + self.config.resume_accel * h * np.arange(n + 1)
        tol = self.config.stop_speed
        if stop_at is None and v_ref[0] <= speed + tol and (v_ref <= ramp + tol).all():
            self._resuming = False  # caught up with the profile
            return s_ref, v_ref
        s_out, v_out = np.empty(n + 1), np.empty(n + 1)
        s, v = float(s_ref[0]), min(float(v_ref[0]), float(ramp[0]))
        if stop_at is not None:
            v = min(v, math.sqrt(2.0 * decel * max(stop_at - s, 0.0)))
        s_out[0], v_out[0] = s, v
        ah = decel * h
        for k in range(1, n + 1):
            w = min(float(v_ref[k]), float(ramp[k]))
            if stop_at is not None:  # largest w with w² ≤ 2a (stop − s − h (v + w) / 2)
                disc = ah * ah - 4.0 * (ah * v - 2.0 * decel * (stop_at - s))
                w = min(w, max(0.5 * (math.sqrt(disc) - ah), 0.0) if disc > 0.0 else 0.0)
            s = s + 0.5 * h * (v + w)
            if stop_at is not None:
                s = min(s, max(stop_at, float(s_ref[0])))
            v = w
            s_out[k], v_out[k] = s, v
        return s_out, v_out
