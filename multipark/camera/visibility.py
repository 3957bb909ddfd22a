"""What a camera rig sees of a scene's occupancy: which occupied BEV cells its rays reach.

For scoring and diagnosis only (it reads the scene's polygons): the rig's rays are cast as the camera
sensor renders the scene from its start (:class:`~multipark.planner.camera_sensor.CameraSensor`: the same
look, object heights and mesh), and every first hit on an obstacle is assigned to the obstacle polygon it
lies on. The occupied cells of the truth then fall into three groups (:func:`cell_groups`):

- ``seen``: a ray's first hit lies in the cell (an obstacle's near faces and tops);
- ``hidden``: the cell lies in an obstacle that at least ``min_hits`` rays hit, but no ray hits the cell
  (a car's far side, a wall's thickness): a network can complete it only from what such objects look like;
- ``unseen``: the rest: an obstacle no ray (or too few) reaches, occluded or out of every view.
"""

from __future__ import annotations

import numpy as np
import shapely

from multipark.bev.config import BEVConfig
from multipark.bev.grid import Grid
from multipark.bev.raster import obstacle_cells
from multipark.camera.renderer import cast
from multipark.camera.scene_mesh import EGO, FLOOR, LINE
from multipark.geometry.se2 import to_frame
from multipark.scenes.model import Scene

GROUPS = ("seen", "hidden", "unseen")


def obstacle_hits(sensor, scene: Scene, snap: float = 0.05, depth: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Where the rig's rays first hit an obstacle of ``scene`` rendered from its start.

    Args:
        sensor: a :class:`~multipark.planner.camera_sensor.CameraSensor` (its rig and look seed).
        scene: the scene.
        snap: [m] a hit within this distance of an obstacle polygon lies on it.
        depth: [m] each hit is reported this far beyond the surface along its ray, inside the obstacle, so
            that a hit on a side face falls in the obstacle's own cell, not the free cell the face borders
            (half an OCC cell by default).

    Returns:
        ``(xy, owner)``: ``(N, 2)`` ego-frame points of the hits on obstacles (not the floor, the markings
        or the ego) and ``(N,)`` the index in ``scene.obstacles`` of the obstacle each lies on (−1: none).
    """
    renderer = sensor.renderer()
    _, mesh = renderer.look_and_mesh(scene, sensor.rng(scene.id), scene.start)  # the mesh the images show
    tri, t = cast(mesh, renderer.origins, renderer.directions)
    hit = tri >= 0
    hit[hit] = ~np.isin(mesh.kind[tri[hit]], (FLOOR, LINE, EGO))
    surface = renderer.origins[hit] + t[hit, None] * renderer.directions[hit]
    inner = (renderer.origins[hit] + (t[hit, None] + depth) * renderer.directions[hit])[:, :2]
    owner = np.full(len(surface), -1)
    for k, ob in enumerate(scene.obstacles):
        poly = shapely.buffer(shapely.Polygon(to_frame(scene.start, ob.polygon)), snap)
        owner[(owner < 0) & shapely.contains_xy(poly, surface[:, 0], surface[:, 1])] = k
    return inner, owner


def cell_groups(scene: Scene, occ: np.ndarray, xy: np.ndarray, owner: np.ndarray, bev: BEVConfig,
                mask: np.ndarray, min_hits: int = 3) -> dict[str, np.ndarray]:
    """The occupied cells of ``occ`` within ``mask``, by what the rig sees of them.

    Args:
        scene: the scene whose :func:`obstacle_hits` are ``xy``, ``owner``.
        occ: ``(H, W)`` true occupancy on the grid of ``bev`` in the ego frame of the start (set where >= 0.5).
        bev: its grid (the obstacles' cells are filled as the truth fills them, ``bev.occ_fill``).
        mask: ``(H, W)`` bool, the cells scored.
        min_hits: rays that make an obstacle seen.

    Returns:
        ``{"seen", "hidden", "unseen"}``: ``(H, W)`` bool masks, disjoint, covering the occupied cells.
    """
    grid = Grid.ego(bev, scene.start)
    seen = np.zeros(occ.shape, dtype=bool)
    on = owner >= 0  # a hit on no obstacle polygon (the ego's windows) sees nothing of the truth
    ij, inside = grid.cell_of(xy[on], local=True)
    seen[ij[inside, 0], ij[inside, 1]] = True
    counts = np.bincount(owner[on], minlength=len(scene.obstacles))
    polygons = [np.asarray(ob.polygon, dtype=float) for k, ob in enumerate(scene.obstacles) if counts[k] >= min_hits]
    visible = obstacle_cells(grid, polygons, bev)
    o = (occ >= 0.5) & mask
    return {"seen": o & seen, "hidden": o & ~seen & visible, "unseen": o & ~seen & ~visible}
