"""The renderer draws the scene where the rig projects it; ``multipark render`` writes the images."""

import json

import numpy as np
import pytest

from multipark.camera.appearance import AppearanceRanges
from multipark.camera.projection import project
from multipark.camera.renderer import RenderConfig, Renderer
from multipark.camera.rig import load_rig
from multipark.camera.scene_mesh import GeometryRanges, triangulate
from multipark.scenes.model import Obstacle, Scene, Slot, Target
from tests.helpers import assert_one_line_error, box, scene_dict
from tests.helpers import run_cli as run

# a fixed look without noise, texture or vignette, so that two renders differ only where the scene does
STILL = RenderConfig(
    appearance=AppearanceRanges(noise_sigma=(0.0, 0.0), floor_texture=(0.0, 0.0), vignette=(0.0, 0.0),
                                camera_exposure_sigma=0.0, floor_grey=(0.2, 0.45), yellow_line_share=0.0),
    geometry=GeometryRanges(box_height=(0.8, 0.8)), draw_ego=False)
BOX = (6.0, 1.0, 1.0, 1.0)  # centre x, y, size x, y [m] in the world (= ego frame at the origin)


def floor_scene(obstacles=(), slots=()) -> Scene:
    return Scene(id="one-box", difficulty="normal", slot_type="perpendicular", start=np.zeros(3),
                 target=Target(pose=np.array([10.0, -5.0, 0.0]), corners=box(10.0, -5.0, 5.0, 2.5)),
                 slots=list(slots), obstacles=list(obstacles), bounds=np.array([-20.0, -20.0, 20.0, 20.0]))


@pytest.fixture(scope="module")
def renderer():
    return Renderer(load_rig("default"), STILL)


def test_one_box_renders_where_the_rig_projects_it(renderer):
    with_box = floor_scene([Obstacle("box", box(*BOX))])
    a = renderer.render(with_box, np.random.default_rng(3))
    b = renderer.render(floor_scene(), np.random.default_rng(3))
    cam = renderer.rig.camera("front")
    img_a, img_b = a["front"].astype(int), b["front"].astype(int)
    # the box's centre (half its height) lands on a box pixel: it differs from the floor there
    uv, seen = project(cam, np.array([[BOX[0], BOX[1], 0.4]]))
    assert seen[0]
    col, row = np.round(uv[0]).astype(int)
    assert np.abs(img_a[row, col] - img_b[row, col]).sum() > 30
    # every pixel that changed lies within the projection of the box's corners (one pixel margin)
    x0, x1, y0, y1 = BOX[0] - 0.5, BOX[0] + 0.5, BOX[1] - 0.5, BOX[1] + 0.5
    corners = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (0.0, 0.8)])
    uv, ok = project(cam, corners)
    assert ok.all()
    rows, cols = np.nonzero(np.abs(img_a - img_b).sum(axis=2) > 0)
    assert len(rows) > 20
    assert cols.min() >= uv[:, 0].min() - 1 and cols.max() <= uv[:, 0].max() + 1
    assert rows.min() >= uv[:, 1].min() - 1 and rows.max() <= uv[:, 1].max() + 1
    # and a floor point far from the box looks the same with and without it
    uv, seen = project(cam, np.array([[BOX[0], BOX[1] - 4.0, 0.0]]))
    col, row = np.round(uv[0]).astype(int)
    assert seen[0] and np.array_equal(img_a[row, col], img_b[row, col])
    # the box sits in front: the rear camera does not see it
    assert np.array_equal(a["rear"], b["rear"])


def test_painted_lines_are_brighter_than_the_floor(renderer):
    slot = Slot(corners=box(8.0, -2.0, 5.0, 2.6), occupied=False)
    img = renderer.render(floor_scene(slots=[slot]), np.random.default_rng(1))["front"].astype(int)
    cam = renderer.rig.camera("front")
    # on the slot's near edge (x = 5.5 m), on its left side (y = -0.7 m), and in its middle
    uv, seen = project(cam, np.array([[5.5, -2.0, 0.0], [7.0, -0.7, 0.0], [8.0, -2.0, 0.0]]))
    assert seen.all()
    (c0, r0), (c1, r1), (c2, r2) = np.round(uv).astype(int)
    floor = img[r2, c2].sum()
    for c, r in ((c0, r0), (c1, r1)):  # the brightest pixel next to the projected line point
        assert img[r - 1:r + 2, c - 1:c + 2].sum(axis=2).max() > floor + 60


def test_images_are_seeded_and_the_look_varies():
    r = Renderer(load_rig("default"))
    scene = floor_scene([Obstacle("car", box(6.0, 3.0, 4.6, 1.9)), Obstacle("pillar", box(2.0, -3.0, 0.6, 0.6))])
    a, b = r.render(scene, np.random.default_rng(5)), r.render(scene, np.random.default_rng(5))
    c = r.render(scene, np.random.default_rng(6))
    assert list(a) == ["front", "rear", "left", "right"]
    for name, img in a.items():
        cam = r.rig.camera(name)
        assert img.shape == (cam.height, cam.width, 3) and img.dtype == np.uint8
        assert np.array_equal(img, b[name])
        assert img[0, 0].sum() == 0  # the corner lies outside the fisheye's circle: black
    assert any(np.abs(a[n].astype(int) - c[n].astype(int)).mean() > 3 for n in a)


def test_render_at_another_pose_moves_the_view(renderer):
    scene = floor_scene([Obstacle("box", box(*BOX))])
    at_start = renderer.render(scene, np.random.default_rng(0))["front"]
    # turned around, the box is behind: the front image is the empty floor's
    turned = renderer.render(scene, np.random.default_rng(0), pose=[0.0, 0.0, np.pi])["front"]
    empty = renderer.render(floor_scene(), np.random.default_rng(0))["front"]
    assert not np.array_equal(at_start, empty)
    assert np.array_equal(turned, empty)


def test_non_convex_caps_are_triangulated():
    ring = np.array([[0, 0], [4, 0], [4, 1], [1, 1], [1, 3], [0, 3]], dtype=float)  # an L
    for r in (ring, ring[::-1]):
        tris = triangulate(r)
        assert tris.shape == (4, 3)
        p = r[tris]
        area = 0.5 * np.abs((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
                            - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
        assert np.isclose(area.sum(), 6.0)


def test_render_command_writes_pngs_and_refuses_bad_input(capsys, tmp_path):
    scenes = tmp_path / "scenes.json"
    scenes.write_text(json.dumps({"version": 1, "scenes": [scene_dict("a/b"), scene_dict("a_b")]}))
    out = tmp_path / "out"
    code, stdout, err = run(capsys, "render", scenes, "--out", out, "--seed", "2", "--no-progress")
    assert code == 0, err
    assert "rendered 2 scenes" in stdout
    for folder in ("a_b", "a_b-2"):
        for name in ("front", "rear", "left", "right", "ipm"):
            assert (out / folder / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((out / "rig.json").read_text())["version"] == 1
    assert_one_line_error(*run(capsys, "render", tmp_path / "missing.json", "--out", out)[::2])
    assert_one_line_error(*run(capsys, "render", scenes, "--out", scenes)[::2])  # a file, not a folder
    assert_one_line_error(*run(capsys, "render", scenes, "--out", out, "--rig", "nosuchrig")[::2])


def test_show_puts_the_cameras_beside_the_scene(capsys, tmp_path):
    scenes = tmp_path / "scenes.json"
    scenes.write_text(json.dumps({"version": 1, "scenes": [scene_dict()]}))
    out = tmp_path / "show.png"
    code, _, err = run(capsys, "show", scenes, "--cameras", "--seed", "1", "--out", out)
    assert code == 0, err
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert_one_line_error(*run(capsys, "show", scenes, "--cameras", "--rig", tmp_path / "no.yaml", "--out", out)[::2])
