"""Inverse perspective mapping: a ground point maps to the BEV cell it lies in."""

import numpy as np
import pytest

from multipark.bev.config import BEVConfig
from multipark.bev.grid import Grid
from multipark.camera.appearance import AppearanceRanges
from multipark.camera.ipm import OUTSIDE, build_ipm, sample_bilinear, stitch
from multipark.camera.projection import project, unproject_camera
from multipark.camera.renderer import RenderConfig, Renderer
from multipark.camera.rig import load_rig
from multipark.scenes.model import Scene, Slot, Target
from tests.helpers import box

SMALL = BEVConfig(x_min=-10.0, x_max=10.0, y_min=-8.0, y_max=8.0, resolution=0.25)  # 80 × 64 cells


@pytest.fixture(scope="module")
def rig():
    return load_rig("default")


@pytest.fixture(scope="module")
def ipm(rig):
    return build_ipm(rig, SMALL)


def test_grid_shapes_and_weights(rig, ipm):
    c, (h, w) = len(rig.cameras), SMALL.shape
    assert ipm.pixels.shape == (c, h, w, 2) and ipm.valid.shape == (c, h, w) and ipm.weights.shape == (c, h, w)
    covered = ipm.covered
    assert covered.mean() > 0.9
    assert np.allclose(ipm.weights.sum(axis=0), covered)
    assert not (ipm.weights > 0)[~ipm.valid].any()


@pytest.mark.parametrize("point", [(6.0, 0.4), (-7.3, -1.1), (2.2, 5.6), (1.3, -6.2), (9.1, 7.4)])
def test_a_ground_point_maps_to_the_cell_it_lies_in(rig, ipm, point):
    grid = Grid.ego(SMALL, (0.0, 0.0, 0.0))
    (i, j), inside = grid.cell_of(np.array(point), local=True)
    assert inside
    c = int(np.argmax(ipm.weights[:, i, j]))
    cam = rig.cameras[c]
    assert ipm.weights[c, i, j] == 1.0 and ipm.valid[c, i, j]
    # the cell's pixel and the point's pixel agree to within the cell's size in the image
    uv, seen = project(cam, np.array([[point[0], point[1], 0.0]]))
    assert seen[0]
    centre = grid.pixel_to_local(np.array([i, j], dtype=float))
    step = project(cam, np.array([[centre[0] + SMALL.resolution, centre[1], 0.0],
                                  [centre[0], centre[1] + SMALL.resolution, 0.0]]))[0]
    cell_px = np.abs(step - ipm.pixels[c, i, j]).max()
    assert np.abs(uv[0] - ipm.pixels[c, i, j]).max() <= cell_px + 1e-6
    # a bright spot on the camera's image at the point's pixel lights that cell of the stitched image
    images = [np.zeros((cm.height, cm.width, 3), dtype=np.uint8) for cm in rig.cameras]
    col, row = np.round(uv[0]).astype(int)
    images[c][max(row - 1, 0):row + 2, max(col - 1, 0):col + 2] = 255
    bev = stitch(images, ipm)
    assert bev[i, j].min() > 100
    lit = np.argwhere(bev[..., 0] > 100)
    assert np.abs(lit - [i, j]).max() <= 12  # nothing lit far from the point


def test_cell_pixels_cast_back_onto_the_cell_centres(rig, ipm):
    centres = Grid.ego(SMALL, (0.0, 0.0, 0.0)).local_centres()
    for c, cam in enumerate(rig.cameras):
        sel = ipm.valid[c]
        d, seen = unproject_camera(cam, ipm.pixels[c][sel].astype(np.float64))
        assert seen.all()
        d = d @ cam.rotation.T  # vehicle frame
        t = -cam.position[2] / d[:, 2]  # down to the floor
        hit = np.asarray(cam.position)[:2] + t[:, None] * d[:, :2]
        assert (t > 0).all() and np.abs(hit - centres[sel]).max() < 1e-3  # float32 pixels


def test_sampling_grid_is_what_grid_sample_reads(rig, ipm):
    torch = pytest.importorskip("torch")
    grid = ipm.sampling_grid()
    assert grid.dtype == np.float32 and grid.shape == ipm.pixels.shape
    inside = ipm.valid[..., None] & (np.abs(grid) <= 1.0)
    assert (inside == ipm.valid[..., None]).all()  # every seen cell lands on its image
    assert (grid[~ipm.valid] == OUTSIDE).all()
    rng = np.random.default_rng(0)
    images = np.stack([rng.integers(0, 256, (cm.height, cm.width, 3)).astype(np.float32) for cm in rig.cameras])
    feats = torch.from_numpy(images).permute(0, 3, 1, 2)  # (C, 3, H_c, W_c)
    sampled = torch.nn.functional.grid_sample(feats, torch.from_numpy(grid), mode="bilinear", align_corners=False,
                                              padding_mode="zeros").permute(0, 2, 3, 1).numpy()
    for c in range(len(rig.cameras)):
        v = ipm.valid[c]
        # away from the outer pixels (where grid_sample pads with zeros and sample_bilinear clamps)
        px = ipm.pixels[c][v]
        hc, wc = rig.cameras[c].shape
        core = (px[:, 0] >= 0) & (px[:, 0] <= wc - 1) & (px[:, 1] >= 0) & (px[:, 1] <= hc - 1)
        want = sample_bilinear(images[c], px[core].astype(np.float64))
        assert np.allclose(sampled[c][v][core], want, atol=1e-2)
        assert np.allclose(sampled[c][~v], 0.0)
    g1 = ipm.sampling_grid(align_corners=True)
    sampled1 = torch.nn.functional.grid_sample(feats, torch.from_numpy(g1), align_corners=True).permute(0, 2, 3, 1)
    c = 0
    core = ipm.valid[c]
    assert np.allclose(sampled1[c].numpy()[core], sample_bilinear(images[c], ipm.pixels[c][core].astype(np.float64)),
                       atol=1e-2)


def test_rendered_markings_appear_in_their_bev_cells(rig, ipm):
    # a slot whose outline runs through cell centres (x = 1.625, 6.625; y = -1.625, -4.375)
    slot = box(4.125, -3.0, 5.0, 2.75)
    scene = Scene(id="marks", difficulty="normal", slot_type="perpendicular", start=np.zeros(3),
                  target=Target(pose=np.array([4.0, -3.0, 0.0]), corners=slot), slots=[Slot(slot, False)],
                  bounds=np.array([-20.0, -20.0, 20.0, 20.0]))
    look = AppearanceRanges(noise_sigma=(0.0, 0.0), floor_texture=(0.0, 0.0), floor_grey=(0.2, 0.4),
                            yellow_line_share=0.0)
    images = Renderer(rig, RenderConfig(appearance=look, draw_ego=False)).render(scene, np.random.default_rng(2))
    bev = stitch(images, ipm).astype(int).sum(axis=2)
    grid = Grid.ego(SMALL, (0.0, 0.0, 0.0))
    near = grid.cell_of(np.array([[1.625, y] for y in np.linspace(-2.0, -4.0, 9)]), local=True)[0]
    side = grid.cell_of(np.array([[x, -1.625] for x in np.linspace(2.0, 5.0, 13)]), local=True)[0]
    inner = grid.cell_of(np.array([[x, y] for x in (2.5, 4.0, 5.5) for y in (-2.5, -3.0, -3.5)]), local=True)[0]
    floor = np.median(bev[inner[:, 0], inner[:, 1]])
    assert np.median(bev[near[:, 0], near[:, 1]]) > floor + 100
    assert np.median(bev[side[:, 0], side[:, 1]]) > floor + 100
