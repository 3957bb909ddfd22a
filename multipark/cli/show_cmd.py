"""``multipark show``: draw a scene (and a plan) to a PNG."""

from __future__ import annotations

import sys

from multipark.cli.args import nonneg_int
from multipark.io.atomic import check_writable
from multipark.io.errors import InputError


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
    p.set_defaults(run=run)


def run(args) -> int:
    from multipark.io.plan_io import read_plans
    from multipark.io.scene_io import read_scenes
    from multipark.viz.scene_plot import save_scene_png

    check_writable(args.out)
    scenes = read_scenes(args.scenes, require_scenes=True)
    if args.scene_id is not None:
        match = [s for s in scenes if s.id == args.scene_id]
        if not match:
            raise InputError("no scene with this id", file=args.scenes, scene=args.scene_id, field="id")
        scene = match[0]
    else:
        if args.index >= len(scenes):
            raise InputError(f"--index {args.index} is out of range, the file holds {len(scenes)} scenes",
                             file=args.scenes)
        scene = scenes[args.index]
    plan = None
    if args.plans:
        plans = {p.scene_id: p for p in read_plans(args.plans).plans}
        plan = plans.get(scene.id)
        if plan is None:
            raise InputError("the plan file has no plan for this scene", file=args.plans, scene=scene.id,
                             field="scene_id")
    save_scene_png(args.out, scene, plan)
    sys.stdout.write(f"wrote {args.out} ({scene.id})\n")
    return 0
