"""Collate per-sample dicts of the batch contract into a batch (stacking every field)."""

from __future__ import annotations

import torch

REQUIRED_KEYS = ("bev", "occ_gt", "psd_gt", "target_pose", "gt_gear", "gt_ds", "gt_kappa", "gt_start",
                 "gt_waypoints", "obstacle_points", "obstacle_mask")


def collate(samples: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """Stack a list of samples into a batch dict; every sample must carry the contract's keys.

    Extra keys are stacked when they are tensors of equal shape, else kept as lists: a camera-mode
    sample's ``images`` ``(C, 3, H, W)`` uint8 become the batch's ``(B, C, 3, H, W)``.

    Raises:
        KeyError: a sample lacks a required key.
    """
    if not samples:
        raise ValueError("cannot collate an empty list of samples")
    for i, s in enumerate(samples):
        missing = [k for k in REQUIRED_KEYS if k not in s]
        if missing:
            raise KeyError(f"sample {i} lacks {', '.join(missing)}")
    batch = {}
    for key in samples[0]:
        values = [s[key] for s in samples]
        if all(isinstance(v, torch.Tensor) for v in values) and len({tuple(v.shape) for v in values}) == 1:
            batch[key] = torch.stack(values)
        else:
            batch[key] = values
    return batch


def to_device(batch: dict, device: torch.device | str) -> dict:
    """Tensors of a batch moved to ``device`` (other values as they are)."""
    return {k: v.to(device, non_blocking=True) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}
