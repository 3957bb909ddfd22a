"""Driving a whole multi-segment path: speed profile + MPC + simulated vehicle, segment by segment.

From the path's first pose at rest, each gear segment is driven in turn: put the car in the
segment's gear (it stands still), turn the wheels to the segment's first curvature, follow the
segment with :class:`~multipark.sim.mpc.SegmentTracker` along its
:func:`~multipark.sim.velocity.plan_velocity` profile, stop at its end, and go on with the next
one. Where the vehicle has an actuator delay, the tracker is given the state the vehicle will be
in when the new command acts: the current state advanced through the commands still queued, on
the noise-free model. The executed trajectory is recorded as the drive file's rows (DESIGN §2).

With movers, a :class:`~multipark.sim.yielding.Yielder` checks the path ahead every
``YieldConfig.check_every`` steps (and at each segment's first step) and hands the tracker the stop
point it finds (``SegmentTracker.control(state, stop_at)``); the yields and resumes are the
result's ``events``. Without movers nothing of this runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from multipark.plan import Path
from multipark.scenes.movers import Mover
from multipark.sim.mpc import Control, MPCConfig, SegmentTracker
from multipark.sim.reference import SegmentReference
from multipark.sim.vehicle_model import SimConfig, VehicleSimulator, VehicleState
from multipark.sim.velocity import VelocityConfig, plan_velocity
from multipark.sim.yielding import YieldConfig, Yielder
from multipark.vehicle import DEFAULT_VEHICLE, Vehicle


@dataclass
class TrackResult:
    """What the simulated vehicle did on a path."""

    trajectory: np.ndarray  # (T, 7) rows [t, x, y, yaw, v, steer, gear], one per step, the start included
    cross_track: np.ndarray  # (T,) signed lateral offset from the segment being driven [m]
    reason: str  # "done" (every segment driven to its end) | "timeout"
    segment_ends: list[int] = field(default_factory=list)  # row at which each finished segment ended
    overshoots: list[float] = field(default_factory=list)  # how far each finished segment ended past its end [m]
    planned_time: float = 0.0  # sum of the speed profiles' durations [s]
    modes: dict[str, int] = field(default_factory=dict)  # steps per tracker mode (align, track, stop, yield, fallback)
    mpc_solves: int = 0
    mpc_iterations: int = 0  # OSQP iterations, all solves together
    # {"t", "kind": "yield" | "resume", "mover": index} in time order (a yield still on at the end has no resume)
    events: list[dict] = field(default_factory=list)

    @property
    def final_pose(self) -> np.ndarray:
        """The vehicle's last pose ``(3,)``."""
        return self.trajectory[-1, 1:4].copy()

    @property
    def duration(self) -> float:
        """Simulated time [s]."""
        return float(self.trajectory[-1, 0] - self.trajectory[0, 0])


def drive_path(path: Path, vehicle: Vehicle = DEFAULT_VEHICLE, sim: SimConfig | None = None,
               velocity: VelocityConfig | None = None, mpc: MPCConfig | None = None,
               time_limit: float | None = None, movers: list[Mover] | None = None,
               yield_config: YieldConfig | None = None) -> TrackResult:
    """Drive ``path`` from its first pose, at rest, to its end.

    Args:
        path: the plan's path (segments alternating gears, joints shared).
        vehicle: the vehicle.
        sim: the simulated vehicle's step, limits, delay and noise.
        velocity: the speed profiles.
        mpc: the tracker.
        time_limit: simulated seconds before giving up; None: twice the profiles' total
            duration plus 10 s per segment, plus, with movers, the time each mover is present
            and ``resume_delay`` for each (the waiting).
        movers: moving obstacles to yield to (the drive starts at their time 0); None or empty: none.
        yield_config: the yielding; None: :class:`YieldConfig` defaults.

    Returns:
        The executed trajectory, the cross-track error at each row, ``reason`` ``"done"`` or
        ``"timeout"``, and the yield events.

    Raises:
        ValueError: an empty path, or a yield deceleration beyond the vehicle's ``max_accel``.
    """
    sim = sim or SimConfig()
    velocity = velocity or VelocityConfig()
    segments = [s for s in path.segments if len(s.poses)]
    if not segments:
        raise ValueError("the path has no segment")
    yielder = Yielder(movers, vehicle, yield_config) if movers else None
    if yielder is not None and yielder.config.decel > sim.max_accel:
        raise ValueError(f"the yield deceleration {yielder.config.decel:g} m/s² exceeds the vehicle's "
                         f"{sim.max_accel:g} m/s²")
    first = np.asarray(segments[0].poses[0], dtype=float)
    car = VehicleSimulator(VehicleState.at_rest(first, gear=segments[0].gear), vehicle, sim)
    tracker = SegmentTracker(vehicle, sim, mpc)
    refs = [SegmentReference(s.poses, s.gear) for s in segments]
    profiles = [plan_velocity(r, vehicle.wheelbase, velocity) for r in refs]
    planned = float(sum(p.duration for p in profiles))
    limit = 2.0 * planned + 10.0 * len(segments) if time_limit is None else float(time_limit)
    if yielder is not None and time_limit is None:
        limit += sum(max(m.end_time - max(m.start_time, 0.0), 0.0) + yielder.config.resume_delay for m in movers)
    rows = [car.state.row()]
    cross = [0.0]
    ends: list[int] = []
    over: list[float] = []
    modes: dict[str, int] = {}
    reason = "done"
    for ref, prof in zip(refs, profiles):
        car.shift(ref.gear)
        tracker.start(ref, prof, car.state)
        stop_at, steps = None, 0
        if yielder is not None:
            yielder.new_segment()
        while True:
            state = _predicted(car)
            if tracker.finished(car.state) and tracker.finished(state):
                ends.append(len(rows) - 1)
                over.append(tracker.overshoot(car.state))
                break
            if car.state.t >= limit:
                reason = "timeout"
                break
            cmd, stop_at = command(tracker, state, yielder, steps, stop_at, prof)
            steps += 1
            modes[cmd.mode] = modes.get(cmd.mode, 0) + 1
            now = car.step(cmd.accel, cmd.steer)
            rows.append(now.row())
            cross.append(tracker.reference.project(now.x, now.y, now.yaw, cmd.sigma)[1])
        if reason != "done":
            break
    return TrackResult(trajectory=np.asarray(rows), cross_track=np.asarray(cross), reason=reason, segment_ends=ends,
                       overshoots=over, planned_time=planned, modes=modes, mpc_solves=tracker.mpc.solves,
                       mpc_iterations=tracker.mpc.iterations,
                       events=list(yielder.events) if yielder is not None else [])


def command(tracker: SegmentTracker, state: VehicleState, yielder: Yielder | None, step: int, stop_at: float | None,
            profile) -> tuple[Control, float | None]:
    """The tracker's command for ``state`` and the stop point it honours: without a yielder the
    profile's; with one, its stop point, checked again every ``check_every`` steps (``step`` counts
    the segment's steps from 0) and held in between."""
    if yielder is None:
        return tracker.control(state), None
    if step % yielder.config.check_every == 0:
        stop_at = yielder.update(state, tracker.reference, tracker.errors(state)[0], state.t, profile)
    return tracker.control(state, stop_at, yielder.config.decel), stop_at


def _predicted(car: VehicleSimulator) -> VehicleState:
    """The state when a command given now acts: ``car``'s state advanced through its queued commands."""
    state = car.state
    for a, d in car.pending():
        state = car.model.step(state, a, d)
    return state
