"""The privileged expert planner: several distinct, checked parking paths per scene.

``ExpertPlanner.plan(scene)`` first solves the scene's own target pose with the reference
(first) cost profile — falling back to planning at ``R_min`` itself and to the goal variants
when that finds nothing — and then, within a share of expansions proportional to that first
solve, plans further combinations: the target leaving the start in the other gear
(forward-first vs backward-first), the goal variants and the other cost profiles (until a few
of them in a row run out of expansions: where searches are that slow, the first solution is
what the scene gets). Every path is smoothed and must pass the exact collision check and the
kinematic validity checks before it is kept; kept paths differ pairwise by at least
``min_distance`` (:mod:`~multipark.expert.diversity`). The selected path is the cheapest, under
the reference profile, of those that end at the scene's target pose (any kept path when none
does); the others are the plan's candidates, best first, scored ``best cost / cost``.

The budget of one ``plan`` call is ``max_expansions`` search-node expansions, all searches
together (a connection attempt is charged as ``SearchConfig.shot_cost`` expansions, see
:mod:`~multipark.expert.hybrid_astar`), so the same scene gets the same plan however busy the
machine is: datasets are reproducible, byte for byte on one machine (another CPU or library
version may round differently). The default, 6000, is spent in 3 to 4 s on one core of a Xeon
where a scene has no solution; on the tuning set (``generate_scenes(..., 20, seed=2024)``
per difficulty and slot type) the first solution of every solved scene took under 1,700, and
the further ones get about as many alternatives as the former time shares gave. Wall time is
only a safety cap (``time_limit``): when it fires, the plan says so
(``extra["expert"]["time_capped"]``, and the ``error`` of a plan that found nothing), and only
then can the result depend on the machine.
"""

from __future__ import annotations

import dataclasses
import numbers
import time
from dataclasses import dataclass, field

import numpy as np
from shapely.errors import ShapelyError

from multipark.checks.pose_in_scene import pose_problem
from multipark.collision.exact import ExactCollisionChecker
from multipark.collision.grid import GridCollisionChecker
from multipark.expert.costs import DEFAULT_PROFILES, CostProfile
from multipark.expert.diversity import is_distinct
from multipark.expert.goals import GoalVariant, goal_variants
from multipark.expert.hybrid_astar import HybridAStar, SearchConfig, SearchResult
from multipark.expert.refine import PathRefiner
from multipark.expert.smoothing import SmoothingConfig
from multipark.io.errors import InputError
from multipark.plan import Candidate, Path, Plan
from multipark.scenes.model import Scene


@dataclass(frozen=True)
class ExpertConfig:
    """Everything the expert planner can be told."""

    max_expansions: int = 6000  # budget of one plan() call: search expansions, all searches together
    time_limit: float = 30.0  # safety cap on the wall time of one plan() call [s]; reported when it fires
    profiles: tuple[CostProfile, ...] = DEFAULT_PROFILES  # the first one is the reference
    search: SearchConfig = SearchConfig()
    smoothing: SmoothingConfig = SmoothingConfig()
    smooth: bool = True  # smooth the gear segments (raw arcs otherwise)
    goal_shift: float = 0.3  # forward/backward goal variants along the parked heading [m]
    head_in: bool = True  # nose-in goal variant for perpendicular slots
    max_solutions: int = 6  # most kept paths (selected + candidates)
    min_distance: float = 0.3  # least mean pose distance between kept paths [m]
    extra_factor: float = 0.75  # further solutions may take this multiple of the first solve's expansions ...
    extra_min: int = 250  # ... but at least this many ...
    extra_max: int = 750  # ... and at most this many (always within max_expansions)
    extra_job_min: int = 50  # one further search gets half the expansions left for them, at least this many
    extra_max_spent: int = 3  # further searches stop after this many in a row spent their expansions


@dataclass
class _Solution:
    goal: GoalVariant
    profile: CostProfile
    path: Path
    cost: float  # under the reference profile
    result: SearchResult
    smoothed: int


@dataclass
class _Run:
    """Book-keeping of one plan() call."""

    t0: float
    deadline: float  # the safety cap, a time.perf_counter() value
    searches: int = 0
    expansions: int = 0  # nodes expanded
    used: int = 0  # budget used (expansions, shots charged as SearchConfig.shot_cost)
    time_capped: bool = False  # the safety cap fired
    log: list[dict] = field(default_factory=list)  # one entry per search

    def out_of_time(self) -> bool:
        """Whether the safety cap has fired (remembered once it has)."""
        if not self.time_capped and time.perf_counter() >= self.deadline:
            self.time_capped = True
        return self.time_capped


class ExpertPlanner:
    """Hybrid A* expert with smoothing, goal variants and cost profiles (module docstring)."""

    name = "expert"

    def __init__(self, time_limit: float | None = None, profiles: tuple[CostProfile, ...] | None = None,
                 config: ExpertConfig | None = None, max_expansions: int | None = None):
        """
        Args:
            time_limit: safety cap on the wall time of one ``plan`` call [s]; overrides
                ``config.time_limit`` (30 s). The budget proper is ``max_expansions``.
            profiles: cost profiles, the reference first; override ``config.profiles``.
            config: all other settings.
            max_expansions: the budget of one ``plan`` call in search expansions, all searches
                together (module docstring); overrides ``config.max_expansions`` (6000).
        """
        config = config if config is not None else ExpertConfig()
        if time_limit is not None:
            config = dataclasses.replace(config, time_limit=float(time_limit))
        if max_expansions is not None:
            config = dataclasses.replace(config, max_expansions=max_expansions)
        if profiles is not None:
            if not profiles:
                raise ValueError("at least one cost profile is needed")
            config = dataclasses.replace(config, profiles=tuple(profiles))
        if not config.time_limit > 0:
            raise ValueError(f"time limit must be positive, got {config.time_limit}")
        if isinstance(config.max_expansions, bool) or not isinstance(config.max_expansions, numbers.Integral) or \
                config.max_expansions <= 0:
            raise ValueError(f"max_expansions must be a positive whole number, got {config.max_expansions!r}")
        self.config = config

    # ------------------------------------------------------------------ entry point
    def plan(self, scene: Scene) -> Plan:
        """Plan ``scene``: a :class:`~multipark.plan.Plan` in the world frame.

        Never raises for a bad or unsolvable scene: the plan is then ``ok=False`` with an
        ``error`` reason (start or target in collision or off the scene, no path within the
        budget, the time cap). ``extra["expert"]`` tells the budget and how much of it was used,
        the node expansions and searches, whether the time cap fired, and one entry per search
        (its wall time ``time_s`` is the only timing in it, besides the plan's ``time_ms``).
        """
        t0 = time.perf_counter()
        run = _Run(t0, t0 + self.config.time_limit)
        try:
            error = self._scene_error(scene)
            solutions: list[_Solution] = []
            if error is None:
                solutions, error = self._solve(scene, run)
        except (InputError, ShapelyError) as e:  # malformed geometry in a hand-made scene
            solutions, error = [], f"bad scene: {e}"
        ms = (time.perf_counter() - t0) * 1e3
        info = {"budget": self.config.max_expansions, "used": run.used, "expansions": run.expansions,
                "searches": run.searches,
                "time_capped": run.time_capped, "log": run.log}
        if not solutions:
            return Plan(scene_id=scene.id, ok=False, time_ms=ms, error=error or "no path found",
                        extra={"expert": info})
        best = self._select(solutions)
        ordered = [best] + sorted((s for s in solutions if s is not best), key=lambda s: s.cost)
        ref = min(s.cost for s in solutions)
        info["paths"] = [{"goal": s.goal.name, "profile": s.profile.name, "cost": round(s.cost, 3),
                          "smoothed_segments": s.smoothed} for s in ordered]
        return Plan(scene_id=scene.id, ok=True, time_ms=ms, path=best.path,
                    candidates=[Candidate(score=ref / max(s.cost, 1e-9), path=s.path) for s in ordered[1:]],
                    extra={"expert": info})

    # ------------------------------------------------------------------ steps
    @staticmethod
    def _scene_error(scene: Scene) -> str | None:
        """Why ``scene`` cannot be planned at all, or ``None``."""
        for name, pose in (("start", scene.start), ("target", scene.target.pose)):
            why = pose_problem(pose, scene.bounds, scene.vehicle, name)
            if why is not None:
                return why
        return None

    def _solve(self, scene: Scene, run: _Run) -> tuple[list[_Solution], str | None]:
        cfg = self.config
        exact = ExactCollisionChecker(scene)
        if exact.collides(np.asarray(scene.start, dtype=float)[None])[0]:
            return [], "start pose collides with an obstacle"
        if exact.collides(np.asarray(scene.target.pose, dtype=float)[None])[0]:
            return [], "target pose collides with an obstacle"
        checker = GridCollisionChecker(scene, resolution=0.1, tolerance=0.0)
        goals = goal_variants(scene, exact, cfg.goal_shift, cfg.head_in)
        searches = {cfg.search.radius_factor: HybridAStar(scene, checker, cfg.search)}
        refiner = PathRefiner(scene, checker, exact, cfg.smoothing, cfg.smooth)
        ref = cfg.profiles[0]

        def attempt(goal: GoalVariant, profile: CostProfile, budget: int,
                    radius_factor: float = cfg.search.radius_factor,
                    first_gear: int | None = None) -> tuple[_Solution | None, str]:
            if radius_factor not in searches:
                searches[radius_factor] = HybridAStar(
                    scene, checker, dataclasses.replace(cfg.search, radius_factor=radius_factor))
            res = searches[radius_factor].search(scene.start, goal.pose, profile, budget, first_gear, run.deadline)
            run.searches += 1
            run.expansions += res.expansions
            run.used += res.used
            run.time_capped |= res.reason == "time-out"
            run.log.append({"goal": goal.name, "profile": profile.name, "radius_factor": radius_factor,
                            "first_gear": first_gear, "budget": budget, "ok": res.ok, "reason": res.reason,
                            "from_exit": res.from_exit, "from_turn": res.from_turn,
                            "expansions": res.expansions, "shots": res.shots,
                            "used": res.used, "time_s": round(res.time_s, 4)})
            if not res.ok:
                return None, res.reason
            refined = refiner.refine(res.pieces, goal.pose)
            if refined is None:
                return None, "path failed the final checks"
            return _Solution(goal, profile, refined.path, ref.pieces_cost(res.pieces, 1.0 / searches[
                radius_factor].radius), res, refined.smoothed), ""

        # the first solution: the target, then fallbacks while expansions are left
        first: _Solution | None = None
        reasons = []
        fallbacks = [(goals[0], cfg.search.radius_factor)]
        fallbacks += [(goals[0], 1.0)] if cfg.search.radius_factor != 1.0 else []
        fallbacks += [(g, cfg.search.radius_factor) for g in goals[1:]]
        for goal, rf in fallbacks:
            left = cfg.max_expansions - run.used
            if left <= 0 or run.out_of_time():
                break
            first, why = attempt(goal, ref, left, rf)
            if first is not None:
                break
            reasons.append(f"{goal.name}: {why}")
            if why in ("expansion limit", "time-out"):
                break
        if first is None:
            if run.time_capped:
                head = f"time limit of {cfg.time_limit:g} s reached"
            elif any(r.endswith("expansion limit") for r in reasons):
                head = f"no path within {cfg.max_expansions} expansions"
            else:
                head = "no path found"
            return [], f"{head} ({'; '.join(reasons)})" if reasons else head
        solutions = [first]
        # further distinct solutions, within a share of expansions proportional to the first solve
        share = min(max(cfg.extra_min, int(cfg.extra_factor * run.used)), cfg.extra_max,
                    cfg.max_expansions - run.used)
        until = run.used + share
        spent = 0
        for goal, profile, gear in self._extra_jobs(goals, first):
            left = until - run.used
            if len(solutions) >= cfg.max_solutions or left <= 0 or spent >= cfg.extra_max_spent or \
                    run.out_of_time():
                break
            job = min(left, max(cfg.extra_job_min, left // 2))  # no job takes it all
            sol, why = attempt(goal, profile, job, first_gear=gear)
            spent = spent + 1 if why in ("expansion limit", "time-out") else 0
            if sol is not None and is_distinct(sol.path, [s.path for s in solutions], cfg.min_distance):
                solutions.append(sol)
        return solutions, None

    def _extra_jobs(self, goals: list[GoalVariant],
                    first: _Solution) -> list[tuple[GoalVariant, CostProfile, int | None]]:
        """The (goal, profile, first gear) combinations tried after the first solution, most distinct first.

        First the target leaving the start in the other gear (the other chain of the paper's
        forward-first / backward-first decoding), then, alternately, a new goal variant with
        the reference profile and the target with a new profile.
        """
        profiles = self.config.profiles
        other_gear = -1 if first.path.segments[0].gear > 0 else 1
        jobs: list[tuple[GoalVariant, CostProfile, int | None]] = [(first.goal, profiles[0], other_gear)]
        others = [g for g in goals if g is not first.goal]
        rest = [p for p in profiles if p is not first.profile]
        for k in range(max(len(others), len(rest))):
            if k < len(others):
                jobs.append((others[k], profiles[0], None))
            if k < len(rest):
                jobs.append((first.goal, rest[k], None))
        jobs += [(g, p, None) for g in others for p in rest]
        return jobs

    @staticmethod
    def _select(solutions: list[_Solution]) -> _Solution:
        """The cheapest solution ending at the target pose itself (the cheapest of all if none does)."""
        at_target = [s for s in solutions if s.goal.name == "target"]
        return min(at_target or solutions, key=lambda s: s.cost)


def plan_scene(scene: Scene, **options) -> Plan:
    """Plan one scene with a fresh :class:`ExpertPlanner` (a top-level function for process pools).

    Args:
        scene: the scene.
        **options: ``max_expansions``, ``time_limit``, ``profiles`` and/or ``config`` for
            :class:`ExpertPlanner`.
    """
    return ExpertPlanner(**options).plan(scene)
