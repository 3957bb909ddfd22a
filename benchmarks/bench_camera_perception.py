"""Perception of camera-mode checkpoints on a tuning set: OCC and PSD IoU of their heads, side by side.

The scenes are a tuning set, apart from the fixed test suites (seed 1001, where the camera card
reports its figures) and the training seeds: ``--n`` generated scenes per difficulty (mixed slot
types) from ``--seed`` (default 2024). Each checkpoint's planner renders every scene from its start
(look seed ``--camera-seed``), runs its network, and its OCC / PSD heads (cells at p >= 0.5) are
scored against the true rasters within ``--radius`` m of the ego
(:func:`multipark.camera.perception.perception_iou`, as ``scripts/camera_card.py`` does). Camera
options (``model.camera_heights``, ``model.camera_head_skip``) are compared this way before one is
chosen for the shipped camera checkpoint. Prints a Markdown table with machine information
(``--out`` also writes it).

    python benchmarks/bench_camera_perception.py --checkpoint floor=runs/cam_floor/final.pt \
        --checkpoint heights=runs/cam_heights/final.pt --n 40 --seed 2024 --out runs/tune/camera_ab.md
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import torch
from machine import cpu_name  # benchmarks/machine.py, beside this script

from multipark.camera.perception import perception_iou
from multipark.io.atomic import write_bytes_atomic
from multipark.planner.factory import CAMERA_CHECKPOINT, learned_planner
from multipark.scenes.generator import generate_scenes

DIFFICULTIES = ("normal", "complex", "extreme")


def _checkpoints(items: list[str]) -> list[tuple[str, str]]:
    """``LABEL=PATH`` (or a bare path, labelled by itself) items; the shipped camera checkpoint when none."""
    if not items:
        return [("shipped", str(CAMERA_CHECKPOINT))]
    out = []
    for item in items:
        label, sep, path = item.partition("=")
        out.append((label, path) if sep else (item, item))
    return out


def _iou(v) -> str:
    return "–" if v is None else f"{v:.3f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", action="append", default=[],
                    help="LABEL=PATH of a camera-mode checkpoint (repeat; default: the shipped one)")
    ap.add_argument("--n", type=int, default=40, help="scenes per difficulty (default: 40)")
    ap.add_argument("--seed", type=int, default=2024, help="tuning-set seed (default: 2024; not 1001)")
    ap.add_argument("--camera-seed", type=int, default=0, help="seed of the rendered images' look (default: 0)")
    ap.add_argument("--radius", type=float, default=10.0, help="half side of the scored box [m] (default: 10)")
    ap.add_argument("--threads", type=int, default=2, help="torch threads (default: 2)")
    ap.add_argument("--out", default="", help="also write the table here")
    args = ap.parse_args()
    if args.n < 1 or args.threads < 1 or args.radius <= 0:
        ap.error("--n and --threads must be at least 1, --radius positive")
    if args.seed == 1001:
        ap.error("seed 1001 is the fixed test suites': choose options on a tuning seed")
    torch.set_num_threads(args.threads)
    scenes = [s for d in DIFFICULTIES for s in generate_scenes(d, "mixed", args.n, args.seed)]
    rows = []
    t0 = time.perf_counter()
    for label, path in _checkpoints(args.checkpoint):
        if not Path(path).exists():
            raise SystemExit(f"{path}: no such checkpoint")
        planner = learned_planner(path, camera_seed=args.camera_seed)
        if not hasattr(planner, "sensor"):
            raise SystemExit(f"{path}: not a camera-mode checkpoint")
        r = perception_iou(planner.planner, planner.sensor, scenes, radius=args.radius)
        rows.append((label, path, r))
        print(f"{label}: OCC IoU {_iou(r['overall']['occ_iou'])}, PSD IoU {_iou(r['overall']['psd_iou'])}",
              file=sys.stderr, flush=True)
    wall = time.perf_counter() - t0
    cmd = "python benchmarks/bench_camera_perception.py " + " ".join(sys.argv[1:])
    lines = ["# Camera-mode perception on a tuning set", "", f"`{cmd}`", "",
             f"- Machine: {cpu_name()}, {os.cpu_count()} cores, {platform.platform()}; {args.threads} torch "
             f"thread(s); {wall:.0f} s wall.",
             f"- Scenes: {args.n} per difficulty, generated with seed {args.seed}, mixed slot types (a tuning set: "
             f"not the fixed test suites); images rendered from each start with look seed {args.camera_seed}.",
             f"- Cells: pooled IoU (sum of intersections over sum of unions) of the heads at p >= 0.5 within "
             f"±{args.radius:g} m of the ego; OCC / PSD.", "",
             "| checkpoint | " + " | ".join(DIFFICULTIES) + " | all |", "|---|" + "---|" * (len(DIFFICULTIES) + 1)]
    for label, path, r in rows:
        cells = [f"{_iou(r['by_difficulty'][d]['occ_iou'])} / {_iou(r['by_difficulty'][d]['psd_iou'])}"
                 if d in r["by_difficulty"] else "–" for d in DIFFICULTIES]
        cells.append(f"{_iou(r['overall']['occ_iou'])} / {_iou(r['overall']['psd_iou'])}")
        shown = os.path.relpath(path) if Path(path).resolve().is_relative_to(Path.cwd()) else path
        lines.append(f"| {label} (`{shown}`) | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        write_bytes_atomic(args.out, text.encode())


if __name__ == "__main__":
    main()
