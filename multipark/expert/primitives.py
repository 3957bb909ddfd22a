"""Motion primitives of the search: constant-curvature arcs sampled for collision checks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multipark.geometry.integrate import exact_arc


@dataclass(frozen=True)
class Primitives:
    """Arcs of ``levels`` curvatures × both gears, in the frame of the node they leave.

    ``offsets[k, j]`` is the pose after ``length[j]`` metres of primitive ``k``, driven in
    real gear ``gear[k]`` at curvature ``curv[k]`` and read in time ``direction``: forward
    (+1) for a tree grown from the start, backward (−1) for a tree grown from the goal, whose
    children are the poses *from which* the real motion reaches the node.
    """

    offsets: np.ndarray  # (K, m, 3)
    length: np.ndarray  # (m,) arc length at each sample [m]
    gear: np.ndarray  # (K,) +1 / -1, real driving direction
    curv: np.ndarray  # (K,) curvature [1/m]
    min_samples: int  # a cut-short primitive needs at least this many free samples
    min_clearance: float  # clearance each sample needs [m]

    @classmethod
    def build(cls, direction: int, kappa: float, levels: int, step: float, spacing: float, min_step: float,
              min_clearance: float) -> Primitives:
        """
        Args:
            direction: +1 (forward in time) or -1 (backward).
            kappa: largest curvature [1/m]; ``levels`` curvatures evenly over ``[-kappa, kappa]``.
            levels: curvatures per gear (odd keeps straight).
            step: arc length [m].
            spacing: largest distance between samples [m].
            min_step: shortest cut-short piece kept [m].
            min_clearance: clearance a sample needs [m].
        """
        curv = np.tile(np.linspace(-kappa, kappa, levels), 2)
        gear = np.repeat([1.0, -1.0], levels)
        m = max(int(np.ceil(step / spacing - 1e-9)), 1)
        s = np.arange(1, m + 1) * (step / m)
        offsets = exact_arc(np.zeros((len(gear), m, 3)), direction * gear[:, None] * s[None, :],
                            np.broadcast_to(curv[:, None], (len(gear), m)))
        return cls(offsets, s, gear, curv, max(int(np.ceil(min_step / (step / m) - 1e-9)), 1), float(min_clearance))
