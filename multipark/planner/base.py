"""The planner interface every planner implements (DESIGN.md §7, navsim-style).

A planner turns a scene — what the car knows when it starts planning — into a
:class:`~multipark.plan.Plan` in the world frame. The expert, MultiPark and every baseline
implement it, and the CLI verbs (``expert``, ``plan``, ``demo``), the benchmark and the
closed-loop simulator all drive a planner through :func:`multipark.planner.run.plan_scenes`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from multipark.plan import Plan
from multipark.scenes.model import Scene


@runtime_checkable
class Planner(Protocol):
    """``name`` (written into plan files) and ``plan(scene) -> Plan``.

    ``plan`` never raises for a scene it cannot plan: the plan is then ``ok=False`` with an
    ``error`` reason. A planner may also offer ``plan_many(scenes) -> list[Plan]`` (one call for
    several scenes, e.g. one batched network call); :func:`~multipark.planner.run.plan_scenes`
    uses it where present.
    """

    name: str

    def plan(self, scene: Scene) -> Plan:
        """One scene's plan (world frame), with ``time_ms`` the planning time of this scene."""
        ...
