"""``multipark evaluate``: score a plan file, or a drive file in closed loop, against its scene file (DESIGN.md §3)."""

from __future__ import annotations

import sys

from multipark.io.atomic import check_writable


def add_parser(sub) -> None:
    p = sub.add_parser("evaluate", help="score plans or drives with the paper's metrics",
                       description="Score a plan file on its scene file: offsets, cover rate, collision rate and "
                                   "proportion, success, validity, gear shifts, length, planning time; printed as a "
                                   "table per difficulty and overall, and written as JSON with --out. A drive file "
                                   "(`multipark drive`, recognised by its 'drives' key) is scored in closed loop: "
                                   "the same metrics on the executed trajectories (final pose; every pose, densified "
                                   "to 0.1 m, against the obstacles and the movers at that time), plus time to park, "
                                   "replans, the smallest clearance and the mover collision rate.")
    p.add_argument("scenes", help="scene file (.json)")
    p.add_argument("plans", metavar="plans|drives", help="plan file or drive file (.json)")
    p.add_argument("--out", help="metrics file to write (.json)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(run=run)


def run(args) -> int:
    from multipark.io.atomic import read_json, write_json_atomic
    from multipark.io.errors import InputError
    from multipark.io.plan_io import read_plans
    from multipark.io.scene_io import read_scenes
    from multipark.metrics.evaluate import evaluate
    from multipark.metrics.report import format_table

    if args.out:
        check_writable(args.out)
    scenes = read_scenes(args.scenes, require_scenes=True)
    obj = read_json(args.plans)
    try:
        if isinstance(obj, dict) and "drives" in obj:
            from multipark.io.drive_io import drives_from_obj
            from multipark.metrics.closed_loop import evaluate_drives, format_closed_loop_table

            planner, drives, _ = drives_from_obj(obj, file=args.plans)
            result = evaluate_drives(scenes, planner, drives, progress=not args.no_progress)
            table = format_table(result) + "\n\nclosed loop:\n" + format_closed_loop_table(result)
        else:
            result = evaluate(scenes, read_plans(args.plans), progress=not args.no_progress)
            table = format_table(result)
    except InputError as e:
        raise e.located(file=args.plans) from None
    sys.stdout.write(table + "\n")
    if args.out:
        write_json_atomic(args.out, result, indent=1)
        sys.stdout.write(f"wrote {args.out}\n")
    return 0
