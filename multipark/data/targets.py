"""Target builder: the expert solution from a start pose as the model's labels (ego frame)."""

from __future__ import annotations

import numpy as np

from multipark.data.chunks import segment_to_chunk
from multipark.geometry.se2 import relative


def build_targets(segments: list[tuple[int, np.ndarray]], start: np.ndarray, max_segments: int,
                  pieces: int) -> dict[str, np.ndarray]:
    """Labels for one solution.

    Args:
        segments: ``[(gear, (N, 3) world poses), ...]`` from ``start`` on, alternating gears.
        start: ``(3,)`` world pose of the sample's start (the ego frame).
        max_segments: ``Ns``; later segments are cut off (the caller drops such solutions).
        pieces: ``Np``.

    Returns:
        ``"gt_gear"`` ``(Ns,)`` int64 in {+1, -1, 0 = none}; ``"gt_ds"`` ``(Ns,)``;
        ``"gt_kappa"`` ``(Ns, Np)``; ``"gt_start"`` ``(Ns, 3)``; ``"gt_waypoints"``
        ``(Ns, Np + 1, 3)`` — float32, ego frame, zero where there is no segment. Headings
        are unwrapped along the whole path, so they are continuous across gear shifts.
    """
    ns, npc = max_segments, pieces
    gear = np.zeros(ns, dtype=np.int64)
    ds = np.zeros(ns, dtype=np.float32)
    kappa = np.zeros((ns, npc), dtype=np.float32)
    starts = np.zeros((ns, 3), dtype=np.float32)
    way = np.zeros((ns, npc + 1, 3), dtype=np.float32)
    segments = segments[:ns]
    locals_ = [relative(start, np.asarray(p, dtype=float)) for _, p in segments]
    if locals_:
        locals_[0][0] = 0.0  # the path starts at the ego pose by definition (stored values are rounded)
    # one continuous heading along the whole path, starting near 0 in the ego frame
    yaw = np.unwrap(np.concatenate([loc[:, 2] for loc in locals_])) if locals_ else np.zeros(0)
    cut = np.cumsum([0] + [len(loc) for loc in locals_])
    for j, ((g, _), local) in enumerate(zip(segments, locals_)):
        local[:, 2] = yaw[cut[j]:cut[j + 1]]
        d, k, w = segment_to_chunk(local, g, npc)
        gear[j], ds[j], kappa[j], way[j] = g, d, k, w
        starts[j] = w[0]
    return {"gt_gear": gear, "gt_ds": ds, "gt_kappa": kappa, "gt_start": starts, "gt_waypoints": way}
