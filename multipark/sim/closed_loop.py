"""The onboard loop: plan, drive a gear segment, replan from where the car stands, until parked.

A planner behind the :class:`~multipark.planner.base.Planner` interface (the expert, MultiPark in
either input mode, any baseline) plans from the scene's start; the car then drives the plan one
gear segment at a time (:func:`~multipark.sim.velocity.plan_velocity`, the MPC of
:class:`~multipark.sim.mpc.SegmentTracker`, the simulated vehicle), yielding to movers
(:class:`~multipark.sim.yielding.Yielder`). It replans from its executed pose, with fresh inputs
(the planner rasterises or renders the scene from that pose, as a car's perception would see it):

- at every gear shift (``DriveConfig.replan_at_gear_shift``), standing, before the next segment;
- when it drifts from the segment it drives (``drift_distance`` laterally or ``drift_heading_deg``):
  it brakes to a standstill first;
- when the plan's last segment ends short of the slot (the car's own check: the target pose and
  slot polygon are the user's pick, the car knows them): up to ``stop_short_attempts`` times.

Consistency between consecutive plans: a replan at a gear shift keeps the gear the previous plan
was about to drive. Of the new plan's selected path and its candidates (best first), the first
whose first segment has that gear is taken; only when none does is the new selection taken as is.
A replan that returns nothing keeps the rest of the previous plan. Plans are made standing, so
the simulated clock does not run while planning; each replan's planning time is recorded.

The planner sees the static scene only (movers removed: they are handled by yielding, not by
planning). Collisions are the simulator's business: every executed pose is checked against the
scene's obstacles and the movers at that time, and a contact ends the drive (``collision``).
That check reads the scene's polygons as the world would, never as the planner does.
"""

from __future__ import annotations

import math
import multiprocessing as mp
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import shapely

from multipark.checks.cover import cover_rate
from multipark.collision.exact import ExactCollisionChecker
from multipark.geometry.se2 import relative
from multipark.io.drive_io import Drive
from multipark.plan import Path, Plan, Segment
from multipark.planner.base import Planner
from multipark.scenes.model import Scene
from multipark.sim.mpc import MPCConfig, SegmentTracker
from multipark.sim.reference import SegmentReference
from multipark.sim.tracking import _predicted, command
from multipark.sim.vehicle_model import SimConfig, VehicleSimulator, VehicleState
from multipark.sim.velocity import VelocityConfig, plan_velocity
from multipark.sim.yielding import YieldConfig, Yielder

REASONS = ("parked", "collision", "timeout", "no_plan", "stopped_short")


@dataclass(frozen=True)
class DriveConfig:
    """When to replan and when a drive ends."""

    replan_at_gear_shift: bool = True  # replan standing at every gear shift
    drift_distance: float = 0.5  # lateral offset from the driven segment that triggers a replan [m]
    drift_heading_deg: float = 20.0  # heading error that triggers a replan [deg]
    stop_short_attempts: int = 3  # replans after the plan ended short of the slot
    max_plans: int = 20  # plans per drive, the first one included
    parked_cover: float = 0.9  # parked: the footprint's cover of the target slot above this ...
    parked_heading_deg: float = 10.0  # ... and the heading within this of the target's
    time_limit: float = 240.0  # simulated seconds before a drive times out
    min_segment: float = 0.03  # segments shorter than this are not driven [m]
    keep_gear: bool = True  # the consistency rule of the module docstring
    candidates_kept: int = 3  # candidates written per plan into the drive file (for pictures)


@dataclass
class _Run:
    """The state of one drive in progress."""

    car: VehicleSimulator
    rows: list = field(default_factory=list)
    replans: list = field(default_factory=list)
    events: list = field(default_factory=list)
    plans: list = field(default_factory=list)

    def record(self, state: VehicleState) -> None:
        self.rows.append(state.row())


def _segments(path: Path, min_length: float) -> list[Segment]:
    """The path's segments worth driving (longer than ``min_length``)."""
    out = []
    for s in path.segments:
        if len(s.poses) >= 2 and float(np.linalg.norm(np.diff(s.poses[:, :2], axis=0), axis=1).sum()) > min_length:
            out.append(s)
    return out


def _choose(plan: Plan, gear: int | None, keep_gear: bool) -> Path:
    """The path to drive from ``plan``: its selection, or the best candidate keeping ``gear`` (module docstring)."""
    if not keep_gear or gear is None or plan.path is None or not plan.path.segments:
        return plan.path
    if plan.path.segments[0].gear == gear:
        return plan.path
    for c in plan.candidates:
        if c.path is not None and c.path.segments and c.path.segments[0].gear == gear:
            return c.path
    return plan.path


def _parked(scene: Scene, pose: np.ndarray, config: DriveConfig) -> bool:
    """The car's own check: it covers its slot and is aligned with the target pose."""
    heading = abs(float(relative(scene.target.pose, pose)[2]))
    return cover_rate(scene, pose) > config.parked_cover and math.degrees(heading) <= config.parked_heading_deg


class ClosedLoopDriver:
    """Drives scenes with a planner in closed loop (module docstring).

    Args:
        planner: any planner; it is handed the static scene with the car's current pose as start.
        drive: replanning and termination.
        sim: the simulated vehicle.
        velocity: the speed profiles.
        mpc: the tracker.
        yielding: how the car yields to movers.
    """

    def __init__(self, planner: Planner, drive: DriveConfig | None = None, sim: SimConfig | None = None,
                 velocity: VelocityConfig | None = None, mpc: MPCConfig | None = None,
                 yielding: YieldConfig | None = None):
        self.planner = planner
        self.name = planner.name
        self.config = drive or DriveConfig()
        self.sim = sim or SimConfig()
        self.velocity = velocity or VelocityConfig()
        self.mpc = mpc
        self.yielding = yielding or YieldConfig()

    # --- planning
    def _replan(self, run: _Run, static: Scene, why: str, gear: int | None) -> Path | None:
        """Plan from the car's pose; record it; the path to drive or None."""
        state = run.car.state
        plan = self.planner.plan(replace(static, start=state.pose()))
        entry = {"t": round(state.t, 3), "pose": [float(v) for v in state.pose()], "time_ms": float(plan.time_ms),
                 "why": why, "ok": bool(plan.ok and plan.path is not None)}
        if not entry["ok"]:
            entry["error"] = plan.error or "no path"
        run.replans.append(entry)
        if not entry["ok"]:
            return None
        path = _choose(plan, gear, self.config.keep_gear)
        kept = [{"score": float(c.score), **c.path.to_dict()} for c in plan.candidates[:self.config.candidates_kept]
                if c.path is not None]
        run.plans.append({"t": entry["t"], "path": path.to_dict(), "candidates": kept})
        return path

    # --- one segment
    def _drive_segment(self, run: _Run, segment: Segment, world: ExactCollisionChecker, yielder: Yielder | None,
                       scene: Scene) -> str:
        """Drive one gear segment from standstill: ``"done"``, ``"drift"``, ``"collision"`` or ``"timeout"``."""
        c = self.config
        car = run.car
        vehicle = scene.vehicle
        ref = SegmentReference(segment.poses, segment.gear)
        profile = plan_velocity(ref, vehicle.wheelbase, self.velocity)
        car.shift(segment.gear)
        tracker = SegmentTracker(vehicle, self.sim, self.mpc)
        tracker.start(ref, profile, car.state)
        if yielder is not None:
            yielder.new_segment()
        stop_at, steps = None, 0
        max_heading = math.radians(c.drift_heading_deg)
        while True:
            state = _predicted(car)
            if tracker.finished(car.state) and tracker.finished(state):
                return "done"
            if car.state.t >= c.time_limit:
                return "timeout"
            cmd, stop_at = command(tracker, state, yielder, steps, stop_at, profile)
            steps += 1
            now = car.step(cmd.accel, cmd.steer)
            run.record(now)
            if self._hits(world, scene, now):
                return "collision"
            if cmd.mode == "track" and (abs(cmd.lateral) > c.drift_distance or abs(cmd.heading) > max_heading):
                self._brake(run, world, scene)
                return "collision" if self._hits(world, scene, car.state) else "drift"

    def _brake(self, run: _Run, world: ExactCollisionChecker, scene: Scene) -> None:
        """Brake to a standstill with the wheels held."""
        car = run.car
        while not car.state.standstill and car.state.t < self.config.time_limit:
            g = 1.0 if car.state.gear > 0 else -1.0
            now = car.step(-g * self.sim.max_accel, car.state.steer)
            run.record(now)
            if self._hits(world, scene, now):
                return

    @staticmethod
    def _hits(world: ExactCollisionChecker, scene: Scene, state: VehicleState) -> bool:
        """Whether the footprint at ``state`` touches an obstacle or a mover at its time."""
        pose = state.pose()
        if world.obstacles and bool(world.collides(pose[None])[0]):
            return True
        movers = getattr(scene, "movers", [])
        if not movers:
            return False
        car = shapely.Polygon(scene.vehicle.footprint(pose[None])[0])
        for m in movers:
            poly = m.polygon_at(state.t)
            if poly is not None and car.intersects(shapely.Polygon(poly)):
                return True
        return False

    # --- a drive
    def drive(self, scene: Scene) -> Drive:
        """One scene's drive from its start, at rest, to parked or a failure (module docstring)."""
        c = self.config
        static = replace(scene, movers=[]) if getattr(scene, "movers", None) else scene
        world = ExactCollisionChecker(scene)
        movers = list(getattr(scene, "movers", []))
        yielder = Yielder(movers, scene.vehicle, self.yielding) if movers else None
        run = _Run(car=VehicleSimulator(VehicleState.at_rest(np.asarray(scene.start, dtype=float)), scene.vehicle,
                                        self.sim))
        run.record(run.car.state)
        path = self._replan(run, static, "start", None)
        if path is None:
            return self._result(scene, run, "no_plan")
        queue = _segments(path, c.min_segment)
        short = 0
        reason = None
        while reason is None:
            if not queue:
                if _parked(scene, run.car.state.pose(), c):
                    reason = "parked"
                    break
                short += 1
                if short > c.stop_short_attempts or len(run.replans) >= c.max_plans:
                    reason = "stopped_short"
                    break
                path = self._replan(run, static, "stopped_short", None)
                queue = _segments(path, c.min_segment) if path is not None else []
                if not queue:
                    reason = "stopped_short"
                continue
            outcome = self._drive_segment(run, queue.pop(0), world, yielder, scene)
            if outcome in ("collision", "timeout"):
                reason = outcome
            elif len(run.replans) >= c.max_plans:
                continue  # no more plans: drive the rest of this one
            elif outcome == "drift":
                path = self._replan(run, static, "drift", None)
                if path is not None:
                    queue = _segments(path, c.min_segment)
            elif queue and c.replan_at_gear_shift:
                path = self._replan(run, static, "gear_shift", queue[0].gear)
                if path is not None:
                    queue = _segments(path, c.min_segment)
        return self._result(scene, run, reason, yielder)

    def _result(self, scene: Scene, run: _Run, reason: str, yielder: Yielder | None = None) -> Drive:
        first = run.replans[0] if run.replans else {}
        events = sorted(run.events + (list(yielder.events) if yielder is not None else []), key=lambda e: e["t"])
        return Drive(scene_id=scene.id, ok=reason == "parked", reason=reason, dt=self.sim.dt,
                     trajectory=np.asarray(run.rows, dtype=float), replans=run.replans, events=events,
                     plans=run.plans, error=None if reason != "no_plan" else first.get("error"))


def drive_scenes(driver: ClosedLoopDriver, scenes: Sequence[Scene], workers: int = 1,
                 done: Callable[[Drive], None] | None = None) -> Iterator[Drive]:
    """The drives of ``scenes`` in their order, one process per worker (``spawn``, one torch thread each).

    ``done`` is called with each drive as it finishes (in order), e.g. to save progress.
    """
    if workers > 1 and len(scenes) > 1:
        from multipark.planner.run import _init_worker

        ctx = mp.get_context("spawn")
        with ctx.Pool(min(workers, len(scenes)), initializer=_init_worker, initargs=(1,)) as pool:
            for d in pool.imap(driver.drive, scenes, chunksize=1):
                if done is not None:
                    done(d)
                yield d
    else:
        for scene in scenes:
            d = driver.drive(scene)
            if done is not None:
                done(d)
            yield d
