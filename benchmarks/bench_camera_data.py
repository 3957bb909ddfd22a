"""Camera data cost on one core: render time per sample and disk per 1,000 samples; prints Markdown.

    python benchmarks/bench_camera_data.py [--data DIR] [--count N] [--rig default] [--quality Q] [--out FILE]

Takes the first ``N`` samples of the dataset directory ``DIR`` (without ``--data``: a dataset of
three scenes of the default recipe's mix, built in a temporary folder) and, for each, does what
``multipark camera-data`` does: renders the rig's images from the sample's start with the
sample's own seed and encodes them as JPEG; then decodes them as ``ShardDataset(images=True)``
does. Disk per 1,000 samples is the size of a camera file holding these samples (its zip
overhead included), scaled. The process pins itself to one CPU first (Embree's thread pool
and numpy on one core); CPU time beside wall time shows it.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from machine import cpu_name, pin_one_cpu  # noqa: E402  (benchmarks/machine.py, beside this script)

from multipark.camera.jpeg import decode_jpeg, encode_jpeg  # noqa: E402
from multipark.camera.renderer import Renderer  # noqa: E402
from multipark.camera.rig import load_rig  # noqa: E402
from multipark.dataset.camera_files import camera_file_bytes, image_seed  # noqa: E402
from multipark.dataset.shards import read_dataset_shard, read_manifest_digest  # noqa: E402
from multipark.io.scene_io import scene_from_dict  # noqa: E402


def _samples(data: Path, count: int) -> list[tuple[int, int, dict, list[float]]]:
    """The first ``count`` samples: ``(shard, index in shard, scene dict, start)``."""
    config, digest = read_manifest_digest(data)
    out = []
    for k in range(config.num_shards):
        shard = read_dataset_shard(data, k, config, digest)
        for i, s in enumerate(shard["samples"]):
            out.append((k, i, shard["scenes"][s["scene"]], s["start"]))
            if len(out) == count:
                return out
    return out


def measure(data: Path, rig_name: str = "default", count: int = 8, quality: int = 90) -> dict:
    """Per-sample times [ms] (render wall / CPU, encode, decode), bytes, and disk per 1,000 samples [MB]."""
    config, _ = read_manifest_digest(data)
    rig = load_rig(rig_name)
    renderer = Renderer(rig)
    rows = _samples(data, count)
    if not rows:
        raise SystemExit(f"{data}: no samples")
    render, render_cpu, enc, dec, jpegs = [], [], [], [], []
    for k, i, scene_dict, start in rows:
        scene = scene_from_dict(scene_dict)
        rng = np.random.default_rng(image_seed(config.seed, k, i))
        w, c = time.perf_counter(), time.process_time()
        images = renderer.render(scene, rng, pose=start)
        render.append(1e3 * (time.perf_counter() - w))
        render_cpu.append(1e3 * (time.process_time() - c))
        w = time.perf_counter()
        row = [encode_jpeg(images[n], quality) for n in rig.names]
        enc.append(1e3 * (time.perf_counter() - w))
        w = time.perf_counter()
        for b in row:
            decode_jpeg(b)
        dec.append(1e3 * (time.perf_counter() - w))
        jpegs.append(row)
    meta = {"format": 1, "shard": 0, "digest": "0" * 16, "samples": len(jpegs), "samples_key": "0" * 16,
            "cameras": list(rig.names), "image_shapes": [list(c.shape) for c in rig.cameras]}
    file_bytes = len(camera_file_bytes(meta, jpegs))
    return {"samples": len(rows), "rays": renderer.num_rays, "render_ms": float(np.median(render)),
            "render_mean_ms": float(np.mean(render)), "render_cpu_ms": float(np.median(render_cpu)),
            "encode_ms": float(np.median(enc)), "decode_ms": float(np.median(dec)),
            "kb_per_sample": sum(len(b) for r in jpegs for b in r) / len(jpegs) / 1e3,
            "mb_per_1000": 1e3 * file_bytes / len(jpegs) / 1e6}


def _tiny_dataset(folder: Path) -> Path:
    from multipark.dataset.config import DatasetConfig
    from multipark.dataset.engine import build_dataset

    root = folder / "data"
    build_dataset(root, DatasetConfig(scenes=3, shard_size=3), workers=1, progress=False)
    return root


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", help="dataset directory (default: three scenes built in a temporary folder)")
    ap.add_argument("--count", type=int, default=8, help="samples (default 8)")
    ap.add_argument("--rig", default="default", help="rig file or packaged name (default: default)")
    ap.add_argument("--quality", type=int, default=90, help="JPEG quality (default 90)")
    ap.add_argument("--out", help="write the Markdown here as well")
    args = ap.parse_args(argv)
    pinned = pin_one_cpu()
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(args.data) if args.data else _tiny_dataset(Path(tmp))
        r = measure(data, args.rig, args.count, args.quality)
    lines = [
        f"Camera data, rig `{args.rig}` ({r['rays']:,} rays a sample), JPEG quality {args.quality}, "
        f"{r['samples']} samples of `{args.data or 'a three-scene dataset'}`; {cpu_name()}, "
        f"Python {platform.python_version()}, {pinned}.",
        "",
        "| per sample | median |",
        "|---|---|",
        f"| render (wall) | {r['render_ms']:.1f} ms (mean {r['render_mean_ms']:.1f}) |",
        f"| render (CPU) | {r['render_cpu_ms']:.1f} ms |",
        f"| JPEG encode, all cameras | {r['encode_ms']:.2f} ms |",
        f"| JPEG decode, all cameras | {r['decode_ms']:.2f} ms |",
        f"| JPEG bytes | {r['kb_per_sample']:.1f} kB |",
        f"| disk per 1,000 samples | {r['mb_per_1000']:.1f} MB |",
    ]
    text = "\n".join(lines) + "\n"
    sys.stdout.write(text)
    if args.out:
        Path(args.out).write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
