"""One tree of the Hybrid A* search: nodes, open list, expansion and nearest-node lookup.

A tree grows from its root in one time direction: *forward* from the start pose, or
*backward* from the goal pose. A node's ``piece`` is the real driving arc between it and its
parent: parent → node in a forward tree, node → parent in a backward one. Either way the
tree's path to a node is a drivable path in the right order (:meth:`SearchTree.path_pieces`).
"""

from __future__ import annotations

import heapq
from collections.abc import Callable

import numpy as np

from multipark.expert.clearance import ClearanceQuery
from multipark.expert.costs import CostProfile
from multipark.expert.pieces import Piece
from multipark.expert.primitives import Primitives
from multipark.expert.reeds_shepp import rs_length
from multipark.geometry.integrate import exact_arc
from multipark.geometry.se2 import compose, wrap_angle

_TWO_PI = 2.0 * np.pi


class SearchTree:
    """A best-first tree over (x, y, yaw, gear) cells with two cell sizes (open and tight)."""

    def __init__(self, root, direction: int, checker: ClearanceQuery, heuristic: Callable[[np.ndarray], np.ndarray],
                 primitives: tuple[Primitives, Primitives], profile: CostProfile, kappa: float,
                 cells: tuple[tuple[float, int], tuple[float, int]], tight_clearance: float,
                 bucket: float = 2.0, root_gear: int | None = None):
        """
        Args:
            root: ``(3,)`` root pose (start or goal).
            direction: +1 grows forward in time (from the start), -1 backward (from the goal).
            checker: clearance query.
            heuristic: ``(N, 3)`` poses → ``(N,)`` cost-to-go estimates.
            primitives: ``(open, tight)`` primitive sets, built for ``direction``.
            profile: cost weights.
            kappa: curvature the steering costs are normalised by [1/m].
            cells: ``((xy, yaw_bins) open, (xy, yaw_bins) tight)`` cell sizes.
            tight_clearance: a node with less clearance is tight.
            bucket: cell side of the nearest-node lookup [m].
            root_gear: when given, the root is left in this gear only (+1 / -1).
        """
        self.direction = direction
        self.checker = checker
        self.heuristic = heuristic
        self.primitives = primitives
        self.profile = profile
        self.kappa = kappa
        self.cells = cells
        self.tight_clearance = tight_clearance
        self.bucket = bucket
        self.root_gear = root_gear
        root = np.asarray(root, dtype=float)
        self.poses: list[np.ndarray] = []
        self.g: list[float] = []
        self.parent: list[int] = []
        self.piece: list[Piece | None] = []
        self.h: list[float] = []
        self.tight: list[bool] = []
        self.keys: list[tuple] = []
        self.best: dict[tuple, float] = {}
        self.closed: set[tuple] = set()
        self.heap: list[tuple[float, int]] = []
        self.buckets: dict[tuple[int, int], list[int]] = {}
        self.expansions = 0
        self.since_shot = 10 ** 9
        h0 = float(heuristic(root[None])[0])
        # the root is expanded both ways: with the open primitives and, as a tight twin, with the
        # short full-lock ones (a root boxed in by its slot has no open moves at all)
        self._add(root, 0.0, -1, None, h0, False, 0)
        self._add(root, 0.0, -1, None, h0, True, 0)

    # ------------------------------------------------------------------ nodes
    def _key(self, pose: np.ndarray, gear: int, tight: bool) -> tuple:
        r, b = self.cells[1] if tight else self.cells[0]
        return (int(np.floor(pose[0] / r)), int(np.floor(pose[1] / r)),
                int(np.floor((pose[2] % _TWO_PI) / _TWO_PI * b)) % b, gear, tight)

    def _beaten(self, key: tuple, g: float) -> bool:
        """Whether cell ``key`` is closed or holds a node as cheap as ``g``."""
        return key in self.closed or g >= self.best.get(key, np.inf) - 1e-9

    def _add(self, pose: np.ndarray, g: float, parent: int, piece: Piece | None, h: float, tight: bool,
             gear: int, force: bool = False) -> int | None:
        """Add a node unless its cell holds a cheaper one (``force``: add it anyway); its index or ``None``."""
        key = self._key(pose, gear, tight)
        cheaper = self._beaten(key, g)
        if cheaper and not force:
            return None
        if not cheaper:
            self.best[key] = g
        n = len(self.poses)
        self.poses.append(pose)
        self.g.append(g)
        self.parent.append(parent)
        self.piece.append(piece)
        self.h.append(h)
        self.tight.append(tight)
        self.keys.append(key)
        self.buckets.setdefault((int(np.floor(pose[0] / self.bucket)), int(np.floor(pose[1] / self.bucket))),
                                []).append(n)
        heapq.heappush(self.heap, (g + self.profile.heuristic_weight * h, n))
        return n

    def __len__(self) -> int:
        return len(self.poses)

    @property
    def exhausted(self) -> bool:
        return not self.heap

    def pop(self) -> int | None:
        """The next node to expand (now closed), or ``None`` when the open list is empty."""
        while self.heap:
            _, i = heapq.heappop(self.heap)
            key = self.keys[i]
            if key in self.closed or self.g[i] > self.best.get(key, np.inf) + 1e-9:
                continue
            self.closed.add(key)
            self.expansions += 1
            return i
        return None

    def expand(self, i: int) -> None:
        """Add the children of node ``i`` (all primitives, checked in one clearance query)."""
        prim = self.primitives[1] if self.tight[i] else self.primitives[0]
        world = compose(self.poses[i], prim.offsets)  # (K, m, 3)
        clr = self.checker.clearance(world.reshape(-1, 3)).reshape(world.shape[:2])
        hit = clr < prim.min_clearance
        m = hit.shape[1]
        free_n = np.where(hit.any(axis=1), hit.argmax(axis=1), m)
        usable = free_n >= prim.min_samples
        if self.root_gear is not None and self.parent[i] < 0:
            usable &= prim.gear == self.root_gear
        ks = np.flatnonzero(usable)
        if len(ks) == 0:
            return
        last = free_n[ks] - 1
        child = world[ks, last]
        child[:, 2] = wrap_angle(child[:, 2])
        child_tight = (free_n[ks] < m) | (clr[ks, last] < self.tight_clearance)
        length = prim.length[last]
        gears = prim.gear[ks]
        curvs = prim.curv[ks]
        p = self.profile
        rev = np.where(gears < 0, p.reverse_weight, 1.0)
        cost = self.g[i] + length * (rev + p.steer * np.abs(curvs) / self.kappa)
        prev = self.piece[i]
        if prev is not None:
            switch = (gears > 0) != (prev[0] > 0)
            cost = cost + np.where(switch, p.gear_switch, p.steer_change * np.abs(curvs - prev[1]) / self.kappa)
        # the heuristic (the costly part) only for children that a cheaper node does not already beat
        new = [c for c in range(len(ks)) if not self._beaten(
            self._key(child[c], int(gears[c]), bool(child_tight[c])), float(cost[c]))]
        if not new:
            return
        h = self.heuristic(child[new])
        for n, c in enumerate(new):
            gc = int(gears[c])
            self._add(child[c], float(cost[c]), i, (float(gc * length[c]), float(curvs[c])), float(h[n]),
                      bool(child_tight[c]), gc)

    def _chain(self, pose: np.ndarray, pieces: list[Piece], dense_from: int,
               spacing: float) -> tuple[list[Piece], np.ndarray, np.ndarray, np.ndarray]:
        """The steps of a node chain driven from ``pose``: one ending each piece, and from piece
        ``dense_from`` on one every ``spacing`` too.

        Returns:
            ``(steps, (N, 3) poses, (N,) tight flags, (N,) heuristic)``; empty arrays when none.
        """
        steps: list[Piece] = []
        poses = []
        for k, (length, kappa) in enumerate(pieces):
            total = abs(length)
            ends = [total] if k < dense_from else list(np.arange(spacing, total - 1e-6, spacing)) + [total]
            done = 0.0
            for e in ends:
                steps.append((float(np.sign(length) * (e - done)), float(kappa)))
                pose = exact_arc(pose, steps[-1][0], kappa)
                poses.append(pose)
                done = e
        if not steps:
            return steps, np.zeros((0, 3)), np.zeros(0, dtype=bool), np.zeros(0)
        q = np.stack(poses)
        q[:, 2] = wrap_angle(q[:, 2])
        return steps, q, self.checker.clearance(q) < self.tight_clearance, self.heuristic(q)

    def add_exit(self, pieces: list[Piece], tail: list[Piece], spacing: float) -> list[int]:
        """Add a manoeuvre driven out of the root (a goal tree's slot exit) as a chain of nodes.

        The exit is driven from the root, ``pieces`` then ``tail``; the nodes are the poses from
        which the real (parking) motion, the exit driven backward, reaches the root. A node ends
        each of ``pieces``, and along ``tail`` there is one every ``spacing`` and at each
        piece's end. Nodes go in even where a cheaper node holds their cell, so that the chain
        stays whole (only the cheaper one is expanded).

        Returns:
            The indices of the nodes out of the slot (the last of ``pieces`` and those along
            ``tail``), where shots may connect.
        """
        if self.direction > 0:
            raise ValueError("exit manoeuvres belong to a tree grown from the goal")
        # from the root's tight twin (the exit starts boxed in), in exit driving order
        steps, q, tight, h = self._chain(self.poses[1], list(pieces) + list(tail), len(pieces), spacing)
        if not steps:
            return []
        first_out = len(pieces) - 1  # nodes from here on are out of the slot
        parent, out = 1, []
        for n, (length, kappa) in enumerate(steps):
            real = (-length, kappa)  # the parking drives the exit backward
            g = self.g[parent] + self.profile.step_cost(real[0], kappa, self.kappa) + \
                self.profile.joint_cost(real, self.piece[parent], self.kappa)
            parent = self._add(q[n], g, parent, real, float(h[n]), bool(tight[n]), 1 if real[0] > 0 else -1,
                               force=True)
            if n >= first_out:
                out.append(parent)
        return out

    def add_lead(self, pieces: list[Piece], spacing: float) -> list[int]:
        """Add a manoeuvre driven from the root (a start tree's K-turn) as a chain of nodes.

        A node ends each piece but the last, along which there is one every ``spacing`` and at
        its end. As in :meth:`add_exit`, nodes go in even where a cheaper node holds their cell.

        Returns:
            The indices of the nodes along the last piece (the car turned round), where shots
            may connect.
        """
        if self.direction < 0:
            raise ValueError("a lead manoeuvre belongs to a tree grown from the start")
        if not pieces:
            return []
        steps, q, tight, h = self._chain(self.poses[0], list(pieces), len(pieces) - 1, spacing)
        first_last = len(steps) - (len(np.arange(spacing, abs(pieces[-1][0]) - 1e-6, spacing)) + 1)
        parent, out = 0, []
        for n, piece in enumerate(steps):
            g = self.g[parent] + self.profile.step_cost(piece[0], piece[1], self.kappa) + \
                self.profile.joint_cost(self.piece[parent], piece, self.kappa)
            parent = self._add(q[n], g, parent, piece, float(h[n]), bool(tight[n]), 1 if piece[0] > 0 else -1,
                               force=True)
            if n >= first_last:
                out.append(parent)
        return out

    # ------------------------------------------------------------------ paths
    def path_pieces(self, i: int) -> list[Piece]:
        """Driving-order pieces between the root and node ``i``.

        Forward tree: root (start) → node. Backward tree: node → root (goal).
        """
        out = []
        while self.parent[i] >= 0:
            out.append(self.piece[i])
            i = self.parent[i]
        return out[::-1] if self.direction > 0 else out

    def nearest(self, pose, radius: float, k: int, cap: int = 24) -> list[int]:
        """Up to ``k`` nodes near ``pose`` with the least ``g + RS length``, best first.

        Looks in the 3 × 3 buckets around ``pose`` (at most ``cap`` most recent nodes each).
        """
        bx, by = int(np.floor(pose[0] / self.bucket)), int(np.floor(pose[1] / self.bucket))
        cand: list[int] = []
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                cand.extend(self.buckets.get((bx + dx, by + dy), [])[-cap:])
        if not cand:
            return []
        idx = np.asarray(cand)
        est = np.asarray(self.g)[idx] + rs_length(np.stack([self.poses[j] for j in cand]),
                                                  np.asarray(pose, dtype=float), radius)
        order = np.argsort(est)[:k]
        return [int(idx[o]) for o in order]
