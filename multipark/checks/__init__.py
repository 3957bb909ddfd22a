"""Checks of a path and of a parked pose that planners and metrics share.

- :mod:`.path_validity` — :func:`path_problems`, the kinematic validity of a path (start, joints,
  alternating gears, waypoint spacing, curvature, driving direction).
- :mod:`.cover` — :func:`cover_rate`, the share of the footprint inside the target slot.
- :mod:`.pose_in_scene` — :func:`pose_problem`, a start or target pose that is not finite or whose
  footprint leaves the scene's bounds (every planner refuses it the same way).

The metrics (:mod:`multipark.metrics`) score every planner with them, and the expert
(:mod:`multipark.expert`) runs them before it emits a path, so both judge a path the same way.
"""

from multipark.checks.cover import cover_rate
from multipark.checks.path_validity import path_problems
from multipark.checks.pose_in_scene import pose_problem

__all__ = ["cover_rate", "path_problems", "pose_problem"]
