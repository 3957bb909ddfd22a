"""Training-time perception noise on BEV input rasters (switchable, applied to whole batches).

Real perception misses obstacles, misplaces them and detects slots a little off. The three
corruptions below act on the *input* channels only (``batch["bev"]``); the heatmap targets
(``occ_gt``, ``psd_gt``), the target pose and the GT path stay clean, so the model learns to
plan through perception errors without learning them:

- **dropped obstacles**: with probability ``drop_prob`` per sample, each connected blob of the
  OCC channel (8-connected, ``scipy.ndimage.label``) is erased with probability ``drop_blob_prob``;
- **shifted obstacles**: with probability ``shift_prob`` the OCC channel of a sample moves by a
  random whole-pixel offset of at most ``shift_max_px`` per axis (zero fill);
- **slot jitter**: with probability ``slot_jitter_prob`` the PSD and target channels move
  together by at most ``slot_jitter_max_px``;
- **unmarked lot**: with probability ``psd_drop_prob`` a sample's slot markings are erased from
  its PSD channel, all but the target slot's own outline (within 2 pixels of the target
  channel, which stays): rows of parked cars without painted slots, as in many real lots (the
  Dragon Lake Parking scenes mark only the target slot). Off by default; no random draw
  is made while it is off, so older configs draw exactly the noise they did.

Randomness comes from torch's global generator (or the one passed), whose state the
training checkpoints save, so resumed runs draw the same noise.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F
from scipy import ndimage
from torch import Tensor

OCC, PSD, TARGET = 0, 1, 2


@dataclass
class NoiseConfig:
    """Perception-noise augmentation settings."""

    enabled: bool = True  # master switch
    drop_prob: float = 0.3  # probability that a sample loses obstacle blobs
    drop_blob_prob: float = 0.3  # in such a sample, probability that each blob is erased
    shift_prob: float = 0.3  # probability that a sample's OCC channel is translated
    shift_max_px: int = 2  # largest OCC translation per axis [pixels]
    slot_jitter_prob: float = 0.3  # probability that a sample's PSD + target channels are translated
    slot_jitter_max_px: int = 1  # largest slot translation per axis [pixels]
    psd_drop_prob: float = 0.0  # probability that a sample's non-target slot markings are erased

    def __post_init__(self) -> None:
        for name in ("drop_prob", "drop_blob_prob", "shift_prob", "slot_jitter_prob", "psd_drop_prob"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"noise.{name} must be within [0, 1], got {getattr(self, name)}")
        for name in ("shift_max_px", "slot_jitter_max_px"):
            if getattr(self, name) < 0:
                raise ValueError(f"noise.{name} must be >= 0, got {getattr(self, name)}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> NoiseConfig:
        from multipark.io.config_check import build_known

        return build_known(cls, d, "noise")


def connected_blobs(mask: Tensor) -> Tensor:
    """Label the 8-connected blobs of each sample.

    Args:
        mask: ``(B, H, W)`` bool (any device).

    Returns:
        ``(B, H, W)`` int64 labels on ``mask``'s device: 0 off the mask, blobs numbered from 1
        within each sample.
    """
    m = mask.detach().cpu().numpy()
    out = np.zeros(m.shape, dtype=np.int64)
    for k in range(m.shape[0]):
        out[k] = ndimage.label(m[k], structure=np.ones((3, 3), dtype=bool))[0]
    return torch.from_numpy(out).to(mask.device)


def shift(x: Tensor, di: Tensor, dj: Tensor) -> Tensor:
    """Translate each sample's rasters by whole pixels with zero fill.

    Args:
        x: ``(B, C, H, W)``.
        di, dj: ``(B,)`` int row / column offsets (positive: down / right).
    """
    b, c, h, w = x.shape
    pad = int(max(di.abs().max().item(), dj.abs().max().item(), 0))
    if pad == 0:
        return x
    xp = F.pad(x, (pad, pad, pad, pad))
    out = torch.empty_like(x)
    for k in range(b):
        i0, j0 = pad - int(di[k]), pad - int(dj[k])
        out[k] = xp[k, :, i0:i0 + h, j0:j0 + w]
    return out


def near_target(target: Tensor) -> Tensor:
    """``(B, H, W)`` bool: the cells within 2 pixels (a 5 x 5 square) of the target channel's filled cells.

    A 5 x 5 max filter, as two separable 1-D ones (the same result, a fifth of the work)."""
    t = target.unsqueeze(1)
    t = F.max_pool2d(t, (1, 5), stride=1, padding=(0, 2))
    return F.max_pool2d(t, (5, 1), stride=1, padding=(2, 0))[:, 0] > 0.5


class PerceptionNoise:
    """Batch augmentation: ``batch -> batch`` with a corrupted ``bev`` (see the module docstring)."""

    def __init__(self, config: NoiseConfig) -> None:
        self.cfg = config

    def __call__(self, batch: dict[str, Tensor], generator: torch.Generator | None = None) -> dict[str, Tensor]:
        cfg = self.cfg
        if not cfg.enabled:
            return batch
        bev = batch["bev"].clone()
        b, _, h, w = bev.shape
        dev = bev.device

        def rand(*shape):
            return torch.rand(*shape, generator=generator).to(dev)

        def offsets(p, m):
            on = rand(b) < p
            d = torch.randint(-m, m + 1, (2, b), generator=generator).to(dev)
            return d * on.long()

        if cfg.drop_prob > 0.0 and cfg.drop_blob_prob > 0.0:
            occ = bev[:, OCC] > 0.5
            labels = connected_blobs(occ)  # (B, H, W)
            u = rand(b, int(labels.max()) + 1)  # one draw per label
            drop_blob = u.gather(1, labels.flatten(1)).view(b, h, w) < cfg.drop_blob_prob
            drop = drop_blob & occ & (rand(b) < cfg.drop_prob).view(b, 1, 1)
            bev[:, OCC] = bev[:, OCC].masked_fill(drop, 0.0)
        if cfg.shift_prob > 0.0 and cfg.shift_max_px > 0:
            d = offsets(cfg.shift_prob, cfg.shift_max_px)
            bev[:, OCC:OCC + 1] = shift(bev[:, OCC:OCC + 1], d[0], d[1])
        if cfg.slot_jitter_prob > 0.0 and cfg.slot_jitter_max_px > 0:
            d = offsets(cfg.slot_jitter_prob, cfg.slot_jitter_max_px)
            bev[:, PSD:TARGET + 1] = shift(bev[:, PSD:TARGET + 1], d[0], d[1])
        if cfg.psd_drop_prob > 0.0:
            chosen = (rand(b) < cfg.psd_drop_prob).nonzero().squeeze(1)
            if len(chosen):
                # the target slot's own outline stays: it lies within 2 pixels of the filled target
                bev[chosen, PSD] = bev[chosen, PSD].masked_fill(~near_target(bev[chosen, TARGET]), 0.0)
        out = dict(batch)
        out["bev"] = bev
        return out


def load_noise_config(name: str) -> NoiseConfig:
    """A :class:`NoiseConfig` from a YAML file or a packaged config name (``perception_errors``).

    Raises:
        InputError: no such file, malformed YAML, or an unknown field or value (the message names the file).
    """
    import yaml

    from multipark.io.config_check import check_types
    from multipark.io.errors import InputError
    from multipark.training.config import resolve_config

    path = resolve_config(name)
    try:
        d = yaml.safe_load(path.read_text())
        d = {} if d is None else d
        check_types(NoiseConfig, d)
        return NoiseConfig.from_dict(d)
    except InputError as e:  # a value of the wrong type: the message names the field
        raise InputError(e.reason, file=str(path), field=e.field) from None
    except OSError as e:
        raise InputError(f"cannot read ({e.strerror or type(e).__name__})", file=str(path)) from None
    except (yaml.YAMLError, ValueError, TypeError) as e:
        raise InputError(str(e).splitlines()[0] if str(e) else type(e).__name__, file=str(path)) from None
