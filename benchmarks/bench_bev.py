"""BEV rasterisation and grid-collision timings on one core; prints Markdown tables.

    python benchmarks/bench_bev.py [--repeats N] [--seed S]

Scenes: a synthetic garage built here (two rows of perpendicular slots across an aisle,
parked cars, pillars, two walls: about 30 polygons) and, when the scene generator is
importable, generated scenes of every difficulty and slot type. Each figure is the median
(and 95th percentile) wall time of ``render_bev`` over ``N`` calls after a warm-up, at the
default 200 × 160 raster (0.2 m) and the paper's 800 × 400 (0.05 m). The grid collision
checker is timed for its construction and for a batch of 1000 poses. Targets that reach past
the paper's narrower extent (y within ±10 m) are rendered without their warning.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Callable  # noqa: E402
from functools import partial  # noqa: E402

import numpy as np  # noqa: E402
import scipy  # noqa: E402

from multipark.bev import BEVConfig, BEVExtentWarning, render_bev  # noqa: E402
from multipark.collision.grid import GridCollisionChecker  # noqa: E402
from multipark.scenes.model import Obstacle, Scene, Slot, Target  # noqa: E402


def _box(cx: float, cy: float, w: float, h: float, yaw: float = 0.0) -> np.ndarray:
    """Rectangle ``(4, 2)`` of size ``w × h`` centred at ``(cx, cy)``, turned by ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    return local @ np.array([[c, s], [-s, c]]) + [cx, cy]


def synthetic_garage(seed: int) -> Scene:
    """Two rows of eight perpendicular slots across a 6 m aisle, about 30 polygons in all."""
    rng = np.random.default_rng(seed)
    slot_w, slot_l, aisle = 2.6, 5.3, 6.0
    slots, obstacles = [], []
    target = None
    for row, y in ((0, -slot_l / 2), (1, aisle + slot_l / 2)):
        for k in range(8):
            x = (k - 3.5) * slot_w
            corners = _box(x, y, slot_w, slot_l)
            free = row == 0 and k in (3, 4)
            slots.append(Slot(corners=corners, occupied=not free))
            if free and target is None:
                target = Target(pose=np.array([x, y - slot_l / 2 + 1.2, np.pi / 2]), corners=corners)
            elif not free:
                obstacles.append(Obstacle("car", _box(x + rng.uniform(-0.2, 0.2), y, 1.9, 4.7,
                                                      rng.uniform(-0.05, 0.05))))
    for k in range(5):
        obstacles.append(Obstacle("pillar", _box((k - 2) * 2 * slot_w, -slot_l - 0.3, 0.5, 0.5)))
    obstacles.append(Obstacle("wall", _box(0.0, -slot_l - 0.8, 44.0, 0.3)))
    obstacles.append(Obstacle("wall", _box(0.0, aisle + slot_l + 0.5, 44.0, 0.3)))
    return Scene(id=f"synthetic-garage-{seed:03d}", difficulty="complex", slot_type="perpendicular",
                 start=np.array([-9.0, aisle / 2, 0.0]), target=target, slots=slots, obstacles=obstacles,
                 bounds=np.array([-22.0, -slot_l - 1.0, 22.0, aisle + slot_l + 0.7]))


def generated_scenes(seed: int) -> list[tuple[str, Scene]]:
    """One generated scene per difficulty × slot type, or none without the generator."""
    try:
        from multipark.scenes.generator import generate_scenes
    except ImportError:
        return []
    out = []
    for difficulty in ("normal", "complex", "extreme"):
        for slot_type in ("perpendicular", "parallel", "angled"):
            out.append((f"{difficulty} {slot_type}", generate_scenes(difficulty, slot_type, 1, seed)[0]))
    return out


def timed(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median and 95th-percentile wall time of ``fn`` in milliseconds (after one warm-up)."""
    fn()
    times = np.empty(repeats)
    for k in range(repeats):
        t0 = time.perf_counter()
        fn()
        times[k] = time.perf_counter() - t0
    return float(np.median(times) * 1e3), float(np.percentile(times, 95) * 1e3)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=100, help="timed calls per figure (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore", BEVExtentWarning)  # the paper's extent is only ±10 m wide

    scenes = [("synthetic garage", synthetic_garage(args.seed))] + generated_scenes(args.seed)
    configs = (("200×160 @ 0.2 m", BEVConfig()), ("800×400 @ 0.05 m", BEVConfig.paper()))

    print(f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} logical CPUs (one used), Python {platform.python_version()}, "
          f"numpy {np.__version__}, scipy {scipy.__version__}")
    print(f"seed: {args.seed}, {args.repeats} timed calls per figure; median / p95 in ms\n")
    print("| scene | polygons | " + " | ".join(f"{n} all | {n} no ESDF" for n, _ in configs) + " |")
    print("|---|---:|" + "---:|---:|" * len(configs))
    for name, scene in scenes:
        cells = []
        for _, config in configs:
            for esdf in (True, False):
                med, p95 = timed(partial(render_bev, scene, config=config, with_esdf=esdf), args.repeats)
                cells.append(f"{med:.2f} / {p95:.2f}")
        n_poly = len(scene.obstacles) + len(scene.slots) + 1
        print(f"| {name} | {n_poly} | " + " | ".join(cells) + " |")

    print("\nGrid collision checker (0.1 m), construction and a batch of 1000 poses\n")
    print("| scene | grid cells | build ms | µs / pose (batch of 1000) |")
    print("|---|---|---:|---:|")
    rng = np.random.default_rng(args.seed)
    for name, scene in scenes:
        build, _ = timed(partial(GridCollisionChecker, scene), max(3, args.repeats // 10))
        checker = GridCollisionChecker(scene)
        lo, hi = scene.bounds[:2], scene.bounds[2:]
        poses = np.column_stack([rng.uniform(lo, hi, (1000, 2)), rng.uniform(-np.pi, np.pi, 1000)])
        query, _ = timed(partial(checker.collides, poses), args.repeats)
        h, w = checker.grid.shape
        print(f"| {name} | {h}×{w} | {build:.1f} | {query:.2f} |")


if __name__ == "__main__":
    main()
