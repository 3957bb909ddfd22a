"""``multipark show``: draw a scene (and a plan) to a PNG, or animate a drive (GIF, MP4)."""

from __future__ import annotations

import sys

from multipark.cli.args import nonneg_int, positive_float
from multipark.io.atomic import check_writable


def add_parser(sub) -> None:
    p = sub.add_parser("show", help="draw a scene and optionally its plan to a PNG, or animate its drive",
                       description="Draw obstacles, slots, target, start footprint and (with --plans) the selected "
                                   "path and candidates, coloured by gear (forward blue, backward red). With "
                                   "--drives, write an animation of the scene's drive instead (.gif, or .mp4 where "
                                   "ffmpeg is installed): the car, its trace, the plan it drives and its candidates, "
                                   "the movers, and speed and steering over time.")
    p.add_argument("scenes", help="scene file (.json)")
    p.add_argument("--plans", help="plan file (.json) whose plan for the scene is drawn")
    p.add_argument("--drives", help="drive file (.json, `multipark drive`): animate its drive of the scene picked by "
                                    "--index or --scene-id; --out is then a .gif or .mp4")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--index", type=nonneg_int, default=0, help="index of the scene in the file (default: 0)")
    g.add_argument("--scene-id", help="id of the scene to draw (instead of --index)")
    p.add_argument("--out", required=True, help="output picture (.png), or with --drives the animation (.gif, .mp4)")
    p.add_argument("--cameras", action="store_true",
                   help="put the rig's camera images from the scene's start and their bird's-eye (IPM) image "
                        "beside the scene")
    p.add_argument("--rig", default="default", help="with --cameras: rig file or packaged rig (default: default)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="with --cameras: seed of the images' look (default: 0)")
    p.add_argument("--fps", type=positive_float, default=4.0,
                   help="with --drives: frames per second of simulated time (default: 4, a frame every 0.25 s)")
    p.add_argument("--speed", type=positive_float, default=2.0,
                   help="with --drives: playback speed relative to simulated time (default: 2)")
    p.set_defaults(run=run)


def run(args) -> int:
    if args.drives:
        return _run_drive(args)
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


def _run_drive(args) -> int:
    """``show --drives``: the animation of the picked scene's drive."""
    from multipark.io.drive_io import read_drives
    from multipark.io.errors import InputError
    from multipark.io.scene_io import pick_scene, read_scenes
    from multipark.viz.drive_animation import check_animation_path, save_drive_animation

    for given, name in ((args.plans, "--plans"), (args.cameras, "--cameras")):
        if given:
            raise InputError(f"{name} draws a picture, --drives an animation: give one of them")
    check_animation_path(args.out)
    scene = pick_scene(read_scenes(args.scenes, require_scenes=True), args.scenes, args.index, args.scene_id)
    _, drives = read_drives(args.drives)
    drive = next((d for d in drives if d.scene_id == scene.id), None)
    if drive is None:
        raise InputError("the drive file has no drive for this scene", file=args.drives, scene=scene.id,
                         field="scene_id")
    if len(drive.times) == 0:
        raise InputError(f"the drive ended {drive.reason!r} without a trajectory, there is nothing to animate",
                         file=args.drives, scene=scene.id, field="trajectory")
    frames = save_drive_animation(args.out, scene, drive, fps=args.fps, speed=args.speed)
    sys.stdout.write(f"wrote {args.out} ({scene.id}, {frames} frames)\n")
    return 0
