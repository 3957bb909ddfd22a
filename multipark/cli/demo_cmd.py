"""``multipark demo``: the embedded default, end to end.

Generates a few scenes of every difficulty and slot type and draws them.
"""

from __future__ import annotations

import os
import sys


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="run the embedded default end to end",
                       description="Generate scenes of every difficulty and slot type and draw them to PNGs.")
    p.add_argument("--out", default="multipark-demo", help="output folder (default: ./multipark-demo)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.set_defaults(run=run)


def run(args) -> int:
    from multipark.io.errors import InputError
    from multipark.io.scene_io import write_scenes
    from multipark.scenes.generator import generate_scenes
    from multipark.viz.scene_plot import save_scene_grid_png

    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create the output folder: {e.strerror}", file=args.out) from None
    all_scenes = []
    for difficulty in ("normal", "complex", "extreme"):
        scenes = [generate_scenes(difficulty, t, 1, args.seed)[0] for t in ("perpendicular", "parallel", "angled")]
        out = os.path.join(args.out, f"scenes-{difficulty}.png")
        save_scene_grid_png(out, scenes)
        sys.stdout.write(f"wrote {out}\n")
        all_scenes += scenes
    path = os.path.join(args.out, "scenes.json")
    write_scenes(path, all_scenes)
    sys.stdout.write(f"wrote {path} ({len(all_scenes)} scenes)\n")
    return 0
