"""Rollout tensors -> plan objects (:mod:`multipark.plan`) in the ego frame of the planning start."""

from __future__ import annotations

import numpy as np
from torch import Tensor

from multipark.data.chunks import chunk_to_poses
from multipark.plan import Candidate, Path, Segment


def rollout_paths(out: dict[str, Tensor], index: int, max_step: float = 0.25) -> list[Candidate]:
    """The candidates of one scene of a :meth:`MultiPark.generate` output, best first.

    Each segment is re-integrated densely from its chunk (waypoints at most ``max_step`` apart,
    as the plan format wants at most 0.5 m) starting at the previous segment's end, so joints
    are exact. Poses are in the ego frame of the planning start; compose them with the start
    pose for the world frame.

    Args:
        out: ``generate`` output.
        index: scene index ``b`` in the batch.
    """
    gear = out["gear"][index].cpu().numpy()
    ds = out["ds"][index].double().cpu().numpy()
    kappa = out["kappa"][index].double().cpu().numpy()
    score = out["score"][index].double().cpu().numpy()
    cands = []
    for k in range(gear.shape[0]):
        start = np.zeros(3)
        segments = []
        for j in range(gear.shape[1]):
            if gear[k, j] == 0:
                break
            poses = chunk_to_poses(start, float(ds[k, j]), kappa[k, j], int(gear[k, j]), max_step=max_step)
            segments.append(Segment(int(gear[k, j]), poses))
            start = poses[-1]
        cands.append(Candidate(score=float(score[k]), path=Path(segments)))
    return cands
