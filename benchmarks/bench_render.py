"""Camera rendering speed on one core: time per sample (all cameras) and rays per second; prints Markdown.

    python benchmarks/bench_render.py [--count N] [--repeats R] [--rig default] [--seed S] [--out FILE]

Scenes: ``N`` generated scenes per difficulty × slot type (seed ``S``), each rendered from its
start pose ``R`` times after one warm-up, every time with a fresh look (generator seeded by the
repeat). The process pins itself to one CPU first, so Embree's thread pool (which would build its
BVH on every core) and numpy run on one core; CPU time beside wall time shows it. Per sample:
building the scene's triangles (heights and colours drawn), casting every ray (the BVH build
included), shading with noise, and stitching the IPM bird's-eye image on the default BEV grid.
Per camera: one camera's rays cast alone against a scene's mesh (the BVH build included), as rays
per second.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from machine import cpu_name, pin_one_cpu  # noqa: E402  (benchmarks/machine.py, beside this script)

from multipark.camera.appearance import sample_appearance  # noqa: E402
from multipark.camera.ipm import build_ipm, stitch  # noqa: E402
from multipark.camera.renderer import Renderer, cast  # noqa: E402
from multipark.camera.rig import load_rig  # noqa: E402
from multipark.scenes.generator import generate_scenes  # noqa: E402


def _timed(fn, *args):
    """``fn(*args)``, its wall time and its CPU time [ms]."""
    w, c = time.perf_counter(), time.process_time()
    out = fn(*args)
    return out, 1e3 * (time.perf_counter() - w), 1e3 * (time.process_time() - c)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--count", type=int, default=1, help="scenes per difficulty x slot type (default 1)")
    ap.add_argument("--repeats", type=int, default=3, help="timed renders per scene (default 3)")
    ap.add_argument("--rig", default="default", help="rig file or packaged name (default: default)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", help="write the Markdown here as well")
    ap.add_argument("--note", help="a line about the conditions, written under the machine line")
    args = ap.parse_args(argv)
    pinned = pin_one_cpu()

    rig = load_rig(args.rig)
    renderer = Renderer(rig)
    ipm = build_ipm(rig)
    scenes = [(f"{d} {t}", s) for d in ("normal", "complex", "extreme") for t in ("perpendicular", "parallel", "angled")
              for s in generate_scenes(d, t, args.count, args.seed)]
    renderer.render(scenes[0][1], np.random.default_rng(0))  # warm-up: imports, first BVH

    rows, per_sample, per_cpu = [], [], []
    cam_rays = {c.name: [] for c in rig.cameras}
    for label, scene in scenes:
        walls, cpus, parts = [], [], []
        for r in range(args.repeats):
            rng = np.random.default_rng([args.seed, r])
            images, wall, cpu = _timed(renderer.render, scene, rng)
            walls.append(wall)
            cpus.append(cpu)
            # the same sample's stages, timed one by one
            rng = np.random.default_rng([args.seed, r])
            look = sample_appearance(rng, len(rig.cameras))
            mesh, t_mesh, _ = _timed(renderer.mesh, scene, scene.start, look, rng)
            _, t_cast, _ = _timed(cast, mesh, renderer.origins, renderer.directions)
            _, t_shade, _ = _timed(renderer.shade, mesh, look, scene.start)
            _, t_ipm, _ = _timed(stitch, images, ipm)
            parts.append((t_mesh, t_cast, t_shade - t_cast, t_ipm))
        for k, cam in enumerate(rig.cameras):
            a, b = renderer.offsets[k], renderer.offsets[k + 1]
            _, t, _ = _timed(cast, mesh, renderer.origins[a:b], renderer.directions[a:b])
            cam_rays[cam.name].append((b - a) / (t / 1e3))
        per_sample += walls
        per_cpu += cpus
        p = np.median(np.array(parts), axis=0)
        rows.append(f"| {label} | {len(scene.obstacles)} | {len(mesh.faces)} | {np.median(walls):.1f} / "
                    f"{np.percentile(walls, 95):.1f} | {np.median(cpus):.1f} | {p[0]:.1f} | {p[1]:.1f} | {p[2]:.1f} | "
                    f"{p[3]:.1f} |")

    sizes = ", ".join(f"{c.name} {c.width}×{c.height}" for c in rig.cameras)
    lines = [
        f"machine: {platform.platform()}, {cpu_name()}, {os.cpu_count()} logical CPUs, one used ({pinned}), "
        f"Python {platform.python_version()}, numpy {np.__version__}",
        f"command: `python benchmarks/bench_render.py --count {args.count} --repeats {args.repeats} --rig {args.rig} "
        f"--seed {args.seed} --out FILE`",
        *([f"note: {args.note}"] if args.note else []),
        f"rig: {args.rig} ({sizes}; {renderer.num_rays} rays per sample within the fields of view); "
        f"ray engine: Embree (trimesh, embreex); {len(scenes)} scenes × {args.repeats} renders",
        "",
        f"**Render time per sample ({len(rig.cameras)} cameras): median {np.median(per_sample):.1f} ms, "
        f"p95 {np.percentile(per_sample, 95):.1f} ms (CPU time median {np.median(per_cpu):.1f} ms); "
        f"{renderer.num_rays / (np.median(per_sample) / 1e3) / 1e6:.2f} M rays/s end to end.**",
        "",
        "Per scene, ms (median of the renders): the whole render (median / p95, wall; CPU), and its stages: "
        "triangles built, rays cast (BVH build included), shading with noise; then the IPM stitch of the images "
        "onto the default 200×160 BEV grid.",
        "",
        "| scene | obstacles | triangles | render ms | CPU ms | mesh | cast | shade | IPM stitch |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
        *rows,
        "",
        "One camera's rays cast alone (BVH build included), median over the scenes:",
        "",
        "| camera | rays | M rays/s |",
        "|---|---:|---:|",
        *[f"| {c.name} | {renderer.offsets[k + 1] - renderer.offsets[k]} | {np.median(cam_rays[c.name]) / 1e6:.2f} |"
          for k, c in enumerate(rig.cameras)],
    ]
    text = "\n".join(lines) + "\n"
    sys.stdout.write(text)
    if args.out:
        Path(args.out).write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
