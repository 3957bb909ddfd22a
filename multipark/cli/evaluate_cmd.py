"""``multipark evaluate``: score a plan file against its scene file (DESIGN.md §3)."""

from __future__ import annotations

import sys

from multipark.io.atomic import check_writable


def add_parser(sub) -> None:
    p = sub.add_parser("evaluate", help="score plans with the paper's metrics",
                       description="Score a plan file on its scene file: offsets, cover rate, collision rate and "
                                   "proportion, success, validity, gear shifts, length, planning time; printed as a "
                                   "table per difficulty and overall, and written as JSON with --out.")
    p.add_argument("scenes", help="scene file (.json)")
    p.add_argument("plans", help="plan file (.json)")
    p.add_argument("--out", help="metrics file to write (.json)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(run=run)


def run(args) -> int:
    from multipark.io.atomic import write_json_atomic
    from multipark.io.errors import InputError
    from multipark.io.plan_io import read_plans
    from multipark.io.scene_io import read_scenes
    from multipark.metrics.evaluate import evaluate
    from multipark.metrics.report import format_table

    if args.out:
        check_writable(args.out)
    scenes = read_scenes(args.scenes, require_scenes=True)
    plan_file = read_plans(args.plans)
    try:
        result = evaluate(scenes, plan_file, progress=not args.no_progress)
    except InputError as e:
        raise e.located(file=args.plans) from None
    sys.stdout.write(format_table(result) + "\n")
    if args.out:
        write_json_atomic(args.out, result, indent=1)
        sys.stdout.write(f"wrote {args.out}\n")
    return 0
