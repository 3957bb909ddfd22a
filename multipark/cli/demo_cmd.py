"""``multipark demo``: the embedded default, end to end.

Generates scenes of every difficulty and slot type, plans them with the expert and with the
shipped MultiPark checkpoint, scores both with the paper's metrics and draws the plans with
their multimodal candidates.
"""

from __future__ import annotations

import os
import sys

from multipark.cli.args import nonneg_int


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="run the embedded default end to end",
                       description="Generate 9 scenes (3 difficulties x 3 slot types), plan them with the expert "
                                   "and with the shipped MultiPark checkpoint, print the metrics of both and draw "
                                   "the plans (selected path thick, candidates thin) to PNGs.")
    p.add_argument("--out", default="multipark-demo", help="output folder (default: ./multipark-demo)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="random seed (default: 0)")
    p.set_defaults(run=run)


def run(args) -> int:
    from multipark.expert.planner import ExpertPlanner
    from multipark.io.errors import InputError
    from multipark.io.plan_io import write_plans
    from multipark.io.scene_io import write_scenes
    from multipark.metrics.evaluate import evaluate
    from multipark.metrics.report import format_table
    from multipark.plan import PlanFile
    from multipark.planner.learned import DEFAULT_CHECKPOINT, LearnedPlanner
    from multipark.planner.run import plan_scenes
    from multipark.scenes.generator import generate_scenes
    from multipark.viz.scene_plot import save_scene_grid_png

    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create the output folder: {e.strerror}", file=args.out) from None
    scenes = [generate_scenes(d, t, 1, args.seed)[0] for d in ("normal", "complex", "extreme")
              for t in ("perpendicular", "parallel", "angled")]
    write_scenes(os.path.join(args.out, "scenes.json"), scenes)
    if not DEFAULT_CHECKPOINT.exists():
        raise InputError("the shipped checkpoint is missing: reinstall multipark", file=str(DEFAULT_CHECKPOINT))
    planners = [ExpertPlanner(), LearnedPlanner(DEFAULT_CHECKPOINT)]
    for planner in planners:
        name = planner.name
        plans = plan_scenes(planner, scenes)
        pf = PlanFile(planner=name, plans=plans)
        write_plans(os.path.join(args.out, f"plans-{name}.json"), pf)
        sys.stdout.write(format_table(evaluate(scenes, pf, progress=False)) + "\n")
        png = os.path.join(args.out, f"plans-{name}.png")
        save_scene_grid_png(png, scenes, plans, titles=[f"{name}: {s.id}" for s in scenes])
        sys.stdout.write(f"wrote {png}\n")
    return 0
