"""``multipark expert``: plan scenes with the privileged expert (Hybrid A* + smoothing)."""

from __future__ import annotations

import sys

from multipark.cli.args import int_within, positive_float, positive_int
from multipark.expert.planner import ExpertConfig
from multipark.io.atomic import check_writable

MAX_EXPANSIONS = 1_000_000  # = multipark.dataset.config's bound on expert_max_expansions


def add_parser(sub) -> None:
    p = sub.add_parser("expert", help="plan scenes with the privileged expert planner",
                       description="Plan every scene with the expert (Hybrid A* with Reeds-Shepp expansion, QP "
                                   "smoothing, several cost profiles); writes plan JSON v1 with the best solution "
                                   "as 'path' and the others as 'candidates'. A scene that cannot be solved gets "
                                   "ok: false with the reason; the rest of the file is still planned.")
    p.add_argument("scenes", help="scene file (.json)")
    p.add_argument("--out", required=True, help="plan file to write (.json)")
    p.add_argument("--workers", type=positive_int, default=1, help="parallel processes (default: 1)")
    p.add_argument("--max-expansions", type=int_within(1, MAX_EXPANSIONS), default=ExpertConfig.max_expansions,
                   help="search budget per scene, all solutions together, in node expansions: the same scene "
                        f"always gets the same plan (default: {ExpertConfig.max_expansions})")
    p.add_argument("--time-limit", type=positive_float, default=ExpertConfig.time_limit,
                   help="safety cap on the seconds per scene; a plan cut by it says so and is no longer "
                        f"reproducible (default: {ExpertConfig.time_limit:g})")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(run=run)


def run(args) -> int:
    from multipark.expert.planner import ExpertPlanner
    from multipark.io.plan_io import write_plans
    from multipark.io.scene_io import read_scenes
    from multipark.plan import PlanFile
    from multipark.planner.run import plan_scenes

    check_writable(args.out)
    scenes = read_scenes(args.scenes, require_scenes=True)
    plans = plan_scenes(ExpertPlanner(time_limit=args.time_limit, max_expansions=args.max_expansions), scenes, args.workers, not args.no_progress)
    write_plans(args.out, PlanFile(planner="expert", plans=plans))
    ok = sum(p.ok for p in plans)
    sys.stdout.write(f"planned {ok}/{len(plans)} scenes; wrote {args.out}\n")
    return 0
