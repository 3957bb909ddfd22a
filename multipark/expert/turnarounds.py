"""K-turns from a start that faces away from the parked heading: extra roots for the start tree.

A car in a narrow aisle that faces the wrong way for its slot — a parallel slot is parked along
the aisle, so the car must drive the other way — turns round the way a driver does: at full
lock forward until the nose nears the cars across (swinging into an empty slot where there is
one), then at the opposite lock backward until the tail nears the other side, and so on, every
move turning the car further the same way, until it faces the parked heading. A start-rooted
search finds such a K-turn only slowly: each move is a full-lock move to the clearance limit,
and neither the Reeds–Shepp nor the grid heuristic sees that the aisle is too narrow to turn in.
Computed directly, a K-turn costs a few clearance queries.

:func:`turnarounds` drives them greedily from the start, after an optional straight run along
the aisle (so that the turn can use an empty slot ahead or behind), for both turning sides and
both first gears, keeping the largest clearance that turns round. A manoeuvre is a list of
pieces in driving order from the start; the search adds it to its start tree
(:meth:`~multipark.expert.search_tree.SearchTree.add_lead`) and connects its end to the goal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multipark.expert.clearance import ClearanceQuery
from multipark.expert.pieces import Piece
from multipark.geometry.integrate import exact_arc
from multipark.geometry.se2 import wrap_angle
from multipark.vehicle import Vehicle


@dataclass(frozen=True)
class TurnConfig:
    """When and how the K-turns are driven."""

    min_away: float = np.deg2rad(120.0)  # the start faces away when its heading is this far off the goal's
    done: float = np.deg2rad(12.0)  # a K-turn is done within this of the goal heading [rad]
    clearances: tuple[float, ...] = (0.1, 0.05)  # footprint clearance of every pose, most first [m]
    runs: tuple[float, ...] = (0.0, 2.0, -2.0, 4.0, -4.0, 6.0, -6.0, 8.0, -8.0, 10.0, -10.0, 12.0, -12.0)  # straight run before the turn [m]
    spacing: float = 0.1  # collision samples along a move [m]
    max_moves: int = 9  # turning moves of one K-turn at most
    min_move: float = 0.3  # a turning move shorter than this: the car is stuck there [m]
    max_move: float = 8.0  # longest turning move [m]
    max_turns: int = 12  # K-turns kept at most, fewest moves first


@dataclass(frozen=True)
class TurnManoeuvre:
    """One K-turn, as driven from the start."""

    pieces: list[Piece]  # driving order from the start; the first may be the straight run
    side: int  # +1 turns left (counter-clockwise), -1 right
    clearance: float  # clearance every pose keeps [m]

    @property
    def moves(self) -> int:
        """Gear segments of the K-turn."""
        return 1 + sum((a[0] > 0) != (b[0] > 0) for a, b in zip(self.pieces, self.pieces[1:]))


def faces_away(start, goal, config: TurnConfig = TurnConfig()) -> bool:
    """Whether the start heading is at least ``config.min_away`` off the goal heading."""
    return abs(float(wrap_angle(np.asarray(start, dtype=float)[2] - np.asarray(goal, dtype=float)[2]))) >= \
        config.min_away


def _samples(pose: np.ndarray, d: int, kappa: float, length: float, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    n = max(int(np.ceil(length / spacing - 1e-9)), 1)
    s = np.arange(1, n + 1) * (length / n)
    return s, exact_arc(np.broadcast_to(pose, (n, 3)), d * s, np.full(n, kappa))


def _free_length(checker: ClearanceQuery, pose: np.ndarray, d: int, kappa: float, length: float,
                 clearance: float, spacing: float) -> float:
    """How far the move is free from ``pose`` (its samples keep ``clearance``), at most ``length``."""
    if length <= 0.0:
        return 0.0
    s, poses = _samples(pose, d, kappa, length, spacing)
    blocked = checker.clearance(poses) < clearance
    k = int(blocked.argmax()) if blocked.any() else len(s)
    return float(s[k - 1]) if k > 0 else 0.0


def _run(checker: ClearanceQuery, kappa_max: float, start: np.ndarray, goal_yaw: float, run: float, align: bool,
         clearance: float, c: TurnConfig) -> list[Piece] | None:
    """The drive along the aisle before the turn: ``run`` metres (signed), straight or first aligned.

    Aligned, the car first turns (at full lock, in the run's gear) to the aisle axis — the goal
    heading turned round — and then drives straight; the pieces, or ``None`` where not free.
    """
    d = 1 if run > 0 else -1
    pieces: list[Piece] = []
    pose = start.copy()
    if align:
        off = float(wrap_angle(goal_yaw + np.pi - pose[2]))  # heading change that aligns with the aisle
        kappa = kappa_max * (1.0 if off * d > 0 else -1.0)
        length = abs(off) / kappa_max
        if length < c.min_move:
            return None  # aligned already: the straight run is the same
        if _free_length(checker, pose, d, kappa, length, clearance, c.spacing) < length - 1e-9:
            return None
        pieces.append((float(d * length), float(kappa)))
        pose = exact_arc(pose, d * length, kappa)
    rest = abs(run) - (abs(pieces[0][0]) if pieces else 0.0)
    if rest > 0.0:
        if _free_length(checker, pose, d, 0.0, rest, clearance, c.spacing) < rest - 1e-9:
            return None
        pieces.append((float(d * rest), 0.0))
    return pieces


def _drive(checker: ClearanceQuery, kappa_max: float, start: np.ndarray, goal_yaw: float, run: float,
           align: bool, side: int, first: int, clearance: float, c: TurnConfig) -> list[Piece] | None:
    """One greedy K-turn: the run, then full-lock moves alternating gears from ``first``."""
    pieces: list[Piece] = []
    if run != 0.0:
        lead = _run(checker, kappa_max, start, goal_yaw, run, align, clearance, c)
        if lead is None:
            return None
        pieces += lead
    elif align:
        return None
    pose = start.copy()
    for length, kappa in pieces:
        pose = exact_arc(pose, length, kappa)
    d = first
    for _ in range(c.max_moves):
        kappa = side * d * kappa_max  # forward left / backward right lock both turn the car the same way
        left = float((side * (goal_yaw - pose[2])) % (2.0 * np.pi))  # turn still to go, this way round
        cap = min(c.max_move, left / kappa_max)
        length = _free_length(checker, pose, d, kappa, cap, clearance, c.spacing)
        if length < c.min_move:
            return None
        pieces.append((float(d * length), float(kappa)))
        pose = exact_arc(pose, d * length, kappa)
        if abs(float(wrap_angle(pose[2] - goal_yaw))) <= c.done:
            return pieces
        d = -d
    return None


def turnarounds(checker: ClearanceQuery, vehicle: Vehicle, start, goal,
                config: TurnConfig = TurnConfig()) -> list[TurnManoeuvre]:
    """The greedy K-turns that bring ``start`` round to the heading of ``goal``, fewest moves first.

    None unless the start faces away (:func:`faces_away`). Per turning side, the straight runs
    and first gears are driven with the largest clearance first; the next smaller one only
    where none turns round.

    Args:
        checker: the scene's clearance query.
        vehicle: its full-lock curvature.
        start: ``(3,)`` start rear-axle pose.
        goal: ``(3,)`` parked pose (only its heading is used).
        config: when, how and how many.

    Returns:
        Distinct K-turns, fewest moves first, at most ``config.max_turns``.
    """
    start = np.asarray(start, dtype=float)
    goal_yaw = float(np.asarray(goal, dtype=float)[2])
    if not faces_away(start, goal, config):
        return []
    found: list[TurnManoeuvre] = []
    for side in (1, -1):
        for clearance in config.clearances:
            new = [TurnManoeuvre(p, side, clearance) for run in config.runs for align in (False, True)
                   for first in (1, -1)
                   if (p := _drive(checker, vehicle.max_curvature, start, goal_yaw, run, align, side, first,
                                   clearance, config)) is not None]
            found += new
            if new:
                break
    found.sort(key=lambda m: (m.moves, sum(abs(p[0]) for p in m.pieces)))
    return found[: config.max_turns]
