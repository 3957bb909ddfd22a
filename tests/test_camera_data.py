"""Camera data: rendered sample images beside the shards — resume, damage, determinism, the torch Dataset."""

import json
import shutil
import zipfile

import numpy as np
import pytest
import torch

from multipark.camera.jpeg import decode_jpeg, encode_jpeg
from multipark.camera.renderer import Renderer
from multipark.dataset.camera_engine import build_camera_data
from multipark.dataset.camera_files import camera_path, image_seed, member_name, read_camera_manifest
from multipark.dataset.camera_images import JpegStore
from multipark.dataset.config import DatasetConfig
from multipark.dataset.engine import build_dataset
from multipark.dataset.shards import read_shard
from multipark.dataset.torch_dataset import ShardDataset
from multipark.io.errors import InputError
from multipark.io.scene_io import scene_from_dict
from tests.camera_helpers import tiny_rig, write_tiny_rig
from tests.helpers import assert_one_line_error
from tests.helpers import run_cli as run

CFG = DatasetConfig(scenes=2, seed=3, shard_size=1, difficulty_mix={"normal": 1.0}, type_mix={"perpendicular": 1.0},
                    along_starts=0, shift_starts=False)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """A two-shard dataset with its camera images (the tiny rig)."""
    root = tmp_path_factory.mktemp("camdata") / "d"
    build_dataset(root, CFG, workers=1, progress=False)
    summary = build_camera_data(root, rig=tiny_rig(), progress=False, report=None)
    return root, summary


def _lines():
    lines: list[str] = []
    return lines, lines.append


def test_images_are_rendered_at_each_samples_start(data):
    root, summary = data
    assert summary["files_written"] == 2 and summary["files_present"] == 0 and summary["files_replaced"] == 0
    n = sum(len(read_shard(root, k)["samples"]) for k in range(2))
    assert summary["samples_rendered"] == n == summary["samples"] and summary["bytes"] > 0
    rig = tiny_rig()
    man = read_camera_manifest(root / "cameras")
    assert man["rig"] == rig.to_dict() and man["quality"] == 90
    # sample 0 of shard 1: the renderer's images from its start pose, with its own seed, as JPEG
    shard = read_shard(root, 1)
    s = shard["samples"][0]
    images = Renderer(rig).render(scene_from_dict(shard["scenes"][s["scene"]]),
                                  np.random.default_rng(image_seed(CFG.seed, 1, 0)), pose=s["start"])
    with zipfile.ZipFile(camera_path(root / "cameras", 1)) as zf:
        meta = json.loads(zf.read("meta.json"))
        assert meta["shard"] == 1 and meta["samples"] == len(shard["samples"]) and meta["cameras"] == list(rig.names)
        for name in rig.names:
            data_bytes = zf.read(member_name(0, name))
            assert data_bytes == encode_jpeg(images[name])
            assert decode_jpeg(data_bytes).shape == (rig.camera(name).height, rig.camera(name).width, 3)


def test_a_missing_file_is_rebuilt_and_a_damaged_one_detected(data, tmp_path):
    root, _ = data
    work = tmp_path / "d"
    shutil.copytree(root, work)
    cams = work / "cameras"
    before = [camera_path(cams, k).read_bytes() for k in range(2)]
    kept = camera_path(cams, 0).stat().st_mtime_ns
    camera_path(cams, 1).unlink()  # a killed run: the shard in flight has no file
    lines, report = _lines()
    s = build_camera_data(work, rig=tiny_rig(), progress=False, report=report)
    assert (s["files_written"], s["files_present"], s["files_replaced"]) == (1, 1, 0) and lines == []
    assert camera_path(cams, 0).stat().st_mtime_ns == kept
    assert camera_path(cams, 1).read_bytes() == before[1]
    # damaged: a flipped byte inside an image (bad CRC), a truncated file, another shard's file
    raw = bytearray(before[0])
    raw[len(raw) // 2] ^= 0xFF
    camera_path(cams, 0).write_bytes(bytes(raw))
    camera_path(cams, 1).write_bytes(before[1][: len(before[1]) // 3])
    s = build_camera_data(work, rig=tiny_rig(), progress=False, report=report)
    assert s["files_replaced"] == 2 and len(lines) == 2
    assert all("\n" not in ln and "damaged" in ln and "rendering it again" in ln for ln in lines)
    assert [camera_path(cams, k).read_bytes() for k in range(2)] == before
    shutil.copyfile(camera_path(cams, 0), camera_path(cams, 1))
    lines.clear()
    s = build_camera_data(work, rig=tiny_rig(), progress=False, report=report)
    assert s["files_replaced"] == 1 and "holds the images of shard 0, expected 1" in lines[0]
    assert camera_path(cams, 1).read_bytes() == before[1]


def test_the_same_inputs_give_the_same_bytes(data, tmp_path):
    root, _ = data
    other = tmp_path / "again"
    s = build_camera_data(root, rig=tiny_rig(), out=other, workers=2, chunk=1, progress=False, report=None)
    assert s["files_written"] == 2
    for k in range(2):
        assert camera_path(other, k).read_bytes() == camera_path(root / "cameras", k).read_bytes()
    assert (other / "cameras.json").read_bytes() == (root / "cameras" / "cameras.json").read_bytes()
    # shardable: one shard range at a time gives the same files
    part = tmp_path / "part"
    s = build_camera_data(root, rig=tiny_rig(), out=part, shards=(1, 2), progress=False, report=None)
    assert s["files_written"] == 1 and not camera_path(part, 0).exists()
    assert camera_path(part, 1).read_bytes() == camera_path(root / "cameras", 1).read_bytes()


def test_another_rig_or_quality_is_refused_and_a_missing_shard_skipped(data, tmp_path):
    root, _ = data
    with pytest.raises(InputError, match="another rig"):
        build_camera_data(root, rig=tiny_rig(scale=8), progress=False)
    with pytest.raises(InputError, match="JPEG quality"):
        build_camera_data(root, rig=tiny_rig(), quality=75, progress=False)
    with pytest.raises(InputError, match="outside 0:2"):
        build_camera_data(root, rig=tiny_rig(), shards=(1, 3), progress=False)
    partial = tmp_path / "d"
    shutil.copytree(root, partial)
    (partial / "shard-00000.json.gz").unlink()
    s = build_camera_data(partial, rig=tiny_rig(), progress=False, report=None)
    assert s["shards_without_data"] == 1 and s["files_present"] == 1 and s["files_written"] == 0


def test_dataset_items_gain_images_only_when_asked(data):
    root, _ = data
    plain = ShardDataset(root)
    with_images = ShardDataset(root, images=True)
    cached = ShardDataset(root, images=True, cache=True)
    rig = tiny_rig()
    h, w = rig.cameras[0].shape
    assert len(plain) == len(with_images) == len(cached) >= 2
    for i in range(len(plain)):
        a, b = plain[i], with_images[i]
        assert "images" not in a and set(b) == set(a) | {"images"}
        for k in a:
            assert torch.equal(a[k], b[k]), k
        assert b["images"].shape == (len(rig.cameras), 3, h, w) and b["images"].dtype == torch.uint8
        for item in (cached[i], cached[i]):  # built, then from the cache
            assert torch.equal(item["images"], b["images"]) and torch.equal(item["bev"], a["bev"])
    # the items' images are the stored JPEGs, decoded, cameras in rig order
    with zipfile.ZipFile(camera_path(root / "cameras", 0)) as zf:
        want = np.stack([decode_jpeg(zf.read(member_name(0, n))) for n in rig.names]).transpose(0, 3, 1, 2)
    assert np.array_equal(with_images[0]["images"].numpy(), want)
    assert ShardDataset(root, limit=1, images=True)[0]["images"].shape[0] == len(rig.cameras)


def test_dataset_refuses_missing_or_foreign_camera_files(data, tmp_path):
    root, _ = data
    work = tmp_path / "d"
    shutil.copytree(root, work)
    camera_path(work / "cameras", 1).unlink()
    with pytest.raises(InputError, match="missing camera file; render it with multipark camera-data"):
        ShardDataset(work, images=True)
    ShardDataset(work)  # without images the camera folder is not read
    shutil.rmtree(work / "cameras")
    with pytest.raises(InputError, match="no camera images here"):
        ShardDataset(work, images=True)


def test_camera_data_command(capsys, data, tmp_path):
    root, _ = data
    rig = write_tiny_rig(tmp_path)
    code, out, err = run(capsys, "camera-data", "--data", root, "--rig", rig, "--out", tmp_path / "c", "--no-progress")
    assert code == 0, err
    assert "2 camera files written now" in out and "MB per 1,000 samples" in out
    code, out, err = run(capsys, "camera-data", "--data", root, "--rig", rig, "--out", tmp_path / "c", "--no-progress")
    assert code == 0 and "2 already present" in out
    assert_one_line_error(*run(capsys, "camera-data", "--data", tmp_path / "none", "--no-progress")[::2])
    assert_one_line_error(*run(capsys, "camera-data", "--data", root, "--rig", "nosuchrig")[::2])
    assert_one_line_error(*run(capsys, "camera-data", "--data", root, "--rig", rig, "--out", tmp_path / "c",
                               "--shards", "0:9")[::2])
    assert_one_line_error(*run(capsys, "camera-data", "--data", root, "--quality", "0")[::2])
    assert_one_line_error(*run(capsys, "camera-data", "--data", root, "--out", tmp_path / "c")[::2])  # another rig
    (tmp_path / "file").write_text("x")
    assert_one_line_error(*run(capsys, "camera-data", "--data", root, "--out", tmp_path / "file")[::2])


def test_jpeg_store_keeps_each_samples_bytes():
    store = JpegStore()
    store.BLOCK = 10  # tiny blocks: samples share a block, spill into the next, or get one of their own
    samples = {(0, 0, i): [bytes([i]) * (i + 1), b"", bytes([7]) * (3 * i)] for i in range(6)}
    for key, jpegs in samples.items():
        store.put(key, jpegs)
    assert len(store) == 6 and store.get((0, 1, 0)) is None
    assert all(store.get(key) == jpegs for key, jpegs in samples.items())


def test_reader_keeps_files_open_and_reads_each_samples_members(data, tmp_path):
    import multiprocessing
    import pickle

    from multipark.dataset.camera_files import CameraFileReader

    root, _ = data
    cams = tiny_rig().names
    cameras = tmp_path / "cameras"
    shutil.copytree(root / "cameras", cameras)
    shutil.copy(camera_path(cameras, 1), camera_path(cameras, 2))  # a third file to evict into

    def direct(k):
        with zipfile.ZipFile(camera_path(cameras, k)) as zf:
            return [zf.read(member_name(0, c)) for c in cams]

    reader = CameraFileReader(max_open=2)
    for k in (0, 1, 0, 2):
        assert reader.read(cameras, k, 0, cams) == direct(k)
    assert set(reader._open) == {camera_path(cameras, 0), camera_path(cameras, 2)}  # 1, least recently used, closed
    clone = pickle.loads(pickle.dumps(reader))
    assert clone._open == {} and clone.read(cameras, 1, 0, cams) == direct(1)
    # forked with files open: the child opens its own
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(1) as pool:
        assert pool.apply(reader.read, (cameras, 0, 0, cams)) == direct(0)
    assert reader.read(cameras, 0, 0, cams) == direct(0)
    # a damaged file: a one-line error, not kept open, and read again once it is whole
    good = camera_path(cameras, 2).read_bytes()
    reader.close()
    camera_path(cameras, 2).write_bytes(b"not a zip")
    with pytest.raises(InputError, match="damaged camera file"):
        reader.read(cameras, 2, 0, cams)
    assert camera_path(cameras, 2) not in reader._open
    camera_path(cameras, 2).write_bytes(good)
    assert reader.read(cameras, 2, 0, cams) == direct(2)
    camera_path(cameras, 1).unlink()
    with pytest.raises(InputError, match="missing camera file"):
        CameraFileReader().read(cameras, 1, 0, cams)
    with pytest.raises(ValueError, match="max_open"):
        CameraFileReader(max_open=0)
