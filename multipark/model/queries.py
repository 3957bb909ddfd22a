"""Semi-anchor parking queries (paper Eq. 4).

``Q0 = cat(Q_lon ⊕ Q_lat, Q_pad) ⊕ Q_gear ∈ R^{N_g x N_q x D}`` with ``⊕`` broadcast addition:
query ``c = lon * n_lat + lat`` of gear ``g`` is ``Q_lon[lon] + Q_lat[lat] + Q_gear[g]``, and the
last query of each gear (``c = n_lon * n_lat``) is ``Q_pad + Q_gear[g]``. Gear row 0 is
forward (+1), row 1 backward (-1).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from multipark.model.config import ModelConfig

N_GEARS = 2  # gear rows: 0 forward, 1 backward


def gear_row(gear: Tensor) -> Tensor:
    """Gear ``+1 / -1`` -> query row ``0 / 1`` (int64)."""
    return (gear < 0).long()


def row_gear(row: Tensor) -> Tensor:
    """Query row ``0 / 1`` -> gear ``+1 / -1`` (same dtype as ``row``)."""
    return 1 - 2 * row


class SemiAnchorQueries(nn.Module):
    """Learnable factorised queries: gear, longitudinal, lateral and padding embeddings."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        d = config.d_model
        self.q_gear = nn.Parameter(torch.randn(N_GEARS, d) * 0.5)
        self.q_lon = nn.Parameter(torch.randn(config.n_lon, d) * 0.5)
        self.q_lat = nn.Parameter(torch.randn(config.n_lat, d) * 0.5)
        self.q_pad = nn.Parameter(torch.randn(1, d) * 0.5)

    def forward(self) -> Tensor:
        """Returns ``Q0`` ``(N_g, N_q, D)``."""
        d = self.q_lon.shape[-1]
        lon_lat = (self.q_lon[:, None, :] + self.q_lat[None, :, :]).reshape(-1, d)  # (n_lon*n_lat, D)
        content = torch.cat([lon_lat, self.q_pad], dim=0)  # (N_q, D)
        return content[None, :, :] + self.q_gear[:, None, :]
