"""From raw search pieces to an emitted path: per-segment smoothing, resampling, final checks.

Each gear segment is sampled at exactly equal arc length along its arcs, then smoothed
(:class:`~multipark.expert.smoothing.SegmentSmoother`, which keeps the raw segment when a
check fails). The whole path must then pass the exact (shapely) collision check on the path
densified to 0.1 m and the kinematic validity checks that the metrics score with
(:func:`~multipark.checks.path_validity.path_problems`); if the smoothed path fails, the raw one
is tried, and if that fails too nothing is emitted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multipark.checks import path_problems
from multipark.collision.exact import ExactCollisionChecker
from multipark.expert.clearance import ClearanceChecker
from multipark.expert.pieces import Piece, sample_equal, split_gears
from multipark.expert.smoothing import SegmentSmoother, SmoothingConfig
from multipark.plan import Path, Segment
from multipark.scenes.model import Scene


@dataclass
class Refined:
    """An emitted path and how it was made."""

    path: Path
    smoothed: int  # segments whose smoothing was accepted
    problems: list[str]  # empty: the path passed every check


class PathRefiner:
    """Turns search results of one scene into checked paths."""

    def __init__(self, scene: Scene, checker: ClearanceChecker, exact: ExactCollisionChecker,
                 config: SmoothingConfig = SmoothingConfig(), smooth: bool = True):
        """
        Args:
            scene: start pose and vehicle (for the checks).
            checker: the scene's grid checker (clearance and collisions for the smoother).
            exact: the scene's exact checker (final check).
            config: smoothing weights and output spacing.
            smooth: whether to smooth at all (raw paths otherwise).
        """
        self.scene = scene
        self.exact = exact
        self.config = config
        self.smooth = smooth
        self.smoother = SegmentSmoother(checker, scene.vehicle.max_curvature, config)

    def raw_segments(self, pieces: list[Piece], goal) -> list[Segment]:
        """The raw path: each gear segment at equal arc length, joints exact, last pose = ``goal``."""
        pose = np.asarray(self.scene.start, dtype=float)
        segs = []
        for group in split_gears(pieces):
            poses = sample_equal(pose, group, self.config.spacing)
            segs.append(Segment(gear=1 if group[0][0] > 0 else -1, poses=poses))
            pose = poses[-1]
        if segs:
            g = np.asarray(goal, dtype=float)
            last = segs[-1].poses
            last[-1, :2] = g[:2]
            last[-1, 2] = last[-1, 2] + float(np.angle(np.exp(1j * (g[2] - last[-1, 2]))))
        return segs

    def refine(self, pieces: list[Piece], goal) -> Refined | None:
        """The checked path for search ``pieces`` ending at ``goal`` ``(3,)``, or ``None``.

        Returns:
            The smoothed path when it passes every check, else the raw path when that does,
            else ``None``.
        """
        raw = self.raw_segments(pieces, goal)
        if not raw:
            return None
        tried = []
        if self.smooth:
            segs, n = [], 0
            for s in raw:
                poses, ok = self.smoother.smooth(s.poses, s.gear)
                segs.append(Segment(s.gear, poses))
                n += int(ok)
            if n:
                tried.append((Path(segs), n))
        tried.append((Path(raw), 0))
        for path, n in tried:
            problems = self.check(path)
            if not problems:
                return Refined(path, n, [])
        return None

    def check(self, path: Path) -> list[str]:
        """Everything wrong with ``path``: exact collisions and kinematic problems."""
        problems = list(path_problems(path, self.scene))
        hits = self.exact.path_collides(path, 0.1)
        if hits.any():
            problems.append(f"collides at {int(hits.sum())} of {len(hits)} densified poses")
        return problems
