"""Camera rigs: the models' projection both ways, the shipped rigs, and refusals of bad rig files."""

import dataclasses
import json
import math

import numpy as np
import pytest

from multipark.camera.projection import camera_to_vehicle, project, rays, rays_seen, unproject_camera
from multipark.camera.rig import Camera, Rig, load_rig, rig_from_dict
from multipark.io.errors import InputError
from multipark.vehicle import DEFAULT_VEHICLE
from tests.helpers import assert_one_line_error
from tests.helpers import run_cli as run


def camera(model: str, *, position=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0), fov: float | None = None) -> Camera:
    return Camera(name="c", model=model, width=64, height=48, fx=40.0, fy=42.0, cx=31.5, cy=23.5,
                  fov_deg=fov or (190.0 if model == "fisheye_equidistant" else 120.0), position=position, rpy=rpy)


@pytest.mark.parametrize("model", ["pinhole", "fisheye_equidistant"])
def test_known_points_land_on_the_model_pixels(model):
    cam = camera(model)
    # straight ahead: the principal point
    uv, seen = project(cam, np.array([[10.0, 0.0, 0.0]]))
    assert seen[0] and np.allclose(uv[0], [31.5, 23.5])
    # 1 m to the right and 2 m up at 10 m: camera frame (1, -2, 10)
    uv, seen = project(cam, np.array([[10.0, -1.0, 2.0]]))
    rho, theta = math.hypot(1.0, 2.0), math.atan2(math.hypot(1.0, 2.0), 10.0)
    mx, my = (1.0 / 10.0, -2.0 / 10.0) if model == "pinhole" else (theta / rho, -2.0 * theta / rho)
    assert seen[0] and np.allclose(uv[0], [31.5 + 40.0 * mx, 23.5 + 42.0 * my])


def test_fisheye_sees_past_ninety_degrees_and_the_pinhole_does_not():
    side = np.array([[-0.2, 3.0, 0.0]])  # left and slightly behind: 94° from a forward axis
    fish, pin = camera("fisheye_equidistant"), camera("pinhole")
    fish = dataclasses.replace(fish, fx=10.0)  # wide enough to put 94° on the image
    uv, seen = project(fish, side)
    assert seen[0] and uv[0, 0] < fish.cx  # left in the image
    assert not project(pin, side)[1][0]
    assert not project(pin, np.array([[-5.0, 0.0, 0.0]]))[1][0]  # behind


@pytest.mark.parametrize("model", ["pinhole", "fisheye_equidistant"])
def test_mounting_pitch_and_yaw(model):
    # 1 m up, pitched 0.3 rad down: the optical axis meets the floor at x = 1 / tan(0.3)
    cam = camera(model, position=(0.5, 0.0, 1.0), rpy=(0.0, 0.3, 0.0))
    uv, seen = project(cam, np.array([[0.5 + 1.0 / math.tan(0.3), 0.0, 0.0]]))
    assert seen[0] and np.allclose(uv[0], [cam.cx, cam.cy])
    # turned to the left: a point 5 m to the left is at the centre, one ahead of it right of centre
    # (a camera looking left has the vehicle's front on its right)
    cam = camera(model, position=(1.0, 1.0, 1.0), rpy=(0.0, 0.0, math.pi / 2))
    uv, seen = project(cam, np.array([[1.0, 6.0, 1.0], [2.0, 6.0, 1.0]]))
    assert seen.all() and np.allclose(uv[0], [cam.cx, cam.cy]) and uv[1, 0] > cam.cx
    # rolled by +90° about the optical axis (right-handed about x forward): the image's x axis points
    # down and its y axis to the left, so a point on the vehicle's right appears above the centre
    cam = camera(model, rpy=(math.pi / 2, 0.0, 0.0))
    uv, _ = project(cam, np.array([[10.0, -1.0, 0.0], [10.0, 0.0, -1.0]]))
    assert np.isclose(uv[0, 0], cam.cx) and uv[0, 1] < cam.cy
    assert uv[1, 0] > cam.cx and np.isclose(uv[1, 1], cam.cy)


@pytest.mark.parametrize("model", ["pinhole", "fisheye_equidistant"])
def test_rays_and_projection_are_inverses(model):
    cam = camera(model, position=(2.0, -0.8, 0.9), rpy=(0.05, 0.6, -1.2))
    d, seen = rays(cam), rays_seen(cam)
    assert d.shape == (48, 64, 3) and np.allclose(np.linalg.norm(d, axis=-1), 1.0)
    rows, cols = np.nonzero(seen)
    for t in (0.5, 7.0):
        pts = np.asarray(cam.position) + t * d[rows, cols]
        uv, ok = project(cam, pts)
        assert ok.all()
        assert np.allclose(uv, np.stack([cols, rows], axis=1), atol=1e-6)
    # and a point's pixel gives back the ray through the point
    rng = np.random.default_rng(0)
    pts = np.asarray(cam.position) + rng.normal(size=(200, 3)) * 5.0
    uv, ok = project(cam, pts)
    back, _ = unproject_camera(cam, uv[ok])
    through = camera_to_vehicle(cam, back) - np.asarray(cam.position)
    want = pts[ok] - np.asarray(cam.position)
    assert ok.sum() > 20
    assert np.allclose(through, want / np.linalg.norm(want, axis=1, keepdims=True), atol=1e-9)


def test_shipped_rigs():
    rig = load_rig("default")
    assert rig.names == ("front", "rear", "left", "right")
    v = DEFAULT_VEHICLE
    for cam in rig.cameras:
        assert cam.model == "fisheye_equidistant" and cam.width * cam.height <= 160 * 96
        assert 0.5 <= cam.position[2] <= 1.0 and cam.rpy[1] > 0  # production heights, looking down
        x, y, _ = cam.position  # on the body's outline, just outside it
        outside = x > v.wheelbase + v.front_overhang or x < -v.rear_overhang or abs(y) > v.width / 2
        assert outside and -v.rear_overhang - 0.1 < x < v.wheelbase + v.front_overhang + 0.1 and abs(y) < v.width / 2 + 0.1
    paper = load_rig("paper")
    assert paper.names == rig.names and all(c.width >= 640 for c in paper.cameras)
    assert rig_from_dict(rig.to_dict()) == rig


def _rig_dict() -> dict:
    return load_rig("default").to_dict()


@pytest.mark.parametrize("edit, field", [
    (lambda d: d.update(version=2), "version"),
    (lambda d: d.pop("version"), "version"),
    (lambda d: d.update(extra=1), "extra"),
    (lambda d: d.update(cameras=[]), "cameras"),
    (lambda d: d["cameras"][1].update(width=5000), "cameras[1].width"),
    (lambda d: d["cameras"][1].update(height=96.5), "cameras[1].height"),
    (lambda d: d["cameras"][0].update(fx=-3.0), "cameras[0].fx"),
    (lambda d: d["cameras"][0].update(fy="wide"), "cameras[0].fy"),
    (lambda d: d["cameras"][2].update(model="orthographic"), "cameras[2].model"),
    (lambda d: d["cameras"][2].update(fov_deg=400.0), "cameras[2].fov_deg"),
    (lambda d: d["cameras"][3].update(position=[1.0, 2.0]), "cameras[3].position"),
    (lambda d: d["cameras"][3].update(rpy=[0.0, 1e9, 0.0]), "cameras[3].rpy[1]"),
    (lambda d: d["cameras"][3].update(name="front"), "cameras[3].name"),
    (lambda d: d["cameras"][0].pop("cy"), "cameras[0].cy"),
    (lambda d: d["cameras"][0].update(lens=1), "cameras[0].lens"),
    (lambda d: [c.update(width=4096, height=4096) for c in d["cameras"]], "cameras"),  # 67 M pixels in all
])
def test_bad_rigs_are_refused_naming_file_and_field(tmp_path, edit, field):
    d = _rig_dict()
    edit(d)
    path = tmp_path / "rig.json"
    path.write_text(json.dumps(d))
    with pytest.raises(InputError) as e:
        load_rig(path)
    msg = str(e.value)
    assert str(path) in msg and repr(field) in msg and "\n" not in msg


def test_non_finite_and_malformed_rig_files(tmp_path):
    path = tmp_path / "rig.yaml"
    path.write_text("version: 1\ncameras:\n  - {name: a, model: pinhole, width: 8, height: 8, fx: .nan, fy: 1, "
                    "cx: 4, cy: 4, fov_deg: 90, position: [0, 0, 1], rpy: [0, 0, 0]}\n")
    with pytest.raises(InputError, match=r"cameras\[0\]\.fx.*finite"):
        load_rig(path)
    path.write_text("version: 1\ncameras: [\n")
    with pytest.raises(InputError, match="malformed YAML"):
        load_rig(path)
    with pytest.raises(InputError, match="no such rig file"):
        load_rig(tmp_path / "missing.yaml")
    with pytest.raises(InputError, match="is a directory"):
        load_rig(tmp_path)


def test_render_refuses_a_bad_rig_in_one_line(capsys, tmp_path):
    d = _rig_dict()
    d["cameras"][0]["width"] = 0
    path = tmp_path / "rig.json"
    path.write_text(json.dumps(d))
    line = assert_one_line_error(*run(capsys, "render", "x.json", "--out", tmp_path / "o", "--rig", path)[::2])
    assert str(path) in line and "cameras[0].width" in line


def test_rig_is_a_value():
    rig = Rig(cameras=(camera("pinhole"),))
    assert rig.camera("c").model == "pinhole"
    assert np.allclose(rig.cameras[0].rotation @ rig.cameras[0].rotation.T, np.eye(3))
