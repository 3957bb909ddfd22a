"""``multipark show``: draw a scene (and a plan) to a PNG."""

from __future__ import annotations

import sys

from multipark.cli.args import nonneg_int
from multipark.io.atomic import check_writable


def add_parser(sub) -> None:
    p = sub.add_parser("show", help="draw a scene and optionally its plan to a PNG",
                       description="Draw obstacles, slots, target, start footprint and (with --plans) the selected "
                                   "path and candidates, coloured by gear (forward blue, backward red).")
    p.add_argument("scenes", help="scene file (.json)")
    p.add_argument("--plans", help="plan file (.json) whose plan for the scene is drawn")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--index", type=nonneg_int, default=0, help="index of the scene in the file (default: 0)")
    g.add_argument("--scene-id", help="id of the scene to draw (instead of --index)")
    p.add_argument("--out", required=True, help="output picture (.png)")
    p.add_argument("--cameras", action="store_true",
                   help="put the rig's camera images from the scene's start and their bird's-eye (IPM) image "
                        "beside the scene")
    p.add_argument("--rig", default="default", help="with --cameras: rig file or packaged rig (default: default)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="with --cameras: seed of the images' look (default: 0)")
    p.set_defaults(run=run)


def run(args) -> int:
    from multipark.io.plan_io import plan_for, read_plans
    from multipark.io.scene_io import pick_scene, read_scenes
    from multipark.viz.scene_plot import save_scene_png

    check_writable(args.out)
    rig = None
    if args.cameras:
        from multipark.camera.rig import load_rig

        rig = load_rig(args.rig)
    scene = pick_scene(read_scenes(args.scenes, require_scenes=True), args.scenes, args.index, args.scene_id)
    plan = plan_for(read_plans(args.plans), scene.id, args.plans) if args.plans else None
    if rig is not None:
        import numpy as np

        from multipark.camera.figure import save_scene_cameras_png

        save_scene_cameras_png(args.out, scene, rig, np.random.default_rng(args.seed), plan)
    else:
        save_scene_png(args.out, scene, plan)
    sys.stdout.write(f"wrote {args.out} ({scene.id})\n")
    return 0
