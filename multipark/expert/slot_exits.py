"""Back-and-forth exit manoeuvres out of a tight parallel slot: extra roots for the goal tree.

A car leaves a parallel slot that is shorter than a one-move entry needs the classical way:
back up to the car behind, then, at full lock toward the aisle, forward until the car in front
is close, back at the opposite lock until the car behind is close, and so on, until a forward
move at full lock clears the front obstacle and swings out into the aisle. Driven the other way
round this is the classical multi-move parallel entry: approach, reverse in at full lock, and
shuffle until straight. A goal-rooted search finds these moves only slowly, since each one is a
full-lock move to the clearance limit and the heuristic does not see the slot's ends; computed
directly they cost a few clearance queries.

:func:`exit_manoeuvres` drives such exits from the goal, greedily: each move as long as the
footprint keeps a clearance, every move turning the car further toward the aisle — the moves in
the *exit gear* at full lock, those against it at full or half lock, the first one possibly
straight. An exit is done once a move in the exit gear brings the leading curb-side corner of
the footprint past the slot's aisle edge; that move then goes on a little where it is free.
Both aisle sides are tried, and an exit toward a curb or a wall gets stuck at once and is
dropped; the exits leave front first (the parking path reverses in), and rear first (it drives
in nose first) only where no front-first exit gets out. The largest clearance that gets out is used: a roomy slot gets roomy moves.

A manoeuvre is a list of pieces in the exit's driving order, starting at the goal; the search
turns it round (:meth:`~multipark.expert.search_tree.SearchTree.add_exit`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multipark.expert.clearance import ClearanceQuery
from multipark.expert.pieces import Piece
from multipark.geometry.integrate import exact_arc
from multipark.geometry.se2 import relative
from multipark.vehicle import Vehicle


@dataclass(frozen=True)
class ExitConfig:
    """How the exit manoeuvres are driven."""

    clearances: tuple[float, ...] = (0.1, 0.05, 0.02)  # footprint clearance of every pose, most first [m]
    gears: tuple[int, ...] = (1, -1)  # exit gears in order; a later one only when no earlier one gets out
    back_locks: tuple[float, ...] = (1.0, 0.5)  # curvature of the moves against the exit gear, × full lock
    spacing: float = 0.05  # collision samples along a move [m]
    max_moves: int = 12  # moves of one exit at most (the last one leaves the slot)
    min_move: float = 0.05  # a move shorter than this: the car is stuck, the exit is dropped [m]
    max_move: float = 1.5  # longest move inside the slot [m] (a car backs up no further than it needs)
    exit_length: float = 6.0  # longest leaving move [m]
    max_turn: float = 0.5 * np.pi  # the car never turns further than this from the goal heading [rad]
    out_margin: float = 0.1  # the leading curb-side corner is out this far past the slot's aisle edge [m]
    follow: float = 1.5  # the leaving move goes on this far past that point where it is free [m]
    branch_spacing: float = 0.25  # along the leaving move past that point, where to try straightening [m]
    aisle_clearance: float = 0.1  # clearance of the moves in the aisle (straightening, straight on) [m]
    straight: float = 3.0  # the straight drive on along the aisle after straightening, at most [m]


@dataclass(frozen=True)
class ExitManoeuvre:
    """One exit out of the slot, as driven from the goal."""

    pieces: list[Piece]  # exit driving order, from the goal, until the car is out of the slot
    tail: list[Piece]  # then on into the aisle: straightening back to the goal heading and on, where free
    gear: int  # exit gear: +1 leaves front first (the parking path reverses in), -1 rear first
    side: int  # +1 the aisle is left of the goal heading, -1 right
    clearance: float  # clearance the moves in the slot keep [m]

    @property
    def moves(self) -> int:
        """Gear segments of the exit."""
        return len(self.pieces)


class _Exiter:
    """Drives greedy exits from one goal pose (the state shared by the variants)."""

    def __init__(self, checker: ClearanceQuery, vehicle: Vehicle, goal: np.ndarray, slot: np.ndarray,
                 config: ExitConfig):
        self.checker = checker
        self.vehicle = vehicle
        self.goal = goal
        self.kappa_max = vehicle.max_curvature
        self.config = config
        rel = relative(np.broadcast_to(goal, (len(slot), 3)), np.column_stack([slot, np.zeros(len(slot))]))
        self.edges = {1: float(rel[:, 1].max()), -1: float(-rel[:, 1].min())}  # slot edge per aisle side

    def _samples(self, pose: np.ndarray, d: int, kappa: float, length: float) -> tuple[np.ndarray, np.ndarray]:
        c = self.config
        n = max(int(np.ceil(length / c.spacing - 1e-9)), 1)
        s = np.arange(1, n + 1) * (length / n)
        return s, exact_arc(np.broadcast_to(pose, (n, 3)), d * s, np.full(n, kappa))

    def _free_length(self, s: np.ndarray, poses: np.ndarray, clearance: float) -> tuple[float, int]:
        """Free length along the samples and how many samples are free."""
        blocked = self.checker.clearance(poses) < clearance
        k = int(blocked.argmax()) if blocked.any() else len(s)
        return (float(s[k - 1]) if k > 0 else 0.0), k

    def _out_at(self, poses: np.ndarray, gear: int, side: int) -> np.ndarray:
        """Whether the leading curb-side corner of each pose is out of the slot."""
        v = self.vehicle
        lead = (v.wheelbase + v.front_overhang) if gear > 0 else -v.rear_overhang
        corner = np.array([lead, -side * 0.5 * v.width])
        g = self.goal
        rel = relative(np.broadcast_to(g, (len(poses), 3)), poses)
        c, s = np.cos(rel[:, 2]), np.sin(rel[:, 2])
        lateral = rel[:, 1] + s * corner[0] + c * corner[1]
        return side * lateral >= self.edges[side] + self.config.out_margin

    def _into_aisle(self, pose: np.ndarray, gear: int, kappa: float, free: float) -> list[Piece]:
        """From the pose where the car is out: on along the leaving arc, counter-steer back to the goal
        heading and drive straight on, the first straightening (least turned) that is free.

        Where none is, the leaving arc goes on up to ``follow`` (``free``: how far it is free).
        """
        c = self.config
        for at in np.arange(0.0, max(free, 0.0) + 1e-9, c.branch_spacing):
            turn = abs(exact_arc(pose, gear * at, kappa)[2] - self.goal[2])
            if turn < 1e-6:
                break
            start = exact_arc(pose, gear * at, kappa)
            length = turn / self.kappa_max
            s, poses = self._samples(start, gear, -kappa, length)
            if self._free_length(s, poses, c.aisle_clearance)[1] < len(s):
                continue
            tail = [(float(gear * at), float(kappa))] if at > 0 else []
            tail.append((float(gear * length), float(-kappa)))
            s, poses = self._samples(exact_arc(start, gear * length, -kappa), gear, 0.0, c.straight)
            on = self._free_length(s, poses, c.aisle_clearance)[0]
            return tail + ([(float(gear * on), 0.0)] if on >= c.min_move else [])
        on = min(free, c.follow)
        return [(float(gear * on), float(kappa))] if on >= c.min_move else []

    def drive(self, gear: int, side: int, first: str, back_lock: float,
              clearance: float) -> ExitManoeuvre | None:
        """One greedy exit; ``first``: ``"straight"`` (back up straight first), ``"lock"`` or ``"out"``.

        ``"lock"`` starts with a move against the exit gear, ``"out"`` with one in it.
        """
        c = self.config
        pose = self.goal.copy()
        pieces: list[Piece] = []
        d = gear if first == "out" else -gear
        for k in range(c.max_moves):
            leaving = d == gear
            scale = 0.0 if (k == 0 and first == "straight") else (1.0 if leaving else back_lock)
            kappa = side * d * gear * scale * self.kappa_max  # every move turns the car toward the aisle
            cap = c.exit_length if leaving else c.max_move
            if kappa != 0.0:
                cap = min(cap, max(c.max_turn - abs(pose[2] - self.goal[2]), 0.0) / abs(kappa))
            if cap < c.min_move:
                return None
            s, poses = self._samples(pose, d, kappa, cap)
            length, n_free = self._free_length(s, poses, clearance)
            if length < c.min_move:
                return None
            if leaving:
                out = np.flatnonzero(self._out_at(poses[:n_free], gear, side))
                if len(out):
                    at = float(s[out[0]])
                    pieces.append((float(d * at), float(kappa)))
                    tail = self._into_aisle(exact_arc(pose, d * at, kappa), gear, kappa, length - at)
                    return ExitManoeuvre(pieces, tail, gear, side, clearance)
            pieces.append((float(d * length), float(kappa)))
            pose = exact_arc(pose, d * length, kappa)
            d = -d
        return None


def exit_manoeuvres(checker: ClearanceQuery, vehicle: Vehicle, goal, slot,
                    config: ExitConfig = ExitConfig()) -> list[ExitManoeuvre]:
    """The greedy exits out of the slot at ``goal``, fewest moves first (module docstring).

    Per exit gear and aisle side, the variants (first move, back lock) are driven with the
    largest clearance first; the next smaller one is tried only when none of them gets out.
    Rear-first exits (``gear`` -1, a nose-in parking) are tried only when no front-first one
    gets out.

    Args:
        checker: the scene's clearance query.
        vehicle: its geometry and full-lock curvature.
        goal: ``(3,)`` parked rear-axle pose.
        slot: ``(K, 2)`` corners of the slot the goal is parked in.
        config: clearances, sampling and stop rules.

    Returns:
        The distinct exits found, fewest moves first.
    """
    ex = _Exiter(checker, vehicle, np.asarray(goal, dtype=float), np.asarray(slot, dtype=float).reshape(-1, 2),
                 config)
    found: list[ExitManoeuvre] = []
    for gear in config.gears:
        if found:
            break  # rear first only where front first does not get out
        for side in (1, -1):
            for clearance in config.clearances:
                new = [m for first in ("straight", "lock", "out") for lock in config.back_locks
                       if (m := ex.drive(gear, side, first, lock, clearance)) is not None]
                found += [m for i, m in enumerate(new) if all(m.pieces != f.pieces for f in found + new[:i])]
                if new:
                    break
    return sorted(found, key=lambda m: m.moves)
