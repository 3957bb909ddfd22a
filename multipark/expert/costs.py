"""Cost profiles of the expert search: what makes one parking path better than another.

All costs are in metres of forward driving: a profile weighs reverse driving, gear shifts,
steering and steering changes against plain length. Different profiles give different,
equally plausible expert solutions (multimodal data).
"""

from __future__ import annotations

from dataclasses import dataclass

from multipark.expert.pieces import Piece


@dataclass(frozen=True)
class CostProfile:
    """Weights of the path cost.

    ``cost = Σ (w_gear + steer·|κ|/κ_max)·|Δs| + steer_change·Σ |Δκ|/κ_max + gear_switch·shifts``
    with ``w_gear`` 1 forward and ``reverse_weight`` backward; ``κ_max`` is the search's
    full-steering curvature.
    """

    name: str = "balanced"
    reverse_weight: float = 1.5  # cost per metre driven backward (forward costs 1)
    gear_switch: float = 4.0  # cost per gear shift [m]
    steer: float = 0.3  # cost per metre driven at full steering, linear in |κ| / κ_max [m/m]
    steer_change: float = 0.5  # cost per full-lock (κ_max) change of curvature between pieces [m]
    heuristic_weight: float = 1.6  # weighted A*: f = g + w·h (w > 1 trades optimality for speed)

    def step_cost(self, length: float, kappa: float, kappa_max: float) -> float:
        """Cost of driving one piece of signed ``length`` at curvature ``kappa``."""
        a = abs(length)
        w = self.reverse_weight if length < 0 else 1.0
        return a * (w + self.steer * abs(kappa) / kappa_max)

    def joint_cost(self, prev: Piece | None, nxt: Piece | None, kappa_max: float) -> float:
        """Cost of going from piece ``prev`` to piece ``nxt`` (gear shift or steering change)."""
        if prev is None or nxt is None:
            return 0.0
        if (prev[0] > 0) != (nxt[0] > 0):
            return self.gear_switch
        return self.steer_change * abs(nxt[1] - prev[1]) / kappa_max

    def pieces_cost(self, pieces: list[Piece], kappa_max: float) -> float:
        """Total cost of a path given as pieces in driving order."""
        total = 0.0
        prev: Piece | None = None
        for p in pieces:
            total += self.step_cost(p[0], p[1], kappa_max) + self.joint_cost(prev, p, kappa_max)
            prev = p
        return total


BALANCED = CostProfile("balanced")
FEWEST_SHIFTS = CostProfile("fewest_shifts", reverse_weight=1.6, gear_switch=12.0, steer=0.3, steer_change=0.5)
SHORTEST = CostProfile("shortest", reverse_weight=1.15, gear_switch=1.5, steer=0.05, steer_change=0.1)
GENTLE = CostProfile("gentle", reverse_weight=1.5, gear_switch=4.0, steer=1.0, steer_change=2.0)

DEFAULT_PROFILES: tuple[CostProfile, ...] = (BALANCED, FEWEST_SHIFTS, SHORTEST, GENTLE)
"""The profiles the expert planner runs, the first one being the reference for scores."""
