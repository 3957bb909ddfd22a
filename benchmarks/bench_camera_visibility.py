"""What the cameras can see of the OCC truth, and where a camera checkpoint's OCC head misses it.

The OCC IoU target of the camera mode is scored against the true occupancy of every cell within
``--radius`` m of the ego, seen or not. This script asks how much of that truth the rig can see at
all, and splits the head's misses by it. For each scene (``--n`` generated per difficulty from
``--seed``, a tuning set; or ``--scenes FILE``), the rig's rays are cast exactly as the camera sensor
renders the scene from its start (:mod:`multipark.camera.visibility`), and, within the radius, the
occupied cells of the truth fall into three groups:

- *seen directly*: a ray's first hit lies in the cell (the obstacle's near faces and tops);
- *hidden part of a seen object*: the cell lies in an obstacle that at least ``--min-hits`` rays hit,
  but no ray hits the cell itself (the far side of a car, a wall's thickness): a network can infer it
  only from what such objects look like;
- *unseen*: the cell lies in an obstacle no ray (or fewer than ``--min-hits``) reaches — occluded by
  another, or out of every camera's view: no image holds it.

Printed per difficulty: each group's share of the occupied cells, the head's recall on each (cells at
p >= ``--threshold``), its precision, where its false cells lie (within one or two cells of an occupied
one, 8-neighbourhoods, or farther) and where its missed cells lie (within one or two cells of a predicted
one, or farther), its IoU, and the IoU an ideal head would reach that predicts
the occupied cells of the seen objects exactly and nothing else (the ceiling of what the images hold,
given perfect shape completion). Markdown with the machine and data (``--out`` also writes it).

    python benchmarks/bench_camera_visibility.py --n 30 --seed 2024 --out runs/cam_ab3/visibility_2024.md
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch
from machine import cpu_name  # benchmarks/machine.py, beside this script
from scipy.ndimage import binary_dilation

from multipark.bev.grid import Grid
from multipark.bev.raster import obstacle_cells
from multipark.camera.perception import perception_rasters, radius_mask
from multipark.camera.visibility import GROUPS, cell_groups, obstacle_hits
from multipark.io.atomic import write_bytes_atomic
from multipark.io.errors import InputError
from multipark.io.scene_io import read_scenes
from multipark.planner.factory import CAMERA_CHECKPOINT, learned_planner, resolve_checkpoint
from multipark.scenes.generator import generate_scenes
from multipark.scenes.model import OBSTACLE_KINDS

DIFFICULTIES = ("normal", "complex", "extreme")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default=str(CAMERA_CHECKPOINT), help="camera-mode checkpoint (default: shipped)")
    ap.add_argument("--n", type=int, default=30, help="scenes per difficulty (default: 30)")
    ap.add_argument("--seed", type=int, default=2024, help="scene seed (default: 2024, a tuning set)")
    ap.add_argument("--scenes", default="", help="a scene file instead of generated scenes")
    ap.add_argument("--camera-seed", type=int, default=0, help="seed of the rendered images' look (default: 0)")
    ap.add_argument("--radius", type=float, default=10.0, help="half side of the scored box [m] (default: 10)")
    ap.add_argument("--threshold", type=float, default=0.3,
                    help="OCC probability counted set (default: 0.3, the camera planner's threshold when "
                         "docs/benchmarks/camera_visibility.md was measured; its default now: CAMERA_OCC_THRESHOLD)")
    ap.add_argument("--min-hits", type=int, default=3, help="rays that make an obstacle seen (default: 3)")
    ap.add_argument("--snap", type=float, default=0.05, help="[m] a hit within this of an obstacle is on it")
    ap.add_argument("--out", default="")
    args = ap.parse_args()
    torch.set_num_threads(2)
    try:
        pipeline = learned_planner(resolve_checkpoint(args.checkpoint), camera_seed=args.camera_seed)
        if not hasattr(pipeline, "sensor"):
            raise InputError("not a camera-mode checkpoint", file=args.checkpoint)
        scenes = (read_scenes(args.scenes) if args.scenes else
                  [s for d in DIFFICULTIES for s in generate_scenes(d, "mixed", args.n, args.seed)])
    except InputError as e:
        sys.exit(f"error: {e}")
    t0 = time.perf_counter()
    planner, sensor = pipeline.planner, pipeline.sensor
    preds, truths = perception_rasters(planner, sensor, scenes)
    mask = radius_mask(planner.bev, args.radius)
    ring1, ring2 = np.ones((3, 3), dtype=bool), np.ones((5, 5), dtype=bool)  # 1 and 2 cells around
    acc: dict[str, dict[str, int]] = {}
    kinds: dict[str, list[int]] = {}  # obstacle kind -> [occupied cells, of them predicted]
    for scene, pred, truth in zip(scenes, preds, truths):
        xy, owner = obstacle_hits(sensor, scene, args.snap)
        g = cell_groups(scene, truth["occ"], xy, owner, planner.bev, mask, args.min_hits)
        p_all, o_all = pred["occ"] >= args.threshold, truth["occ"] >= 0.5  # the neighbourhoods reach past the mask
        p, o = p_all & mask, o_all & mask
        fp, fn = p & ~o, o & ~p
        o1, o2 = binary_dilation(o_all, structure=ring1), binary_dilation(o_all, structure=ring2)
        p1, p2 = binary_dilation(p_all, structure=ring1), binary_dilation(p_all, structure=ring2)
        grid = Grid.ego(planner.bev, scene.start)
        for kind in OBSTACLE_KINDS:  # recall by obstacle kind
            polys = [np.asarray(ob.polygon, dtype=float) for ob in scene.obstacles if ob.kind == kind]
            if polys:
                cells = obstacle_cells(grid, polys, planner.bev) & o
                kinds.setdefault(kind, [0, 0])
                kinds[kind][0] += int(cells.sum())
                kinds[kind][1] += int((cells & p).sum())
        for key in (scene.difficulty, "all"):
            a = acc.setdefault(key, {k: 0 for k in ("occ", "pred", "tp", "fp1", "fp2", "fn1", "fn2",
                                                     *GROUPS, *(f"{x}_tp" for x in GROUPS))})
            a["occ"] += int(o.sum())
            a["pred"] += int(p.sum())
            a["tp"] += int((p & o).sum())
            a["fp1"] += int((fp & o1).sum())
            a["fp2"] += int((fp & o2 & ~o1).sum())
            a["fn1"] += int((fn & p1).sum())
            a["fn2"] += int((fn & p2 & ~p1).sum())
            for x in GROUPS:
                a[x] += int(g[x].sum())
                a[f"{x}_tp"] += int((g[x] & p).sum())
    wall = time.perf_counter() - t0

    def pct(a: int, b: int) -> str:
        return "–" if b == 0 else f"{100 * a / b:.0f} %"

    lines = ["# What the cameras see of the OCC truth", "",
             f"`python {' '.join(sys.argv)}`", "",
             f"- Machine: {cpu_name()}, {platform.platform()}; 2 torch threads; {wall:.0f} s wall.",
             f"- Checkpoint: `{args.checkpoint}`; OCC counted set at p >= {args.threshold}.",
             f"- Scenes: {f'`{args.scenes}`' if args.scenes else f'{args.n} per difficulty, generated with seed {args.seed}, mixed slot types'}; "
             f"images rendered from each start with look seed {args.camera_seed}; cells within ±{args.radius:g} m.",
             f"- An obstacle is *seen* when at least {args.min_hits} of the rig's rays hit it first "
             f"({len(sensor.renderer().directions)} rays a scene).", "",
             "| set | occupied cells | seen directly | hidden part of a seen object | unseen | "
             "recall: seen / hidden / unseen | precision | false cells: 1 / 2 / farther from the truth | "
             "missed cells: 1 / 2 / farther from a predicted one | OCC IoU | ideal IoU (seen objects exact) |",
             "|---|---:|---:|---:|---:|---|---:|---|---|---:|---:|"]
    for key in sorted(acc, key=lambda k: k == "all"):  # the difficulties as met, then all
        a = acc[key]
        union = a["occ"] + a["pred"] - a["tp"]
        lines.append(f"| {key} | {a['occ']} | {pct(a['seen'], a['occ'])} | {pct(a['hidden'], a['occ'])} | "
                     f"{pct(a['unseen'], a['occ'])} | "
                     + " / ".join(pct(a[f'{x}_tp'], a[x]) for x in GROUPS)
                     + f" | {pct(a['tp'], a['pred'])} | "
                     + " / ".join(pct(v, a["pred"] - a["tp"]) for v in (a["fp1"], a["fp2"],
                                                                        a["pred"] - a["tp"] - a["fp1"] - a["fp2"]))
                     + " | "
                     + " / ".join(pct(v, a["occ"] - a["tp"]) for v in (a["fn1"], a["fn2"],
                                                                       a["occ"] - a["tp"] - a["fn1"] - a["fn2"]))
                     + f" | {a['tp'] / max(union, 1):.3f} | {(a['seen'] + a['hidden']) / max(a['occ'], 1):.3f} |")
    lines += ["", "Recall by obstacle kind (all scenes; a cell in several obstacles counts for each):", "",
              "| kind | occupied cells | recall |", "|---|---:|---:|"]
    lines += [f"| {k} | {n} | {pct(tp, n)} |" for k, (n, tp) in kinds.items()]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        write_bytes_atomic(Path(args.out), text.encode("utf-8"))


if __name__ == "__main__":
    main()
