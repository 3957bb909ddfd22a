"""Learning-rate schedule of the two stages, as a ``LambdaLR`` multiplier of ``config.lr``.

Stage 1: linear warmup over ``warmup_steps``, then cosine decay to ``min_lr_ratio``. Stage 2
restarts at ``stage2_lr`` and decays by cosine to ``min_lr_ratio`` of it.
"""

from __future__ import annotations

import math

from multipark.training.config import TrainConfig


def _cosine(t: float, lo: float) -> float:
    return lo + (1.0 - lo) * 0.5 * (1.0 + math.cos(math.pi * min(max(t, 0.0), 1.0)))


def lr_multiplier(config: TrainConfig, step: int) -> float:
    """Multiplier of ``config.lr`` at optimizer step ``step`` (0-based)."""
    s1, lo = config.stage1_steps, config.min_lr_ratio
    if step < s1:
        warm = max(config.warmup_steps, 0)
        if step < warm:
            return (step + 1) / warm
        return _cosine((step - warm) / max(s1 - warm, 1), lo)
    return config.stage2_lr / config.lr * _cosine((step - s1) / max(config.stage2_steps, 1), lo)
