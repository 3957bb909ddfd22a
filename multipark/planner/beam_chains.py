"""The beam's chains as arrays: every chain of a batch's beams in ``(B, K)`` slots, segments by step.

A chain is a sequence of gear segments (:mod:`multipark.planner.beam`). Its segments live in a
:class:`SegmentStore`, one padded array per segment step shared by all chains; a chain holds, per
step, the index of its segment there (``-1`` once it has stopped). Chains that share a prefix
share its indices, so growing a chain by a segment copies ``T`` integers, not poses.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from multipark.plan import Segment


class SegmentStore:
    """The dense segments of a beam decoding, step by step.

    Step ``t`` holds ``n_t`` segments as ``poses`` ``(n_t, L_t, 3)`` (padded: segment ``j`` is
    ``poses[j, :sizes[j]]``), ``sizes`` ``(n_t,)`` and ``gears`` ``(n_t,)``.
    """

    def __init__(self) -> None:
        self._poses: list[np.ndarray] = []
        self._sizes: list[np.ndarray] = []
        self._gears: list[np.ndarray] = []
        self._segments: dict[tuple[int, int], Segment] = {}

    def add(self, poses: np.ndarray, sizes: np.ndarray, gears: np.ndarray) -> int:
        """Stores the next step's ``(n, L, 3)`` padded poses, ``(n,)`` sizes and gears; returns the step."""
        self._poses.append(poses)
        self._sizes.append(np.asarray(sizes, dtype=np.int64))
        self._gears.append(np.asarray(gears, dtype=np.int64))
        return len(self._poses) - 1

    def packed(self, step: int, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Segments ``index`` ``(k,)`` of ``step``, packed: ``(sum(sizes), 3)`` poses and ``(k,)`` sizes."""
        poses, sizes = self._poses[step][index], self._sizes[step][index]
        return poses[np.arange(poses.shape[1])[None, :] < sizes[:, None]], sizes

    def last_poses(self, step: int) -> np.ndarray:
        """``(n_t, 3)`` the final pose of each segment of ``step``."""
        poses, sizes = self._poses[step], self._sizes[step]
        return poses[np.arange(len(sizes)), sizes - 1]

    def segment(self, step: int, j: int) -> Segment:
        """Segment ``j`` of ``step`` (one object per segment, shared by the chains that hold it)."""
        key = (step, j)
        if key not in self._segments:
            poses = self._poses[step][j, : self._sizes[step][j]].copy()
            self._segments[key] = Segment(int(self._gears[step][j]), poses)
        return self._segments[key]

    def path_segments(self, history: np.ndarray) -> list[Segment]:
        """The segments of a chain whose ``(T,)`` history holds a segment index per step (``-1``: none)."""
        return [self.segment(t, int(j)) for t, j in enumerate(history) if j >= 0]


@dataclass
class Chains:
    """``K`` chain slots per scene of a batch; ``used`` says which hold a chain (a prefix of each row).

    All fields are arrays with leading axes ``(B, K)``.
    """

    used: np.ndarray  # (B, K) bool
    logp: np.ndarray  # (B, K) log-probability of the chain (paper Eq. 2, as the rollout scores it)
    safe: np.ndarray  # (B, K) bool: every tested segment passes the selector's first test
    pending: np.ndarray  # (B, K) bool: the last segment is not tested yet (``safe`` is the parent's)
    alive: np.ndarray  # (B, K) bool: may grow
    gear: np.ndarray  # (B, K) int: the last segment's gear
    start: np.ndarray  # (B, K, 3) the next segment's start, as the rollout integrates it
    end: np.ndarray  # (B, K, 3) the last dense pose (the next segment's first)
    miss: np.ndarray  # (B, K) endpoint error [m] once stopped (CandidateSelector.miss), 0 at the target
    history: np.ndarray  # (B, K, T) int: the chain's segment index of each step in the SegmentStore, -1 none

    @property
    def shape(self) -> tuple[int, int]:
        return self.used.shape

    def take(self, index: np.ndarray) -> Chains:
        """The chains at ``(B, K')`` slot indices of each row."""
        rows = np.arange(self.shape[0])[:, None]
        return Chains(**{f.name: getattr(self, f.name)[rows, index] for f in fields(self)})

    def with_(self, **changes) -> Chains:
        """These chains with some fields replaced (the other arrays shared, not copied)."""
        return replace(self, **changes)


def empty_chains(b: int, k: int, steps: int) -> Chains:
    """``(b, k)`` unused slots for chains of up to ``steps`` segments."""
    return Chains(used=np.zeros((b, k), dtype=bool), logp=np.zeros((b, k)), safe=np.ones((b, k), dtype=bool),
                  pending=np.zeros((b, k), dtype=bool), alive=np.zeros((b, k), dtype=bool),
                  gear=np.zeros((b, k), dtype=np.int64), start=np.zeros((b, k, 3)), end=np.zeros((b, k, 3)),
                  miss=np.zeros((b, k)), history=np.full((b, k, steps), -1, dtype=np.int64))
