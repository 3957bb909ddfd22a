"""The closed loop's vehicle side: a simulated vehicle, segment speed profiles and MPC tracking.

- :mod:`.vehicle_model` — :class:`VehicleState`, :class:`SimConfig`, :class:`BicycleModel` (the
  kinematic bicycle with its actuator limits) and :class:`VehicleSimulator` (gear logic, delay, noise).
- :mod:`.reference` — :class:`SegmentReference`, one gear segment as arcs between its waypoints.
- :mod:`.velocity` — :class:`VelocityConfig`, :func:`plan_velocity` and :class:`VelocityProfile`,
  the jerk-limited rest-to-rest speed profile of a segment.
- :mod:`.mpc` — :class:`MPCConfig`, :class:`SegmentMPC` (the LTV-MPC QP on OSQP) and
  :class:`SegmentTracker` (one segment: align, track, stop).
- :mod:`.tracking` — :func:`drive_path`, a whole multi-segment path, and its :class:`TrackResult`.
"""

from multipark.sim.mpc import Control, MPCConfig, SegmentMPC, SegmentTracker
from multipark.sim.reference import SegmentReference
from multipark.sim.tracking import TrackResult, drive_path
from multipark.sim.vehicle_model import BicycleModel, GearChangeError, SimConfig, VehicleSimulator, VehicleState
from multipark.sim.velocity import VelocityConfig, VelocityProfile, plan_velocity, speed_limits

__all__ = [
    "BicycleModel",
    "Control",
    "GearChangeError",
    "MPCConfig",
    "SegmentMPC",
    "SegmentReference",
    "SegmentTracker",
    "SimConfig",
    "TrackResult",
    "VehicleSimulator",
    "VehicleState",
    "VelocityConfig",
    "VelocityProfile",
    "drive_path",
    "plan_velocity",
    "speed_limits",
]
