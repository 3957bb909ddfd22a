"""Per-segment supervision built once per batch from the GT (and reused by both stages).

Teacher forcing decodes ``N_s`` contexts per sample: context ``j`` starts at the GT start of
segment ``j`` when that segment exists (a *real* context), and at the path's final pose for
the first missing segment (the *pad slot*, present when the path has fewer than ``N_s``
segments). Contexts after the pad slot are ignored.

- score target (CE over the ``N_q`` queries of a gear row): at a real context, the anchor
  class of the GT segment in the GT gear's row (the other row is not supervised: it is the
  alternative chain, left to the outcome loss); at the pad slot, the padding query in *both*
  rows (nothing is left to drive, in either gear);
- validity target (BCE): 1 for the winner query of a real context; 0 for every query of both
  rows at the pad slot;
- the winner of a sample's first segment (row, class) is also the "winner modality" of the
  stage-2 outcome loss.

*Stop jitter* (training only): the pad-slot start is the final pose plus Gaussian noise
(``σ_xy`` per axis, ``σ_yaw``), so "nothing left to drive" is learnt for a neighbourhood of the
target rather than for the exact GT end pose, which a rollout never hits exactly. Without it
the stop decision is sharp to a few centimetres and chains overrun the target.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from multipark.model.anchors import AnchorSet
from multipark.model.queries import gear_row


@dataclass
class SegmentTargets:
    """Supervision of the ``N_s`` teacher-forcing contexts of a batch."""

    starts: Tensor  # (B, S, 3) decoder start of each context
    real: Tensor  # (B, S) bool: a GT segment exists
    pad_slot: Tensor  # (B, S) bool: the context right after the last GT segment
    row: Tensor  # (B, S) int64 gear row of the GT segment (0 forward, 1 backward; 0 where not real)
    gear: Tensor  # (B, S) float +1 / -1 of the GT segment (+1 where not real)
    cls: Tensor  # (B, S) int64 anchor class (the padding index at pad slots and after)
    final_pose: Tensor  # (B, 3) end pose of the GT path

    @property
    def first_include(self) -> Tensor:
        """``(B, 2)``: the GT first segment's class in its gear row, -1 in the other row."""
        include = torch.full((self.row.shape[0], 2), -1, dtype=torch.long, device=self.row.device)
        return include.scatter(1, self.row[:, :1], self.cls[:, :1])


def build_targets(batch: dict[str, Tensor], anchors: AnchorSet, stop_jitter: tuple[float, float] = (0.0, 0.0),
                  generator: torch.Generator | None = None) -> SegmentTargets:
    """Targets of a batch in the data contract (``gt_gear``, ``gt_ds``, ``gt_kappa``, ``gt_start``, ``gt_waypoints``).

    Args:
        stop_jitter: ``(σ_xy [m], σ_yaw [rad])`` of the pad-slot start noise (module docstring).
        generator: random source of the jitter (default: torch's global generator).

    Raises:
        ValueError: a sample without any segment.
    """
    gear = batch["gt_gear"]
    real = gear != 0
    n = real.sum(1)
    if bool((n == 0).any()):
        raise ValueError("a sample has no GT segment (gt_gear is all 0)")
    b, s = gear.shape
    j = torch.arange(s, device=gear.device)
    pad_slot = j[None, :] == n[:, None]
    bi = torch.arange(b, device=gear.device)
    final_pose = batch["gt_waypoints"][bi, n - 1, -1]
    stop = final_pose[:, None, :].expand(b, s, 3)
    if stop_jitter[0] > 0.0 or stop_jitter[1] > 0.0:
        sigma = torch.tensor([stop_jitter[0], stop_jitter[0], stop_jitter[1]], dtype=final_pose.dtype)
        noise = torch.randn(b, 1, 3, generator=generator, dtype=final_pose.dtype) * sigma
        stop = stop + noise.to(final_pose.device)
    starts = torch.where(real[..., None], batch["gt_start"], stop)
    cls = torch.where(real, anchors.match(batch["gt_ds"], batch["gt_kappa"]), torch.full_like(gear, anchors.pad_index))
    fgear = torch.where(real, gear, torch.ones_like(gear)).to(batch["gt_ds"].dtype)
    return SegmentTargets(starts=starts, real=real, pad_slot=pad_slot, row=torch.where(real, gear_row(gear), 0),
                          gear=fgear, cls=cls, final_pose=final_pose)
