"""How well a camera checkpoint's depth lift places its rays: predicted against rendered depth, on a tuning set.

For checkpoints with the depth lift (``model.camera_depth_bins > 0``, :mod:`multipark.model.camera_lift`).
The scenes are a tuning set (``--n`` generated scenes per difficulty, mixed slot types, ``--seed``,
default 2024), rendered from each start as the checkpoint's planner sees them (look seed
``--camera-seed``). For every feature ray of every camera that meets the scene within the bins' range,
the depth head's most likely bin is compared with the bin of the rendered distance
(:func:`multipark.camera.depth.true_depths` on the mesh the images show; scoring only). Rays are split by
what they meet: the floor (the hit within 2 cm of it) or anything standing on it (cars, walls, pillars,
boxes, curbs, the ego's own body). Reported: the share of rays whose predicted bin is within one bin
and within four bins of the truth, the median error in metres, and the share of rays meeting nothing
within range that the head calls *beyond*. Prints a Markdown table with machine information.

    python benchmarks/bench_camera_depth.py --checkpoint depth=runs/cam_ab5/depth/final.pt --n 30 --seed 2024
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np
import torch
from machine import cpu_name  # benchmarks/machine.py, beside this script

from multipark.camera.depth import feature_rays, true_depths
from multipark.io.atomic import write_bytes_atomic
from multipark.model.camera_backbone import STRIDE
from multipark.planner.factory import learned_planner, resolve_checkpoint
from multipark.scenes.generator import generate_scenes

DIFFICULTIES = ("normal", "complex", "extreme")
FLOOR_Z = 0.02  # [m] a hit this close to the floor is on it


def score(planner, sensor, scenes) -> dict[str, float]:
    """The depth head's errors over ``scenes`` (module docstring)."""
    net = planner.model
    bins = planner.model_config.depth_bins()
    rays = feature_rays(sensor.rig, STRIDE)
    origins, directions, _ = rays
    err = {"floor": [], "standing": []}
    beyond_right, beyond_all = 0, 0
    for scene in scenes:
        obs = sensor.observe(scene)
        x = planner.inputs(obs)
        with torch.no_grad():
            logits = net.encode(x["bev"], x["target_pose"], x["images"])["depth_logits"][0]  # (C, N + 1, h, w)
        pred = logits.argmax(dim=1).numpy()  # (C, h, w)
        depth = true_depths(sensor.renderer(), scene, sensor.rng(scene.id), scene.start, rays)
        label = bins.labels(depth)
        in_range = (label >= 0) & (label < bins.count)
        beyond = label == bins.count
        beyond_all += int(beyond.sum())
        beyond_right += int((pred[beyond] == bins.count).sum())
        z = origins[..., 2] + np.where(np.isfinite(depth), depth, 0.0) * directions[..., 2]
        for name, where in (("floor", in_range & (np.abs(z) < FLOOR_Z)), ("standing", in_range & (np.abs(z) >= FLOOR_Z))):
            err[name].append((pred[where] - label[where]).astype(np.int64))
    out = {}
    for name, parts in err.items():
        e = np.abs(np.concatenate(parts)) if parts else np.zeros(0, dtype=np.int64)
        out[name] = {"rays": int(e.size), "within_1": float((e <= 1).mean()) if e.size else float("nan"),
                     "within_4": float((e <= 4).mean()) if e.size else float("nan"),
                     "median_m": float(np.median(e) * bins.width) if e.size else float("nan")}
    out["beyond_called"] = beyond_right / beyond_all if beyond_all else float("nan")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", action="append", required=True, help="LABEL=PATH of a camera checkpoint with "
                                                                         "the depth lift (repeat)")
    ap.add_argument("--n", type=int, default=30, help="scenes per difficulty (default: 30)")
    ap.add_argument("--seed", type=int, default=2024, help="tuning-set seed (default: 2024; not 1001)")
    ap.add_argument("--camera-seed", type=int, default=0, help="seed of the rendered images' look (default: 0)")
    ap.add_argument("--threads", type=int, default=2, help="torch threads (default: 2)")
    ap.add_argument("--out", default="", help="also write the table here")
    args = ap.parse_args()
    if args.n < 1 or args.threads < 1:
        ap.error("--n and --threads must be at least 1")
    if args.seed == 1001:
        ap.error("seed 1001 is the fixed test suites': measure on a tuning seed")
    torch.set_num_threads(args.threads)
    scenes = [s for d in DIFFICULTIES for s in generate_scenes(d, "mixed", args.n, args.seed)]
    t0 = time.perf_counter()
    rows = []
    for item in args.checkpoint:
        label, sep, path = item.partition("=")
        label, path = (label, path) if sep else (item, item)
        path = str(resolve_checkpoint(path))
        planner = learned_planner(path, camera_seed=args.camera_seed)
        if not hasattr(planner, "sensor") or not planner.planner.model_config.depth_lift:
            raise SystemExit(f"{path}: not a camera-mode checkpoint with the depth lift")
        rows.append((label, path, score(planner.planner, planner.sensor, scenes)))
        print(f"{label}: done", file=sys.stderr, flush=True)
    wall = time.perf_counter() - t0
    cmd = "python benchmarks/bench_camera_depth.py " + " ".join(sys.argv[1:])
    lines = ["# The depth lift's depths on a tuning set", "", f"`{cmd}`", "",
             f"- Machine: {cpu_name()}, {os.cpu_count()} cores, {platform.platform()}; {args.threads} torch "
             f"thread(s); {wall:.0f} s wall.",
             f"- Scenes: {args.n} per difficulty, seed {args.seed}, mixed slot types (a tuning set); look seed "
             f"{args.camera_seed}. Rays: every camera's feature rays that meet the scene within the bins' range.",
             "", "| checkpoint | rays on | rays | within 1 bin | within 4 bins | median error [m] |",
             "|---|---|---|---|---|---|"]
    for label, path, r in rows:
        for name in ("floor", "standing"):
            s = r[name]
            lines.append(f"| {label} (`{os.path.relpath(path)}`) | {name} | {s['rays']} | {s['within_1']:.3f} | "
                         f"{s['within_4']:.3f} | {s['median_m']:.2f} |")
    lines += ["", "Rays meeting nothing within range called *beyond*: " +
              ", ".join(f"{label} {r['beyond_called']:.3f}" for label, _, r in rows) + "."]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        write_bytes_atomic(args.out, text.encode())


if __name__ == "__main__":
    main()
