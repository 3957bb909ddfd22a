"""Bidirectional Hybrid A* over (x, y, yaw, gear) with exact-arc primitives and Reeds–Shepp shots.

The main tree grows *backward*, from the goal (parked) pose: the tight part of a parking
manoeuvre is at the slot, and a tree rooted at the exact goal pose explores it with exact
poses (a straight pull-out stays aligned with the slot to the last bit). Reeds–Shepp shots
connect its nodes to the start, which usually sits in the open aisle. When that does not
happen within ``start_tree_after`` expansions (a boxed-in start: across a narrow aisle, nose in
an empty slot) a second tree grows forward from the start, taking ``start_tree_share`` of the
expansions from then on, and the shots connect a node of one tree to the nearest good nodes of
the other. A search told the gear in which to leave the start (``first_gear``) grows the start
tree at once, its root moving in that gear only.

Each expansion applies all primitives (``steer_levels`` curvatures × both gears, arc length
``step``) at once; their poses, sampled every ``check_spacing``, go to one clearance query.
A pose is free with a footprint clearance of at least ``clearance``. A primitive that an
obstacle cuts short is kept up to its last free sample when that is at least ``min_step``.
*Tight* nodes — cut short, or with a clearance under ``tight_clearance``, and a twin of each
root — are where a car shuffles in and out of a slot: there the cells are finer, the
primitives shorter and at full lock (``1/R_min``, not the planning curvature) and the
clearance needed smaller (``tight_min_clearance``), so the tree can make small moves.

In a tight slot of an ``exit_slot_types`` scene (parallel), the goal tree starts with the slot's
multi-move exits (:mod:`~multipark.expert.slot_exits`) as chains of nodes, and the nodes where
they leave the slot shoot to the start before any expansion: the classical back-and-forth
parallel entry, found in milliseconds where the start lies along the aisle. Where they do not
connect, the start tree grows at once and the search is greedier (``exit_heuristic_weight``).

A start that faces away from the parked heading (a parallel slot is parked along the aisle,
and the car drives the other way) must turn round in the aisle first, and neither the grid nor
the Reeds–Shepp heuristic sees that the aisle is too narrow to turn in. Where a short plain
search does not find a path, the search plans, briefly, from the ends of the start's greedy
K-turns (:mod:`~multipark.expert.turnarounds`), and the search proper, where none of those
plans succeeds, has the K-turns in its start tree.

A search's budget is counted in node expansions (both trees together), so that a search gives
the same result however busy the machine is; a connection attempt (the Reeds–Shepp shots from
one node, which take about twice as long as an expansion) is charged ``shot_cost`` expansions,
so that the budget tracks the work where shots dominate it (tight parallel slots, K-turns). A
wall-clock deadline is only a safety cap: a search stops with ``reason == "time-out"`` when it
passes, and otherwise the deadline changes nothing.

Costs come from a :class:`~multipark.expert.costs.CostProfile`; the heuristic is
:class:`~multipark.expert.heuristic.Heuristic` (Reeds–Shepp cost, grid distance, and the
coarse :class:`~multipark.expert.lattice.LatticeDistance`); each tree shoots every few
expansions, every expansion once its heuristic is small.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from multipark.expert.clearance import ClearanceQuery
from multipark.expert.costs import CostProfile
from multipark.expert.heuristic import GridDistance, Heuristic
from multipark.expert.lattice import LatticeDistance
from multipark.expert.pieces import Piece, end_pose, merge_pieces, sample_poses
from multipark.expert.primitives import Primitives
from multipark.expert.reeds_shepp import rs_length, rs_words
from multipark.expert.search_tree import SearchTree
from multipark.expert.slot_exits import ExitConfig, ExitManoeuvre, exit_manoeuvres
from multipark.expert.turnarounds import TurnConfig, TurnManoeuvre, turnarounds
from multipark.geometry.se2 import wrap_angle
from multipark.scenes.model import Scene


@dataclass(frozen=True)
class SearchConfig:
    """Resolution, primitives, clearances and connection schedule of the search."""

    radius_factor: float = 1.1  # plan on this multiple of the vehicle's R_min (curvature headroom)
    xy_resolution: float = 0.4  # side of a state cell [m]
    yaw_bins: int = 72  # heading cells per turn (5 degrees)
    step: float = 0.8  # arc length of one motion primitive [m]
    steer_levels: int = 5  # curvatures evenly spaced over [-κ, κ] (odd, so straight is one)
    check_spacing: float = 0.2  # collision samples along a primitive or a shot [m]
    min_step: float = 0.2  # shortest piece kept when an obstacle cuts a primitive short [m]
    clearance: float = 0.1  # footprint clearance a pose needs [m]
    tight_clearance: float = 0.15  # a node with less clearance than this is tight [m]
    tight_min_clearance: float = 0.02  # clearance a pose reached from a tight node needs [m]
    tight_xy_resolution: float = 0.2  # state cell side of tight nodes [m]
    tight_yaw_bins: int = 120  # heading cells per turn of tight nodes (3 degrees)
    tight_step: float = 0.6  # primitive arc length from tight nodes [m]
    tight_steer_levels: int = 7  # curvatures over [-1/R_min, 1/R_min] from tight nodes (full lock)
    tight_check_spacing: float = 0.1  # collision samples along primitives from tight nodes [m]
    tight_min_step: float = 0.1  # shortest cut-short piece from tight nodes [m]
    shot_tight_end: float = 1.0  # a shot needs only tight_min_clearance this close to a tight end [m]
    analytic_scale: float = 4.0  # a tree shoots every max(1, h / analytic_scale) expansions (h in m)
    analytic_max_interval: int = 10  # ... but at least every this many expansions
    analytic_words: int = 6  # Reeds–Shepp words (over all candidate ends) checked per connection, cheapest first
    coarse_spacing: float = 0.6  # spacing of the batched first collision check of those words [m]
    min_shot_segment: float = 0.3  # a shot may not make a gear segment shorter than this [m]
    connect_candidates: int = 3  # nodes of the other tree each shot tries
    start_tree_after: int = 60  # backward expansions without a connection before the start tree grows
    start_tree_share: float = 0.5  # start-tree expansions per backward expansion after that
    use_lattice: bool = True  # add the lattice distance to the heuristic ...
    start_tree_lattice: bool = True  # ... of the start tree too
    max_expansions: int = 200_000  # budget of one search at most, whatever it is given (see shot_cost)
    shot_cost: int = 2  # a connection attempt (the shots from one node) uses this much budget, an expansion 1
    exit_slot_types: tuple[str, ...] = ("parallel",)  # slot types whose goal tree starts with the slot's exits ...
    exit_max_slack: float = 1.2  # ... where the slot is shorter than the vehicle by less than this [m]
    exits: ExitConfig = ExitConfig()  # how those exit manoeuvres are driven
    max_exits: int = 8  # exits added to the goal tree at most, fewest moves first
    exit_node_spacing: float = 0.5  # nodes along an exit's leaving move [m]
    exit_shots: int = 16  # shots to the start from exit nodes, cheapest first, before the search proper
    exit_start_tree_after: int = 0  # start_tree_after where the goal tree has exits (they stand for the slot part)
    exit_heuristic_weight: float = 2.5  # the profile's heuristic weight is at least this there (greedier)
    turns: TurnConfig | None = TurnConfig()  # K-turns seeding the start tree where the start faces away (None: off)
    turn_node_spacing: float = 0.5  # nodes along a K-turn's last move [m]
    turn_shots: int = 24  # shots from K-turn nodes to the goal tree's nodes out of the slot, cheapest first
    turn_after: int = 300  # where there are K-turns, the plain search has this many expansions first ...
    turn_tries: int = 6  # ... then the K-turns' ends are planned from, before the search proper ...
    turn_expansions: int = 300  # ... each with at most this many (from a good end the search is quick)


@dataclass
class SearchResult:
    """Outcome of one search."""

    ok: bool
    pieces: list[Piece] = field(default_factory=list)  # start → goal, in driving order
    cost: float = float("inf")  # under the search's profile
    expansions: int = 0  # nodes expanded
    shots: int = 0  # connection attempts (Reeds–Shepp shots from one node)
    used: int = 0  # budget used: expansions + shot_cost * shots
    time_s: float = 0.0  # wall time (informative: nothing depends on it)
    reason: str = ""  # why not ok: "no path", "expansion limit" (the budget is spent), "time-out" (the safety cap)
    from_exit: bool = False  # found by a shot from a slot exit before the search proper
    from_turn: bool = False  # found from the end of a K-turn of the start (a start facing away)


def _add_spent(res: SearchResult, other: SearchResult) -> SearchResult:
    """``res`` with the expansions, shots and budget of ``other`` added."""
    res.expansions += other.expansions
    res.shots += other.shots
    res.used += other.used
    return res


class HybridAStar:
    """Hybrid A* for one scene.

    Grid distances and lattices are built on first use and kept, so that searches for several
    goal variants and cost profiles from one start share them.
    """

    def __init__(self, scene: Scene, checker: ClearanceQuery, config: SearchConfig = SearchConfig()):
        """
        Args:
            scene: obstacles, bounds and vehicle.
            checker: the scene's clearance query (e.g. a ``GridCollisionChecker``).
            config: resolution, primitives, clearances.
        """
        self.scene = scene
        self.checker = checker
        self.config = config
        vehicle = scene.vehicle
        self.radius = config.radius_factor * vehicle.min_turning_radius
        self.kappa = 1.0 / self.radius
        c = config
        self._primitives = {
            d: (Primitives.build(d, self.kappa, c.steer_levels, c.step, c.check_spacing, c.min_step, c.clearance),
                Primitives.build(d, vehicle.max_curvature, c.tight_steer_levels, c.tight_step, c.tight_check_spacing,
                                 c.tight_min_step, c.tight_min_clearance))
            for d in (1, -1)
        }
        self._cells = ((c.xy_resolution, c.yaw_bins), (c.tight_xy_resolution, c.tight_yaw_bins))
        self._grids: dict[tuple, GridDistance] = {}
        self._lattices: dict[tuple, LatticeDistance] = {}
        self._exits: dict[tuple, list[ExitManoeuvre]] = {}
        self._turns: dict[tuple, list[TurnManoeuvre]] = {}
        self._shots = 0  # connection attempts so far, all searches

    # ------------------------------------------------------------------ shared pieces
    def grid_to(self, point) -> GridDistance:
        """The grid distance to ``point`` ``(2,)`` (cached)."""
        key = tuple(np.round(np.asarray(point, dtype=float)[:2], 6))
        if key not in self._grids:
            self._grids[key] = GridDistance(self.scene, key)
        return self._grids[key]

    def lattice(self, source, other, to_source: bool) -> LatticeDistance:
        """The lattice cost from (or, ``to_source``, to) ``source`` (cached per source and direction).

        It is aligned to ``other`` of the first request: later searches from the same source
        (goal variants a few decimetres or a half turn off the target) share it.
        """
        key = (tuple(np.round(np.asarray(source, dtype=float), 6)), to_source)
        if key not in self._lattices:
            self._lattices[key] = LatticeDistance(self.checker, source, np.asarray(other)[None, :2],
                                                  self.scene.bounds, self.radius, to_source=to_source,
                                                  align=np.asarray(other, dtype=float))
        return self._lattices[key]

    def exits(self, goal) -> list[ExitManoeuvre]:
        """The slot exits from ``goal`` (cached).

        None unless the scene's slot type is in ``exit_slot_types`` and the target slot is a
        tight one (shorter than the vehicle plus ``exit_max_slack``): a roomier slot is entered
        in one or two moves, which the search finds quickly by itself.
        """
        key = tuple(np.round(np.asarray(goal, dtype=float), 6))
        if key not in self._exits:
            found: list[ExitManoeuvre] = []
            corners = np.asarray(self.scene.target.corners, dtype=float)
            heading = np.array([np.cos(goal[2]), np.sin(goal[2])])
            along = float(np.ptp(corners @ heading))  # the slot's length along the parked heading
            if self.scene.slot_type in self.config.exit_slot_types and \
                    along < self.scene.vehicle.length + self.config.exit_max_slack:
                found = exit_manoeuvres(self.checker, self.scene.vehicle, goal, self.scene.target.corners,
                                        self.config.exits)[: self.config.max_exits]
            self._exits[key] = found
        return self._exits[key]

    def turns(self, start, goal) -> list[TurnManoeuvre]:
        """The K-turns from ``start`` to the heading of ``goal`` (cached; none unless the start faces away)."""
        key = tuple(np.round(np.r_[np.asarray(start, dtype=float), np.asarray(goal, dtype=float)[2]], 6))
        if key not in self._turns:
            cfg = self.config.turns
            self._turns[key] = [] if cfg is None else turnarounds(self.checker, self.scene.vehicle, start, goal, cfg)
        return self._turns[key]

    def _turns_leaving(self, start, goal, first_gear: int | None) -> list[TurnManoeuvre]:
        """:meth:`turns` that leave the start in ``first_gear`` (all of them without one)."""
        return [m for m in self.turns(start, goal) if first_gear is None or (m.pieces[0][0] > 0) == (first_gear > 0)]

    def _seed_turns(self, fwd: SearchTree, back: SearchTree, start: np.ndarray, goal: np.ndarray,
                    exit_nodes: list[int], profile: CostProfile,
                    first_gear: int | None) -> tuple[list[Piece], float] | None:
        """Add the start's K-turns to the start tree and shoot from them to the goal tree.

        The shots go from every node along each K-turn's last move to the goal tree's nodes out
        of the slot (its root where it has no exits), the cheapest ``turn_shots`` pairs by
        ``g + RS length + g``; the first free one is the result, else ``None``.
        """
        turns = self._turns_leaving(start, goal, first_gear)
        if not turns:
            return None
        ends = [i for m in turns for i in fwd.add_lead(m.pieces, self.config.turn_node_spacing)]
        targets = exit_nodes or [0]
        a = np.stack([fwd.poses[i] for i in ends])
        pairs = []
        for j in targets:
            est = np.asarray([fwd.g[i] for i in ends]) + back.g[j] + rs_length(a, back.poses[j], self.radius)
            pairs += [(float(e), i, j) for e, i in zip(est, ends)]
        pairs.sort()
        for _, i, j in pairs[: self.config.turn_shots]:
            found = self._connect(fwd, i, back, start, profile, first_gear, targets=[j])
            if found is not None:
                return found
        return None

    def _seed_exits(self, back: SearchTree, goal: np.ndarray, start: np.ndarray, profile: CostProfile,
                    first_gear: int | None) -> tuple[tuple[list[Piece], float] | None, list[int]]:
        """Add the slot's exits to the goal tree and shoot from their leaving moves to the start.

        The shots go from the cheapest ``exit_shots`` nodes by ``g + h``; the first free one is
        the search's result (the classical multi-move parallel entry), else ``None``.

        Returns:
            ``(result or None, the exits' nodes out of the slot)``.
        """
        tail = [i for m in self.exits(goal) for i in back.add_exit(m.pieces, m.tail, self.config.exit_node_spacing)]
        tail.sort(key=lambda i: back.g[i] + back.h[i])
        for i in tail[: self.config.exit_shots]:
            found = self._connect(back, i, None, start, profile, first_gear)
            if found is not None:
                return found, tail
        return None, tail

    def _tree(self, root: np.ndarray, other: np.ndarray, direction: int, profile: CostProfile,
              root_gear: int | None = None) -> SearchTree:
        use = self.config.use_lattice and (direction < 0 or self.config.start_tree_lattice)
        lat = self.lattice(other, root, to_source=direction > 0) if use else None
        heur = Heuristic(other, self.radius, self.grid_to(other), profile, lat, from_target=direction < 0)
        return SearchTree(root, direction, self.checker, heur, self._primitives[direction], profile, self.kappa,
                          self._cells, self.config.tight_clearance, root_gear=root_gear)

    # ------------------------------------------------------------------ search
    def search(self, start, goal, profile: CostProfile, budget: int | None = None,
               first_gear: int | None = None, deadline: float | None = None) -> SearchResult:
        """Find a path from ``start`` to ``goal`` within ``budget`` expansions.

        Where the start faces away from the goal heading and K-turns exist (:meth:`turns`),
        and the search proper does not find a path within ``turn_after`` expansions (a roomy
        aisle, where a car turns round by itself), the search plans from the end of each K-turn
        in turn (cheapest first, counting the Reeds–Shepp length on to the goal), each try with
        at most ``turn_expansions``: the car turns round, then parks as from an ordinary start.
        When none of them finds a path, the search proper runs from the start with the rest of
        the budget, its start tree seeded with the K-turns.

        Args:
            start, goal: ``(3,)`` poses (the caller checks that both are free).
            profile: the cost weights.
            budget: expansions allowed, all trees and tries together, a connection attempt
                counted as ``shot_cost`` (at most ``max_expansions``; ``None``: ``max_expansions``).
                The search stops at the first check past it, so it may use a few more (the
                shots that seed a tree with slot exits or K-turns are checked after them).
            first_gear: when given, the path leaves the start in this gear (+1 forward,
                -1 backward): the forward-first and backward-first solutions of one scene.
            deadline: optional safety cap, a ``time.perf_counter()`` value; a search still
                running then stops with ``reason == "time-out"``.

        Returns:
            The result; ``pieces`` drive from ``start`` to ``goal`` (up to round-off).
        """
        t0 = time.perf_counter()
        cfg = self.config
        budget = cfg.max_expansions if budget is None else min(int(budget), cfg.max_expansions)
        res = self._search_turning(start, goal, profile, budget, first_gear, deadline)
        res.time_s = time.perf_counter() - t0
        return res

    def _search_turning(self, start, goal, profile: CostProfile, budget: int, first_gear: int | None,
                        deadline: float | None) -> SearchResult:
        """:meth:`search`: the plain search, the plans from the K-turns' ends, the search proper."""
        cfg = self.config
        start = np.asarray(start, dtype=float)
        turns = [(m, end_pose(start, m.pieces)) for m in self._turns_leaving(start, goal, first_gear)]
        # the K-turns by their cost plus the Reeds-Shepp length on to the goal, cheapest first
        turns.sort(key=lambda t: profile.pieces_cost(t[0].pieces, self.kappa) +
                   float(rs_length(t[1], np.asarray(goal, dtype=float), self.radius)))
        spent = SearchResult(False)  # the tries before the search proper
        if turns:  # where the aisle is roomy the plain search turns round by itself, and quickly
            res = self._search(start, goal, profile, min(budget, cfg.turn_after), first_gear, deadline)
            if res.ok or res.reason == "time-out":
                return res
            spent = res
        for m, end in turns[: cfg.turn_tries]:
            if spent.used >= budget:
                break
            end[2] = wrap_angle(end[2])
            sub = self._search(end, goal, profile, min(budget - spent.used, cfg.turn_expansions), None, deadline)
            if sub.ok:
                sub.pieces = merge_pieces(list(m.pieces) + sub.pieces)
                sub.cost = profile.pieces_cost(sub.pieces, self.kappa)
                sub.from_turn = True
                return _add_spent(sub, spent)
            _add_spent(spent, sub)
            if sub.reason == "time-out":
                spent.reason = "time-out"
                return spent
        res = self._search(start, goal, profile, budget - spent.used, first_gear, deadline)
        return _add_spent(res, spent)

    def _search(self, start, goal, profile: CostProfile, budget: int, first_gear: int | None,
                deadline: float | None) -> SearchResult:
        """The search proper (:meth:`search`, without the plans from the K-turns' ends)."""
        t0, shots = time.perf_counter(), self._shots
        cfg = self.config
        start = np.asarray(start, dtype=float)
        goal = np.asarray(goal, dtype=float)
        exits = self.exits(goal)
        if exits and profile.heuristic_weight < cfg.exit_heuristic_weight:
            profile = dataclasses.replace(profile, heuristic_weight=cfg.exit_heuristic_weight)
        back = self._tree(goal, start, -1, profile)
        fwd: SearchTree | None = None
        after = 0 if first_gear is not None else cfg.start_tree_after  # a gear rule at the start: grow it at once
        if exits:
            after = min(after, cfg.exit_start_tree_after)

        def used() -> int:
            return back.expansions + (fwd.expansions if fwd is not None else 0) + cfg.shot_cost * (self._shots - shots)

        def done(ok: bool, reason: str = "", pieces: list[Piece] | None = None, cost: float = np.inf):
            n = back.expansions + (fwd.expansions if fwd is not None else 0)
            return SearchResult(ok, merge_pieces(pieces or []), cost, n, self._shots - shots, used(),
                                time.perf_counter() - t0, reason)

        found, exit_nodes = self._seed_exits(back, goal, start, profile, first_gear)
        if found is not None:
            res = done(True, pieces=found[0], cost=found[1])
            res.from_exit = True
            return res

        while True:
            if used() >= budget:
                return done(False, "expansion limit")
            if deadline is not None and time.perf_counter() > deadline:
                return done(False, "time-out")
            if fwd is None and (back.expansions >= after or back.exhausted):
                fwd = self._tree(start, goal, 1, profile, root_gear=first_gear)
                found = self._seed_turns(fwd, back, start, goal, exit_nodes, profile, first_gear)
                if found is not None:
                    return done(True, pieces=found[0], cost=found[1])
            use_fwd = fwd is not None and not fwd.exhausted and (
                back.exhausted or fwd.expansions < cfg.start_tree_share * (back.expansions - after))
            tree = fwd if use_fwd else back
            if tree.exhausted:
                return done(False, "no path")
            i = tree.pop()
            if i is None:
                continue
            tree.since_shot += 1
            interval = min(cfg.analytic_max_interval, max(1, int(tree.h[i] / cfg.analytic_scale)))
            if tree.since_shot >= interval:
                tree.since_shot = 0
                found = self._connect(tree, i, fwd if tree is back else back, start, profile, first_gear)
                if found is not None:
                    return done(True, pieces=found[0], cost=found[1])
            tree.expand(i)

    def _connect(self, tree: SearchTree, i: int, other: SearchTree | None, start: np.ndarray,
                 profile: CostProfile, first_gear: int | None = None,
                 targets: list[int] | None = None) -> tuple[list[Piece], float] | None:
        """Reeds–Shepp shots from node ``i`` of ``tree`` to the other tree (and to the start).

        The words to every candidate end are ranked by total path cost; the best
        ``analytic_words`` of them get a coarse collision check (every ``coarse_spacing``) in
        one batch, and the survivors, cheapest first, the full check.

        With ``first_gear``, a word that leaves the start itself must begin in that gear.
        ``targets``: these nodes of ``other`` instead of the nearest ones.

        Returns:
            ``(pieces from start to goal, cost)`` for the first word that is free, or ``None``.
        """
        cfg = self.config
        self._shots += 1
        pose = tree.poses[i]
        if targets is None:
            targets = [] if other is None else other.nearest(pose, self.radius, cfg.connect_candidates)
        if tree.direction < 0 and (other is None or 0 not in targets):
            targets = [-1] + targets  # the start itself, before any forward tree node
        k_ = self.kappa
        cands = []  # (cost, a pose, word, a tight, b tight, j)
        for j in targets:
            if tree.direction < 0:  # the other end is a forward node, or the start (j < 0)
                a_pose, a_g, a_piece, a_tight = ((start, 0.0, None, False) if j < 0 else
                                                 (other.poses[j], other.g[j], other.piece[j], other.tight[j]))
                b_pose, b_g, b_piece, b_tight = pose, tree.g[i], tree.piece[i], tree.tight[i]
            else:
                a_pose, a_g, a_piece, a_tight = pose, tree.g[i], tree.piece[i], tree.tight[i]
                b_pose, b_g, b_piece, b_tight = other.poses[j], other.g[j], other.piece[j], other.tight[j]
            at_start = a_piece is None  # the word leaves the start itself
            for wd in rs_words(a_pose, b_pose, self.radius):
                if self._has_stub(wd, a_piece, b_piece):
                    continue
                if first_gear is not None and at_start and wd and (wd[0][0] > 0) != (first_gear > 0):
                    continue
                if wd:
                    c = profile.joint_cost(a_piece, wd[0], k_) + profile.pieces_cost(wd, k_) + \
                        profile.joint_cost(wd[-1], b_piece, k_)
                else:
                    c = profile.joint_cost(a_piece, b_piece, k_)
                cands.append((a_g + b_g + c, a_pose, wd, a_tight, b_tight, j))
        if not cands:
            return None
        cands.sort(key=lambda c: c[0])
        cands = cands[: cfg.analytic_words]
        # coarse check of all candidate words in one batch
        coarse = [sample_poses(c[1], c[2], cfg.coarse_spacing) for c in cands]
        clr = self.checker.clearance(np.concatenate(coarse))
        bounds = np.cumsum([0] + [len(x) for x in coarse])
        for n, (cost, a_pose, word, a_tight, b_tight, j) in enumerate(cands):
            low = cfg.tight_min_clearance if (a_tight or b_tight) else cfg.clearance
            if (clr[bounds[n]:bounds[n + 1]] < low).any():
                continue
            if not self._free(a_pose, word, a_tight, b_tight):
                continue
            if tree.direction < 0:
                head = [] if j < 0 else other.path_pieces(j)
                tail = tree.path_pieces(i)
            else:
                head, tail = tree.path_pieces(i), other.path_pieces(j)
            pieces = head + word + tail
            if first_gear is not None and pieces and (pieces[0][0] > 0) != (first_gear > 0):
                continue
            return pieces, cost
        return None

    def _has_stub(self, word: list[Piece], before: Piece | None, after: Piece | None) -> bool:
        """Whether ``word`` makes a gear segment shorter than ``min_shot_segment`` (a jerk, not a manoeuvre).

        The word's first (last) run of one direction joins the segment of ``before``
        (``after``) when their directions agree, and is then not a segment of its own.
        """
        if not word:
            return False
        runs: list[list[float]] = []  # [direction, length]
        for length, _ in word:
            d = 1.0 if length > 0 else -1.0
            if runs and runs[-1][0] == d:
                runs[-1][1] += abs(length)
            else:
                runs.append([d, abs(length)])
        limit = self.config.min_shot_segment
        for k, (d, length) in enumerate(runs):
            joined = (k == 0 and before is not None and (before[0] > 0) == (d > 0)) or \
                     (k == len(runs) - 1 and after is not None and (after[0] > 0) == (d > 0))
            if length < limit and not joined:
                return True
        return False

    def _free(self, a: np.ndarray, word: list[Piece], a_tight: bool, b_tight: bool) -> bool:
        """Whether the word driven from ``a`` keeps the clearance everywhere (full check).

        Within ``shot_tight_end`` of a tight end only ``tight_min_clearance`` is needed.
        """
        cfg = self.config
        if not word:
            return True
        samples = sample_poses(a, word, cfg.check_spacing)
        need = np.full(len(samples), cfg.clearance)
        n_end = int(np.ceil(cfg.shot_tight_end / cfg.check_spacing))
        if a_tight:
            need[:n_end] = cfg.tight_min_clearance
        if b_tight:
            need[-n_end:] = cfg.tight_min_clearance
        return bool((self.checker.clearance(samples) >= need).all())
