"""Yielding to movers: where on the current segment the car must stand still, and when it may go on.

:meth:`Yielder.stop_point` predicts conflicts on the path ahead. It takes *stations* every
``station_step`` along the current segment, from the car's distance ``σ`` up to ``lookahead``
ahead (not past the segment's end), and puts the ego footprint at each one: the vehicle's rectangle
at the reference pose there, grown by ``ego_margin``. Station ``i``, ``d_i`` ahead, is reached
within a time window. With the segment's speed profile (as :func:`~multipark.sim.tracking.drive_path`
gives it) the window runs from the profile's own time to the station, ``T(σ_i) − T(σ)``, to that
time plus the catch-up of a car slower than the profile, ``(v̄(σ) − |v|) / (2 catch_up_accel)``.
Without a profile it is the simple bracket

- earliest ``d_i / max(|v|, fast_speed)`` (the car at once at its cruise speed),
- latest ``d_i / max(|v|, creep_speed)`` (the car keeps its current speed, at least a creep speed).

Either window is widened by ``time_buffer`` on both sides and cut at ``horizon``. At the segment's
end, where the car stands to shift gear and turn its wheels, it lasts ``end_dwell`` longer.

Each mover's rectangle, grown by ``mover_margin``, is sampled every ``time_step`` over
``[t, t + horizon]``. A station conflicts when some sample inside its window overlaps its footprint.
The rectangles are tested exactly (separating axes, vectorised in numpy) after a bounding-circle
pre-test. On a conflict the car must be able to wait, so it stands still ``stop_gap`` before the
first station that any mover overlaps at some sample from the car's earliest arrival there up to
the mover's last time (at most ``wait_horizon``). That is not only inside the window nor only within
the horizon, so the car does not wait where a mover will walk into it later. Where that point is
behind the car, it stops at once. Two exceptions:

- a mover whose rectangle comes within ``near_margin`` of the car's footprint right now is a
  conflict, and the car stops where it is;
- where the car could not stop before that point, even braking at ``hard_decel`` after
  ``reaction``, and no mover meets it inside the unbuffered windows, the car goes on instead of
  stopping in the mover's way (a mover that appears beside the car as it passes).

:meth:`Yielder.update` keeps the state of a drive. A conflict starts a yield (a ``"yield"`` event
with the mover's index), and while the yield lasts the stop point only moves back, never forward.
The yield ends (a ``"resume"`` event) once no conflict has been seen for ``resume_delay``; until
then the car holds.

What it does not do: the movers follow their given trajectories, known in full (a perfect
prediction), and neither side reacts to the other. It does not look past the end of the current
segment, nor plan around a mover, nor back off; it only waits. A mover that walks into the car while
it stands still still hits it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from multipark.scenes.movers import Mover
from multipark.sim.reference import SegmentReference
from multipark.sim.vehicle_model import VehicleState
from multipark.sim.velocity import VelocityProfile
from multipark.vehicle import DEFAULT_VEHICLE, Vehicle


@dataclass(frozen=True)
class YieldConfig:
    """What the yielding looks at, and how the car stops and resumes."""

    lookahead: float = 8.0  # path ahead checked, along the current segment [m]
    horizon: float = 8.0  # time ahead checked [s]
    station_step: float = 0.25  # spacing of the footprints along the path [m]
    time_step: float = 0.1  # sampling of the movers' motion [s]
    end_dwell: float = 3.5  # the car stands this long at a segment's end (shift, wheels; MPCConfig.align_time) [s]
    wait_horizon: float = 60.0  # how far ahead a place to wait is checked for movers that come by later [s]
    time_buffer: float = 1.0  # widening of each station's arrival window on both sides [s]
    fast_speed: float = 1.5  # without a profile, the earliest arrival assumes at least this speed [m/s]
    creep_speed: float = 0.5  # without a profile, the latest arrival assumes at least this speed [m/s]
    catch_up_accel: float = 0.8  # with a profile, a car slower than it catches up at this [m/s²] (MPCConfig.resume_accel)
    ego_margin: float = 0.3  # growth of the ego footprint on every side [m]
    mover_margin: float = 0.2  # growth of each mover's rectangle on every side [m]
    near_margin: float = 0.5  # a mover this close to the car's footprint right now: stop where it is [m]
    stop_gap: float = 0.3  # stand still this far before the first conflicting station [m] (>= station_step)
    decel: float = 1.5  # comfortable deceleration of the stop [m/s²] (at most the vehicle's SimConfig.max_accel)
    hard_decel: float = 2.0  # the vehicle's braking limit (SimConfig.max_accel) [m/s²], for "too late to stop"
    reaction: float = 0.4  # time before the brake bites, for "too late to stop" [s] (check period + jerk ramp)
    resume_delay: float = 1.0  # no conflict for this long before the car resumes [s]
    check_every: int = 4  # simulation steps between checks (every 0.2 s at 20 Hz)

    def __post_init__(self):
        for name in ("lookahead", "horizon", "station_step", "time_step", "wait_horizon", "fast_speed", "creep_speed",
                     "catch_up_accel", "decel", "hard_decel"):
            if not getattr(self, name) > 0:
                raise ValueError(f"YieldConfig.{name} must be positive, got {getattr(self, name)!r}")
        for name in ("time_buffer", "end_dwell", "ego_margin", "mover_margin", "near_margin", "stop_gap", "resume_delay",
                     "reaction"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"YieldConfig.{name} must not be negative, got {getattr(self, name)!r}")
        if isinstance(self.check_every, bool) or not isinstance(self.check_every, int) or self.check_every < 1:
            raise ValueError(f"YieldConfig.check_every must be a positive integer, got {self.check_every!r}")


def rectangles_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether rectangles overlap (touching counts), by separating axes.

    Args:
        a, b: ``(..., 4, 2)`` rectangle corners in order (broadcast against each other).

    Returns:
        ``(...)`` bool.
    """
    a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    axes = np.concatenate([a[..., 1:3, :] - a[..., 0:2, :], b[..., 1:3, :] - b[..., 0:2, :]], axis=-2)  # (..., 4, 2)
    pa = np.einsum("...ci,...ki->...kc", a, axes)  # (..., 4 axes, 4 corners)
    pb = np.einsum("...ci,...ki->...kc", b, axes)
    apart = (pa.max(-1) < pb.min(-1)) | (pb.max(-1) < pa.min(-1))
    return ~apart.any(-1)


def _grown(vehicle: Vehicle, margin: float) -> Vehicle:
    """``vehicle`` with its footprint grown by ``margin`` on every side (same rear axle)."""
    return dataclasses.replace(vehicle, front_overhang=vehicle.front_overhang + margin,
                               rear_overhang=vehicle.rear_overhang + margin, width=vehicle.width + 2.0 * margin)


class Yielder:
    """Predicts conflicts between the path ahead and the movers, and keeps the yield state of a drive.

    Args:
        movers: the moving obstacles (their indices name them in the results and events).
        vehicle: the ego vehicle.
        config: the parameters.
    """

    def __init__(self, movers: list[Mover], vehicle: Vehicle = DEFAULT_VEHICLE, config: YieldConfig | None = None):
        self.movers = list(movers)
        self.vehicle = vehicle
        self.config = config or YieldConfig()
        c = self.config
        self._ego = _grown(vehicle, c.ego_margin)
        self._near = _grown(vehicle, c.near_margin)
        body = self._ego.body_outline()
        self._centre = 0.5 * (body[0, 0] + body[1, 0])  # footprint centre ahead of the rear axle [m]
        self._ego_radius = 0.5 * math.hypot(body[1, 0] - body[0, 0], body[2, 1] - body[1, 1])
        self._radius = [0.5 * math.hypot(*(m.size + 2.0 * c.mover_margin)) for m in self.movers]
        self._times = np.arange(int(round(c.horizon / c.time_step)) + 1) * c.time_step  # (J,) offsets [s]
        self.events: list[dict] = []
        self._mover: int | None = None
        self._stop: float | None = None
        self._clear_since: float | None = None

    # ------------------------------------------------------------------ prediction
    def stop_point(self, state: VehicleState, reference: SegmentReference, sigma: float, t: float,
                   profile: VelocityProfile | None = None) -> tuple[float | None, int | None]:
        """Where on ``reference`` the car must stand still for a mover, if anywhere.

        Args:
            state: the vehicle (its pose for the check of its surroundings now, its speed for the timing).
            reference: the segment being driven.
            sigma: the car's distance along it [m].
            t: the time of ``state`` [s] (the movers' clock).
            profile: the segment's speed profile, for the arrival times; None: the simple bracket
                (module docstring).

        Returns:
            ``(stop_at, mover)``: the distance along the segment at which to stand still [m], at least
            ``sigma``, and the index of the mover it is for; ``(None, None)`` when nothing conflicts.
        """
        c = self.config
        if not self.movers:
            return None, None
        pose = np.array([state.x, state.y, state.yaw])
        near = self._near.footprint(pose)  # (4, 2)
        for k, m in enumerate(self.movers):
            poly, present = m.polygons_at(t, c.mover_margin)
            if present and bool(rectangles_overlap(near, poly)):
                return float(sigma), k
        end = max(reference.length, sigma)
        n = int(math.floor(min(c.lookahead, end - sigma) / c.station_step + 1e-9))
        stations = sigma + c.station_step * np.arange(n + 1)  # (S,)
        if stations[-1] < min(end, sigma + c.lookahead) - 1e-9:
            stations = np.append(stations, min(end, sigma + c.lookahead))
        poses = reference.poses_at(stations)  # (S, 3)
        feet = self._ego.footprint(poses)  # (S, 4, 2)
        centres = poses[:, :2] + self._centre * np.stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])], axis=1)
        speed = abs(state.v)
        ahead = stations - sigma
        if profile is None:  # the car at once at the cruise speed .. keeps its speed, at least a creep
            early = ahead / max(speed, c.fast_speed) - c.time_buffer  # (S,) offsets from t [s]
            late = ahead / max(speed, c.creep_speed) + c.time_buffer
        else:  # along the profile, late by the catch-up of a car slower than it
            at = np.clip(np.append(stations, sigma), 0.0, profile.length)
            tp = profile.time_at(at)
            nominal = tp[:-1] - tp[-1] + np.maximum(stations - profile.length, 0.0) / c.fast_speed
            lag = max(float(profile.speed_at(at[-1])) - speed, 0.0) / (2.0 * c.catch_up_accel)
            early = nominal - c.time_buffer
            late = nominal + lag + c.time_buffer
        after = self._times[None, :] >= early[:, None]  # (S, J) from the earliest arrival on
        window = after & (self._times[None, :] <= late[:, None])  # (S, J) the arrival window
        tight = (self._times[None, :] >= early[:, None] + c.time_buffer) \
            & (self._times[None, :] <= late[:, None] - c.time_buffer)  # (S, J) without the buffer
        if stations[-1] >= reference.length - 1e-9:  # the car stands at the segment's end (gear shift, wheels)
            window[-1] = after[-1] & (self._times <= late[-1] + c.end_dwell)
            tight[-1] = (self._times >= early[-1] + c.time_buffer) & (self._times <= late[-1] - c.time_buffer
                                                                      + c.end_dwell)
        times = t + self._times
        conflict: tuple[float, int] | None = None  # the first station met inside its window, and the mover
        meets = False  # some mover overlaps a station inside its unbuffered window
        for k, m in enumerate(self.movers):
            if m.end_time < t or m.start_time > times[-1]:
                continue
            i, j = self._hits(k, feet, centres, times, after)
            inside = window[i, j]
            if not inside.any():
                continue  # the car passes every station before (or after) the mover does
            meets |= bool(tight[i, j].any())
            first = float(stations[i[inside].min()])
            if conflict is None or first < conflict[0]:
                conflict = (first, k)
        if conflict is None:
            return None, None
        # where the car can wait: short of every station that a mover overlaps from the car's earliest
        # arrival there to the mover's last time (a waiting car stays), not only within the horizon
        wait = conflict[0]
        for k, m in enumerate(self.movers):
            if m.end_time < t:
                continue
            offsets = np.arange(0.0, min(m.end_time - t, c.wait_horizon) + c.time_step, c.time_step)  # (J',)
            i, _ = self._hits(k, feet, centres, t + offsets, offsets[None, :] >= early[:, None])
            if len(i):
                wait = min(wait, float(stations[i.min()]))
        stop = wait - c.stop_gap
        if not meets and stop < sigma + speed * c.reaction + speed * speed / (2.0 * c.hard_decel):
            return None, None  # too late to stop before it, and going on clears it: go on
        return max(stop, float(sigma)), conflict[1]

    def _hits(self, k: int, feet: np.ndarray, centres: np.ndarray, times: np.ndarray,
              mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Station and time indices ``(i, j)`` where mover ``k`` (grown) overlaps the station footprints.

        Args:
            k: the mover.
            feet: ``(S, 4, 2)`` grown ego footprints at the stations.
            centres: ``(S, 2)`` their centres.
            times: ``(J,)`` times [s].
            mask: ``(S, J)`` the pairs to test.

        Returns:
            Two ``(H,)`` index arrays of the overlapping pairs.
        """
        m = self.movers[k]
        pose, present = m.poses_at(times)  # (J, 3), (J,)
        if not present.any():
            return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
        dist = np.hypot(centres[:, None, 0] - pose[None, :, 0], centres[:, None, 1] - pose[None, :, 1])
        cand = mask & present[None, :] & (dist <= self._ego_radius + self._radius[k])  # NaN compares False
        i, j = np.nonzero(cand)
        if not len(i):
            return i, j
        polys, _ = m.polygons_at(times[j], self.config.mover_margin)
        hit = rectangles_overlap(feet[i], polys)
        return i[hit], j[hit]

    # ------------------------------------------------------------------ the state of a drive
    @property
    def yielding(self) -> bool:
        """True while a yield lasts (from its conflict until the resume)."""
        return self._mover is not None

    def new_segment(self) -> None:
        """The car starts a new segment (standing at its start): the stop point is dropped; while a
        yield lasts, the car holds at the start until the next check."""
        self._stop = 0.0 if self._mover is not None else None

    def update(self, state: VehicleState, reference: SegmentReference, sigma: float, t: float,
               profile: VelocityProfile | None = None) -> float | None:
        """One check during a drive (:meth:`stop_point` with hysteresis); records the yield and resume events.

        Returns:
            The distance along the segment at which to stand still [m], or None to follow the profile.
        """
        c = self.config
        stop, mover = self.stop_point(state, reference, sigma, t, profile)
        if stop is not None:
            self._clear_since = None
            if self._mover is None:
                self.events.append({"t": float(t), "kind": "yield", "mover": int(mover)})
            elif mover != self._mover:
                self.events.append({"t": float(t), "kind": "resume", "mover": int(self._mover)})
                self.events.append({"t": float(t), "kind": "yield", "mover": int(mover)})
            self._mover = mover
            self._stop = stop if self._stop is None else min(self._stop, stop)
        elif self._mover is not None:
            if self._clear_since is None:
                self._clear_since = float(t)
            if t - self._clear_since >= c.resume_delay - 1e-9:
                self.events.append({"t": float(t), "kind": "resume", "mover": int(self._mover)})
                self._mover = self._stop = self._clear_since = None
        return self._stop
