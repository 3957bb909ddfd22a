"""Coordinate tokens of ParkingE2E: uniform bins over the BEV extent for x and for y.

A path of ``P`` points is the sequence ``[BOS, x_1, y_1, …, x_P, y_P, EOS]``; coordinate
tokens are bin indices ``0 … n_bins - 1`` (the same ids for x and y, told apart by their
position in the sequence), then ``BOS``, ``EOS`` and ``PAD``. x spans the raster's rows
``[bev_x_max - H·res, bev_x_max]``, y its columns ``[bev_y_max - W·res, bev_y_max]``;
values outside are clipped to the border bins. TransParking uses one stream per axis instead
(:meth:`CoordTokenizer.encode_axis`).
"""

from __future__ import annotations

import torch
from torch import Tensor

from multipark.model.config import ModelConfig


class CoordTokenizer:
    """Uniform x / y bins of a model config's BEV extent."""

    def __init__(self, config: ModelConfig) -> None:
        self.n_bins = config.coord_bins
        self.bos, self.eos, self.pad = self.n_bins, self.n_bins + 1, self.n_bins + 2
        self.vocab = self.n_bins + 3
        self.lo = (config.bev_x_max - config.bev_height * config.bev_resolution,
                   config.bev_y_max - config.bev_width * config.bev_resolution)
        self.hi = (config.bev_x_max, config.bev_y_max)

    def to_bins(self, v: Tensor, axis: int) -> Tensor:
        """Metres ``(...)`` along axis 0 (x) or 1 (y) -> bin ids ``(...)`` int64."""
        lo, hi = self.lo[axis], self.hi[axis]
        return ((v - lo) / (hi - lo) * self.n_bins).floor().long().clamp(0, self.n_bins - 1)

    def to_metres(self, bins: Tensor, axis: int) -> Tensor:
        """Bin ids ``(...)`` -> bin-centre metres ``(...)`` float."""
        lo, hi = self.lo[axis], self.hi[axis]
        return lo + (bins.float() + 0.5) * (hi - lo) / self.n_bins

    def encode(self, points: Tensor) -> Tensor:
        """``(B, P, 2)`` points -> ``(B, 2P + 2)`` sequences ``[BOS, x_1, y_1, …, EOS]``."""
        b, p, _ = points.shape
        xy = torch.stack([self.to_bins(points[..., 0], 0), self.to_bins(points[..., 1], 1)], dim=-1).reshape(b, 2 * p)
        bos = xy.new_full((b, 1), self.bos)
        eos = xy.new_full((b, 1), self.eos)
        return torch.cat([bos, xy, eos], dim=1)

    def encode_axis(self, values: Tensor, axis: int) -> Tensor:
        """``(B, P)`` values along one axis -> ``(B, P + 2)`` stream ``[BOS, v_1, …, v_P, EOS]`` (TransParking)."""
        bins = self.to_bins(values, axis)
        return torch.cat([bins.new_full((bins.shape[0], 1), self.bos), bins,
                          bins.new_full((bins.shape[0], 1), self.eos)], dim=1)

    def decode(self, seq: Tensor) -> list[Tensor]:
        """Generated sequences ``(B, T)`` (``BOS`` first) -> per path ``(n, 2)`` points up to ``EOS``.

        A trailing x without its y is dropped.
        """
        paths = []
        for row in seq[:, 1:]:
            stop = (row == self.eos) | (row == self.pad)
            n = int(stop.nonzero()[0, 0]) if bool(stop.any()) else row.numel()
            body = row[: n - n % 2].view(-1, 2)
            paths.append(torch.stack([self.to_metres(body[:, 0], 0), self.to_metres(body[:, 1], 1)], dim=-1))
        return paths
