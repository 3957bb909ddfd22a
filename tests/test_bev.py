"""BEV grid geometry, rasterisation, ESDF and bilinear lookup."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import shapely
from scipy.ndimage import binary_dilation, binary_erosion

from multipark.bev import (
    BEVConfig,
    BEVExtentWarning,
    Grid,
    bilinear,
    draw_outlines,
    fill_polygons,
    render_bev,
    signed_distance,
    touch_polygons,
)
from multipark.geometry.se2 import transform_points
from multipark.scenes.model import Obstacle, Scene, Slot, Target
from tests.helpers import box, simple_scene


def _scene_with(obstacles: list[np.ndarray], start, target_corners: np.ndarray | None = None,
                slots: list[np.ndarray] | None = None, sid: str = "bev-test") -> Scene:
    corners = box(0.0, 0.0, 2.5, 5.3) if target_corners is None else target_corners
    return Scene(id=sid, difficulty="normal", slot_type="unknown", start=np.asarray(start, dtype=float),
                 target=Target(pose=np.zeros(3), corners=corners),
                 slots=[Slot(corners=s, occupied=False) for s in (slots or [])],
                 obstacles=[Obstacle("box", p) for p in obstacles], bounds=np.array([-50.0, -50.0, 50.0, 50.0]))


def _random_polygon(rng: np.random.Generator, centre, radius: float, k: int) -> np.ndarray:
    """A random star-shaped (generally concave) simple polygon."""
    ang = np.sort(rng.uniform(0.0, 2.0 * np.pi, k))
    r = radius * rng.uniform(0.3, 1.0, k)
    return np.asarray(centre) + np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)


# ---------------------------------------------------------------------------- grid
def test_grid_shapes_and_layouts():
    ego = Grid.ego(BEVConfig(), [3.0, -2.0, 0.7])
    assert ego.shape == (200, 160)
    assert Grid.ego(BEVConfig.paper(), np.zeros(3)).shape == (800, 400)
    # BEV layout: pixel (0, 0) is the front-left corner cell.
    np.testing.assert_allclose(ego.pixel_to_local([0.0, 0.0]), [19.9, 15.9])
    np.testing.assert_allclose(ego.pixel_to_local([199.0, 159.0]), [-19.9, -15.9])
    world = Grid.world([-10.0, -5.0, 10.0, 5.05], 0.5)
    assert world.shape == (21, 40)  # rows along y (grown to whole cells), columns along x
    np.testing.assert_allclose(world.pixel_to_world([0.0, 0.0]), [-9.75, -4.75])
    np.testing.assert_allclose(world.pixel_to_world([2.0, 0.0]), [-9.75, -3.75])  # row = y ascending
    np.testing.assert_allclose(world.pixel_to_world([0.0, 2.0]), [-8.75, -4.75])  # col = x ascending


@pytest.mark.parametrize("grid", [Grid.ego(BEVConfig(), [3.0, -2.0, 0.7]), Grid.world([-10, -5, 10, 5], 0.25)])
def test_grid_round_trip_and_cells(grid: Grid):
    rng = np.random.default_rng(1)
    pts = rng.uniform(-8.0, 8.0, (50, 2))
    np.testing.assert_allclose(grid.pixel_to_world(grid.world_to_pixel(pts)), pts, atol=1e-9)
    centres = grid.world_centres()
    assert centres.shape == grid.shape + (2,)
    cell, inside = grid.cell_of(centres[3:6, 7:9])
    assert inside.all()
    np.testing.assert_array_equal(cell[..., 0], np.arange(3, 6)[:, None] + 0 * cell[..., 1])
    np.testing.assert_array_equal(cell[..., 1], np.arange(7, 9)[None, :] + 0 * cell[..., 0])
    _, inside = grid.cell_of(np.array([[1e3, 1e3]]))
    assert not inside.any()


# ---------------------------------------------------------------------------- fills
def test_obstacle_ahead_left_lands_upper_left_at_exact_pixels():
    pose = np.array([10.0, 5.0, np.pi / 2])
    square_ego = box(8.0, 6.0, 2.0, 2.0) + 0.05  # x in [7.05, 9.05], y in [5.05, 7.05]: off the centres
    scene = _scene_with([transform_points(pose, square_ego)], pose, target_corners=transform_points(pose, box(5, -3, 2.5, 5.3)))
    occ = render_bev(scene)["occ"]
    expected = np.zeros((200, 160), dtype=np.float32)
    # row i has centre x = 19.9 - 0.2 i, column j has centre y = 15.9 - 0.2 j
    expected[55:65, 45:55] = 1.0
    np.testing.assert_array_equal(occ, expected)
    rows, cols = np.nonzero(occ)
    assert rows.max() < 100 and cols.max() < 80  # upper-left quadrant: ahead and to the left


@pytest.mark.parametrize("grid", [Grid.ego(BEVConfig(), [1.0, 2.0, 2.3]), Grid.world([-12, -9, 12, 9], 0.15)])
def test_fill_matches_shapely_on_random_concave_polygons(grid: Grid):
    rng = np.random.default_rng(7)
    polys = [_random_polygon(rng, rng.uniform(-9, 9, 2), rng.uniform(0.5, 4.0), int(rng.integers(3, 12)))
             for _ in range(12)]
    got = fill_polygons(grid, polys)
    c = grid.world_centres()
    ref = np.zeros(grid.shape, dtype=bool)
    for p in polys:
        ref |= shapely.contains_xy(shapely.Polygon(p), c[..., 0], c[..., 1])
    assert ref.sum() > 500
    np.testing.assert_array_equal(got, ref)


def test_fill_uses_even_odd_rule():
    grid = Grid.world([-5.0, -5.0, 5.0, 5.0], 0.1)
    ang = np.pi / 2 + np.arange(5) * 4.0 * np.pi / 5.0  # pentagram: every second vertex
    star = 4.0 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    m = fill_polygons(grid, [star])
    i, j = np.round(grid.world_to_pixel(np.array([[0.03, 0.02], [0.0, 2.5]]))).astype(int).T
    assert not m[i[0], j[0]]  # the centre pentagon is crossed twice: outside
    assert m[i[1], j[1]]  # a point of the star: inside


def test_fill_polygon_partly_off_raster_and_empty_input():
    grid = Grid.world([0.0, 0.0, 4.0, 2.0], 0.5)
    m = fill_polygons(grid, [box(4.0, 1.0, 2.1, 10.0)])  # x in [2.95, 5.05], all rows
    assert m[:, 6:].all() and not m[:, :6].any()
    assert not fill_polygons(grid, []).any()
    assert not fill_polygons(grid, [box(100.0, 100.0, 1.0, 1.0)]).any()


def test_outline_is_a_ring_of_line_width():
    corners = box(0.02, 0.03, 2.5, 5.3)
    for config, pixels in ((BEVConfig(), 1), (BEVConfig.paper(), 3)):
        grid = Grid.ego(config, np.zeros(3))
        ring = draw_outlines(grid, [corners], 0.15)
        filled = fill_polygons(grid, [corners])
        assert ring.any()
        inner = fill_polygons(grid, [box(0.02, 0.03, 2.5 - 0.5, 5.3 - 0.5)])
        assert not (ring & inner).any()  # the inside stays clear
        # the outline crosses the x axis on both long sides with about the line width
        row = int(np.round(grid.local_to_pixel([0.03, 0.0])[0]))
        assert abs(int(ring[row].sum()) - 2 * pixels) <= 2
        # every boundary cell of the filled slot is on the outline or next to it
        edge = filled & ~binary_erosion(filled)
        assert edge.sum() > 50 and binary_dilation(ring)[edge].all()


def test_touch_keeps_tiny_and_thin_polygons():
    grid = Grid.world([0.0, 0.0, 4.0, 4.0], 0.2)
    # a 4 cm diamond on the corner between four cells: no centre within reach of its outline
    tiny = np.array([[1.22, 1.203], [1.2, 1.223], [1.18, 1.203], [1.2, 1.183]])
    assert not fill_polygons(grid, [tiny]).any()
    assert not draw_outlines(grid, [tiny], grid.resolution).any()
    touched = touch_polygons(grid, [tiny])
    assert 1 <= touched.sum() <= 4
    assert (np.linalg.norm(grid.world_centres()[touched] - [1.2, 1.2], axis=1) < 0.15).all()
    a, b = np.array([0.3, 0.35]), np.array([3.7, 3.3])
    t = (b - a) / np.linalg.norm(b - a)
    n = 0.02 * np.array([-t[1], t[0]])
    wall = np.array([a - n, b - n, b + n, a + n])  # 4 cm thick, slanted
    touched = touch_polygons(grid, [wall])
    cols = np.unique(np.nonzero(touched)[1])
    first, last = np.round(grid.world_to_pixel(np.array([a, b]))[:, 1]).astype(int)
    np.testing.assert_array_equal(cols, np.arange(first, last + 1))  # no gap along the wall
    centres = grid.world_centres()[touched]
    off = np.abs((centres - a) @ np.array([-t[1], t[0]]))
    assert off.max() < 1.2 * grid.resolution  # and nothing far from it
    assert fill_polygons(grid, [wall]).sum() < touched.sum()


# ---------------------------------------------------------------------------- esdf and lookup
def test_esdf_sign_and_magnitude():
    grid = Grid.world([-10.0, -10.0, 10.0, 10.0], 0.1)
    occ = fill_polygons(grid, [box(0.0, 0.0, 4.0, 4.0)])  # edges at +-2
    esdf = signed_distance(occ, grid.resolution)
    assert esdf.dtype == np.float32 and esdf.shape == grid.shape
    assert (esdf[occ] < 0).all() and (esdf[~occ] > 0).all()
    for d in (0.5, 1.7, 4.0):
        got = bilinear(grid, esdf, np.array([[2.0 + d, 0.0], [0.0, -2.0 - d]]))
        np.testing.assert_allclose(got, d, atol=0.06)
    diag = bilinear(grid, esdf, np.array([[4.0, 5.0]]))  # nearest point is the corner (2, 2)
    np.testing.assert_allclose(diag, np.hypot(2.0, 3.0), atol=0.08)
    np.testing.assert_allclose(bilinear(grid, esdf, np.array([[0.0, 0.0], [1.0, 0.3]])), [-2.0, -1.0], atol=0.06)
    assert (signed_distance(np.zeros((4, 5), bool), 0.2) > 0).all()


def test_bilinear_reproduces_linear_fields_and_handles_the_border():
    grid = Grid.ego(BEVConfig(), [2.0, 1.0, 0.4])
    c = grid.local_centres()
    field = 0.3 * c[..., 0] - 1.2 * c[..., 1] + 4.0
    rng = np.random.default_rng(3)
    pts = rng.uniform([-19.0, -15.0], [19.0, 15.0], (200, 2))
    np.testing.assert_allclose(bilinear(grid, field, pts, local=True), 0.3 * pts[:, 0] - 1.2 * pts[:, 1] + 4.0,
                               atol=1e-9)
    far = np.array([[100.0, 0.0], [0.0, -100.0]])
    np.testing.assert_allclose(bilinear(grid, field, far, local=True, fill=-7.0), -7.0)
    np.testing.assert_allclose(bilinear(grid, field, far, local=True),
                               [0.3 * 19.9 + 4.0, 1.2 * 15.9 + 4.0])  # border replicated


# ---------------------------------------------------------------------------- scene rasters
@pytest.mark.parametrize("config", [BEVConfig(), BEVConfig.paper()])
def test_render_bev_shapes_dtypes_and_contents(config: BEVConfig):
    scene = simple_scene()
    with warnings.catch_warnings():
        warnings.simplefilter("error", BEVExtentWarning)
        out = render_bev(scene, config=config)
    assert set(out) == {"occ", "psd", "target", "esdf"}
    for v in out.values():
        assert v.shape == config.shape and v.dtype == np.float32
    for k in ("occ", "psd", "target"):
        assert set(np.unique(out[k])) <= {0.0, 1.0} and out[k].sum() > 0
    # the target raster has the slot's area (2.8 m x 5.3 m)
    assert abs(out["target"].sum() * config.resolution ** 2 - 2.8 * 5.3) < 0.1 * 2.8 * 5.3
    assert (out["esdf"][out["occ"] > 0] < 0).all() and (out["esdf"][out["occ"] == 0] > 0).all()
    assert "esdf" not in render_bev(scene, config=config, with_esdf=False)


def test_psd_holds_target_outline_without_slots_and_warns_outside_extent():
    pose = np.zeros(3)
    scene = _scene_with([], pose, target_corners=box(5.0, 3.0, 2.5, 5.3))
    assert not scene.slots
    out = render_bev(scene)
    assert out["psd"].sum() > 0 and out["occ"].sum() == 0
    rim = binary_dilation(out["target"] > 0, np.ones((3, 3))) & ~binary_erosion(out["target"] > 0)
    assert rim[out["psd"] > 0].all()  # the outline rims the filled slot
    far = _scene_with([], pose, target_corners=box(19.5, 0.0, 2.5, 5.3), sid="far-scene-007")
    with pytest.warns(BEVExtentWarning, match="far-scene-007"):
        render_bev(far)
    # another pose sees the same world differently
    moved = render_bev(scene, pose=np.array([5.0, 3.0, 0.0]))
    i, j = np.argwhere(moved["target"] > 0).mean(axis=0)
    assert abs(i - 99.5) < 1.0 and abs(j - 79.5) < 1.0  # the slot is centred on the ego


def test_cover_fill_marks_every_cell_a_polygon_touches():
    """The 'cover' OCC fill is conservative: no cell that an obstacle touches is left free."""
    import shapely

    from multipark.bev.config import BEVConfig
    from multipark.bev.grid import Grid
    from multipark.bev.raster import cover_polygons, fill_polygons

    rng = np.random.default_rng(3)
    grid = Grid.ego(BEVConfig(), np.zeros(3))
    centres = grid.local_centres()
    r = 0.5 * grid.resolution
    missed_by_centre_fill = 0
    for _ in range(40):
        c = rng.uniform(-4, 4, 2)
        w, h = rng.uniform(0.05, 1.5, 2)
        a = rng.uniform(0, np.pi)
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        poly = (np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2) @ rot.T + c
        cover = cover_polygons(grid, [poly], local=True)
        centre = fill_polygons(grid, [poly], local=True)
        assert (cover >= centre).all()
        shape = shapely.Polygon(poly)
        near = np.argwhere(np.abs(centres - c).max(-1) < 2.0)
        boxes = shapely.box(centres[near[:, 0], near[:, 1], 0] - r, centres[near[:, 0], near[:, 1], 1] - r,
                            centres[near[:, 0], near[:, 1], 0] + r, centres[near[:, 0], near[:, 1], 1] + r)
        touched = shapely.intersects(boxes, shape) & ~shapely.touches(boxes, shape)
        assert cover[near[touched, 0], near[touched, 1]].all()
        missed_by_centre_fill += int((~centre[near[touched, 0], near[touched, 1]]).sum())
    assert missed_by_centre_fill > 0  # the centre fill does leave touched cells free
