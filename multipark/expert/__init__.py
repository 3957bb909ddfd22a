"""The privileged expert planner (DESIGN.md §1): Hybrid A* with Reeds–Shepp shots, smoothing,
goal variants and cost profiles — the project's training data and the upper bound of learned
planners.

- :mod:`.reeds_shepp` — vectorised Reeds–Shepp lengths, costs and paths.
- :mod:`.heuristic`, :mod:`.lattice` — grid distance, lattice distance, the combined heuristic.
- :mod:`.hybrid_astar` (with :mod:`.search_tree`, :mod:`.primitives`) — the search.
- :mod:`.smoothing`, :mod:`.refine` — per-segment QP smoothing, resampling, final checks.
- :mod:`.goals`, :mod:`.costs`, :mod:`.diversity` — goal variants, cost profiles, distinctness.
- :mod:`.planner` — :class:`ExpertPlanner` and :func:`plan_scene`.
"""

from multipark.expert.costs import BALANCED, DEFAULT_PROFILES, FEWEST_SHIFTS, GENTLE, SHORTEST, CostProfile
from multipark.expert.hybrid_astar import HybridAStar, SearchConfig, SearchResult
from multipark.expert.planner import ExpertConfig, ExpertPlanner, plan_scene
from multipark.expert.reeds_shepp import rs_cost, rs_length, rs_path, rs_words
from multipark.expert.smoothing import SmoothingConfig

__all__ = [
    "BALANCED", "DEFAULT_PROFILES", "FEWEST_SHIFTS", "GENTLE", "SHORTEST", "CostProfile",
    "HybridAStar", "SearchConfig", "SearchResult",
    "ExpertConfig", "ExpertPlanner", "plan_scene",
    "rs_cost", "rs_length", "rs_path", "rs_words",
    "SmoothingConfig",
]
