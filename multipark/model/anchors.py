"""Anchors for matching a GT segment to its query class (paper §Implementation Details).

The paper samples anchors uniformly in gear / longitudinal / lateral space instead of
k-means. We read the three axes as:

- **gear**: the segment's own gear picks the query row, so matching is within a gear;
- **longitudinal**: the segment length ``L = N_p · Δs``, anchors at ``n_lon`` lengths uniform
  in ``[anchor_length_min, anchor_length_max]`` (short, middle, long);
- **lateral**: the *steering-signed turn* ``θ = Σ_l κ_l · Δs`` (the heading change divided by
  the gear, so positive means the wheel is turned left in either gear), anchors at ``n_lat``
  turns uniform in ``[+anchor_turn_max, -anchor_turn_max]`` (sharp left, slight left,
  straight, slight right, sharp right).

Both axes are binned independently, so "nearest anchor" in the product space is the nearest
length times the nearest turn: class ``c = lon * n_lat + lat``; class ``n_lon * n_lat`` is
the padding query (no segment).
"""

from __future__ import annotations

import torch
from torch import Tensor

from multipark.model.config import ModelConfig


class AnchorSet:
    """Uniform anchor grid over segment length x steering-signed turn."""

    def __init__(self, config: ModelConfig) -> None:
        self.n_pieces = config.n_pieces
        self.n_lat = config.n_lat
        self.pad_index = config.pad_index
        self.lengths = torch.linspace(config.anchor_length_min, config.anchor_length_max, config.n_lon)
        self.turns = torch.linspace(config.anchor_turn_max, -config.anchor_turn_max, config.n_lat)

    def match(self, ds: Tensor, kappa: Tensor) -> Tensor:
        """Nearest-anchor class of each chunk.

        Args:
            ds: ``(...)`` piece length Δs.
            kappa: ``(..., N_p)`` curvatures.

        Returns:
            ``(...)`` int64 classes in ``[0, n_lon * n_lat)``.
        """
        length = ds * self.n_pieces
        turn = kappa.sum(-1) * ds
        lon = (length.unsqueeze(-1) - self.lengths.to(ds)).abs().argmin(-1)
        lat = (turn.unsqueeze(-1) - self.turns.to(ds)).abs().argmin(-1)
        return lon * self.n_lat + lat

    def describe(self, cls: int) -> str:
        """Human-readable name of a class (for logs and plots)."""
        if cls == self.pad_index:
            return "pad"
        lon_names = {3: ("short", "middle", "long")}.get(len(self.lengths))
        lat_names = {5: ("sharp left", "slight left", "straight", "slight right", "sharp right")}.get(self.n_lat)
        lon, lat = divmod(int(cls), self.n_lat)
        a = lon_names[lon] if lon_names else f"L={float(self.lengths[lon]):.1f}m"
        b = lat_names[lat] if lat_names else f"turn={float(self.turns[lat]):+.2f}rad"
        return f"{a}, {b}"
