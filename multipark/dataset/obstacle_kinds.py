"""Which kind of obstacle each OCC cell belongs to: labels for weighting the OCC loss by kind.

The OCC truth (:func:`multipark.bev.raster.render_bev`) marks every obstacle's cells alike. The camera
mode's heads find the parked cars' cells far more often than the walls', curbs', pillars' and boxes'
(``docs/benchmarks/camera_visibility.md``), which are a quarter of the occupied cells; ``loss.occ_kind_weight``
gives those cells more weight in the OCC loss, and needs to know which they are. :func:`kind_raster`
fills each kind's polygons exactly as the OCC truth fills them (``BEVConfig.occ_fill``), so its nonzero
cells are the truth's occupied cells. Labels read the scene: they serve training only.
"""

from __future__ import annotations

import numpy as np

from multipark.bev.config import BEVConfig
from multipark.bev.grid import Grid
from multipark.bev.raster import obstacle_cells
from multipark.scenes.model import OBSTACLE_KINDS, Scene

FREE = 0  # the code of a cell no obstacle fills; obstacle kind k (OBSTACLE_KINDS[k]) is k + 1
CAR = OBSTACLE_KINDS.index("car") + 1


def kind_raster(scene: Scene, start, bev: BEVConfig) -> np.ndarray:
    """``(H, W)`` uint8: per cell of the BEV grid in the ego frame of ``start``, 0 for free or the code
    ``k + 1`` of the kind ``OBSTACLE_KINDS[k]`` of the obstacle filling it (where two kinds overlap, the one
    later in ``OBSTACLE_KINDS``: a pillar beside a car keeps its cells)."""
    grid = Grid.ego(bev, np.asarray(start, dtype=float).reshape(3))
    out = np.zeros(grid.shape, dtype=np.uint8)
    for k, kind in enumerate(OBSTACLE_KINDS):
        polygons = [ob.polygon for ob in scene.obstacles if ob.kind == kind]
        if polygons:
            out[obstacle_cells(grid, polygons, bev)] = k + 1
    return out
