"""Perception of camera-mode checkpoints on a tuning set: OCC and PSD IoU of their heads, side by side.

The scenes are a tuning set, apart from the fixed test suites (seed 1001, where the camera card
reports its figures) and the training seeds: ``--n`` generated scenes per difficulty (mixed slot
types) from ``--seed`` (default 2024). Each checkpoint's planner renders every scene from its start
(look seed ``--camera-seed``), runs its network, and its OCC / PSD heads (cells at p >= 0.5) are
scored against the true rasters within ``--radius`` m of the ego
(:func:`multipark.camera.perception.perception_iou`, as ``scripts/camera_card.py`` does). Camera
options (``model.camera_heights``, ``model.camera_head_skip``) are compared this way before one is
chosen for the shipped camera checkpoint. ``--thresholds 0.3,0.4,0.5`` scores the same predictions
with a cell counted set from each probability in turn (one table each); the planner's OCC
threshold (``CameraPlanner.occ_threshold``) is chosen by planning, with
``benchmarks/bench_camera_planning.py``. Prints Markdown tables
with machine information (``--out`` also writes them).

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

from multipark.camera.perception import DEFAULT_THRESHOLD, perception_rasters, pool_iou
from multipark.io.atomic import write_bytes_atomic
from multipark.io.errors import InputError
from multipark.planner.factory import CAMERA_CHECKPOINT, learned_planner, resolve_checkpoint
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
                    help="LABEL=PATH of a camera-mode checkpoint, PATH a file or 'camera' (the shipped one; repeat; "
                         "default: the shipped one)")
    ap.add_argument("--n", type=int, default=40, help="scenes per difficulty (default: 40)")
    ap.add_argument("--seed", type=int, default=2024, help="tuning-set seed (default: 2024; not 1001)")
    ap.add_argument("--camera-seed", type=int, default=0, help="seed of the rendered images' look (default: 0)")
    ap.add_argument("--radius", type=float, default=10.0, help="half side of the scored box [m] (default: 10)")
    ap.add_argument("--threads", type=int, default=2, help="torch threads (default: 2)")
    ap.add_argument("--thresholds", default=str(DEFAULT_THRESHOLD),
                    help="comma-separated probabilities from which a predicted cell counts as set, one table "
                         f"each (default: {DEFAULT_THRESHOLD})")
    ap.add_argument("--out", default="", help="also write the table here")
    args = ap.parse_args()
    if args.n < 1 or args.threads < 1 or args.radius <= 0:
        ap.error("--n and --threads must be at least 1, --radius positive")
    try:
        thresholds = [float(t) for t in args.thresholds.split(",") if t.strip()]
    except ValueError:
        ap.error(f"--thresholds: not a comma-separated list of numbers: {args.thresholds!r}")
    if not thresholds or not all(0.0 < t <= 1.0 for t in thresholds):
        ap.error(f"--thresholds: each must be in (0, 1], got {args.thresholds!r}")
    if args.seed == 1001:
        ap.error("seed 1001 is the fixed test suites': choose options on a tuning seed")
    torch.set_num_threads(args.threads)
    scenes = [s for d in DIFFICULTIES for s in generate_scenes(d, "mixed", args.n, args.seed)]
    rows = []
    t0 = time.perf_counter()
    for label, path in _checkpoints(args.checkpoint):
        try:
            path = str(resolve_checkpoint(path))  # a shipped name ('camera') or a path
        except InputError as e:
            raise SystemExit(f"{path}: {e}") from None
        if not Path(path).exists():
            raise SystemExit(f"{path}: no such checkpoint")
        planner = learned_planner(path, camera_seed=args.camera_seed)
        if not hasattr(planner, "sensor"):
            raise SystemExit(f"{path}: not a camera-mode checkpoint")
        preds, truths = perception_rasters(planner.planner, planner.sensor, scenes)
        ids, levels = [s.id for s in scenes], [s.difficulty for s in scenes]
        by_t = {t: pool_iou(preds, truths, planner.planner.bev, scene_ids=ids, difficulties=levels,
                            radius=args.radius, threshold=t) for t in thresholds}
        rows.append((label, path, by_t))
        print(f"{label}: " + "; ".join(f"p >= {t:g}: OCC IoU {_iou(r['overall']['occ_iou'])}, PSD IoU "
                                       f"{_iou(r['overall']['psd_iou'])}" for t, r in by_t.items()),
              file=sys.stderr, flush=True)
    wall = time.perf_counter() - t0
    cmd = "python benchmarks/bench_camera_perception.py " + " ".join(sys.argv[1:])
    lines = ["# Camera-mode perception on a tuning set", "", f"`{cmd}`", "",
             f"- Machine: {cpu_name()}, {os.cpu_count()} cores, {platform.platform()}; {args.threads} torch "
             f"thread(s); {wall:.0f} s wall.",
             f"- Scenes: {args.n} per difficulty, generated with seed {args.seed}, mixed slot types (a tuning set: "
             f"not the fixed test suites); images rendered from each start with look seed {args.camera_seed}.",
             f"- Cells: pooled IoU (sum of intersections over sum of unions) of the heads within ±{args.radius:g} m "
             f"of the ego, a cell counted set from the table's probability; OCC / PSD."]
    for t in thresholds:
        lines += ["", f"### p >= {t:g}", "", "| checkpoint | " + " | ".join(DIFFICULTIES) + " | all |",
                  "|---|" + "---|" * (len(DIFFICULTIES) + 1)]
        for label, path, by_t in rows:
            r = by_t[t]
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
