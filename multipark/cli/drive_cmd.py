"""``multipark drive``: drive scenes in closed loop (plan, velocity, MPC, replanning, movers) and write drive JSON."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from multipark.cli.args import positive_float, positive_int
from multipark.cli.plan_cmd import add_learned_options, learned_planner_from_args
from multipark.expert.planner import ExpertConfig
from multipark.io.atomic import check_writable
from multipark.io.errors import InputError
from multipark.sim.closed_loop import DriveConfig


def add_parser(sub) -> None:
    p = sub.add_parser("drive", help="drive scenes in closed loop with a planner, the simulated car and its MPC",
                       description="For each scene: plan from the start, drive the plan one gear segment at a time "
                                   "(jerk-limited speed profile, MPC tracking on a kinematic bicycle at 20 Hz), "
                                   "yield to the scene's movers (scene v2), replan from where the car stands at "
                                   "every gear shift, after drifting from the path and after stopping short of "
                                   "the slot; write drive JSON v1 (DESIGN.md §2) for `multipark evaluate` and "
                                   "`multipark show --drives`. The planner sees the static scene from the car's "
                                   "pose (rasters, or camera images for a camera checkpoint); collisions are "
                                   "checked by the simulator on the exact obstacles and movers. Resumable: "
                                   "finished drives are kept in OUT.partial.jsonl and reused with --resume.")
    p.add_argument("scenes", help="scene file (.json, v1 or v2 with movers)")
    p.add_argument("--out", required=True, help="drive file to write (.json)")
    p.add_argument("--expert", action="store_true", help="drive with the privileged expert planner instead of a "
                                                         "learned checkpoint")
    add_learned_options(p)
    p.add_argument("--expert-time-limit", type=positive_float, default=ExpertConfig.time_limit,
                   help=f"with --expert: seconds per plan (default: {ExpertConfig.time_limit:g})")
    p.add_argument("--no-replan", action="store_true",
                   help="drive the first plan only: no replanning at gear shifts, after drifting or stopping short")
    p.add_argument("--stop-short-attempts", type=int, default=DriveConfig.stop_short_attempts,
                   help=f"replans after a plan ends short of the slot (default: {DriveConfig.stop_short_attempts})")
    p.add_argument("--time-limit", type=positive_float, default=DriveConfig.time_limit,
                   help=f"simulated seconds per drive (default: {DriveConfig.time_limit:g})")
    p.add_argument("--workers", type=positive_int, default=1, help="scenes driven in parallel (default: 1)")
    p.add_argument("--resume", action="store_true", help="reuse the drives finished by a killed run of this command")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(run=run)


def _partial(out: str) -> Path:
    return Path(str(out) + ".partial.jsonl")


def _finished(path: Path, settings: dict, scene_ids: set[str]) -> dict:
    """Drives of an earlier run of the same command (same settings), by scene id."""
    from multipark.io.drive_io import drive_from_dict

    if not path.exists():
        return {}
    done = {}
    with open(path) as f:
        lines = f.read().splitlines()
    if not lines or json.loads(lines[0]).get("settings") != settings:
        return {}
    for line in lines[1:]:
        try:
            d = drive_from_dict(json.loads(line))
        except (ValueError, InputError):
            break  # a line cut by the kill: drive it again
        if d.scene_id in scene_ids:
            done[d.scene_id] = d
    return done


def run(args) -> int:
    from tqdm import tqdm

    from multipark.io.drive_io import drive_to_dict, write_drives
    from multipark.io.scene_io import read_scenes
    from multipark.sim.closed_loop import ClosedLoopDriver, drive_scenes

    check_writable(args.out)
    scenes = read_scenes(args.scenes, require_scenes=True)
    if args.stop_short_attempts < 0:
        raise InputError("must be >= 0", field="--stop-short-attempts")
    if args.expert:
        if args.checkpoint:
            raise InputError("give --expert or --checkpoint, not both", field="--expert")
        from multipark.expert.planner import ExpertPlanner

        planner, settings = ExpertPlanner(time_limit=args.expert_time_limit), {"time_limit": args.expert_time_limit}
    else:
        planner, settings = learned_planner_from_args(args, scenes, args.scenes)
    replan = not args.no_replan
    config = DriveConfig(replan_at_gear_shift=replan, drift_distance=DriveConfig.drift_distance if replan else 1e9,
                         drift_heading_deg=DriveConfig.drift_heading_deg if replan else 1e9,
                         stop_short_attempts=args.stop_short_attempts if replan else 0, time_limit=args.time_limit)
    settings = {**settings, "drive": {"replan": replan, "stop_short_attempts": config.stop_short_attempts,
                                      "time_limit": config.time_limit}}
    driver = ClosedLoopDriver(planner, config)
    partial = _partial(args.out)
    done = _finished(partial, settings, {s.id for s in scenes}) if args.resume else {}
    todo = [s for s in scenes if s.id not in done]
    if not args.resume or not partial.exists() or not done:
        partial.write_text(json.dumps({"settings": settings}) + "\n")
    bar = tqdm(total=len(scenes), initial=len(done), desc="drive", unit="scene", disable=args.no_progress,
               dynamic_ncols=True)

    def save(d) -> None:
        with open(partial, "a") as f:
            f.write(json.dumps(drive_to_dict(d)) + "\n")
        bar.update(1)

    try:
        for d in drive_scenes(driver, todo, args.workers, done=save):
            done[d.scene_id] = d
    finally:
        bar.close()
    drives = [done[s.id] for s in scenes]
    write_drives(args.out, planner.name, drives, extra=settings)
    partial.unlink(missing_ok=True)
    parked = sum(d.reason == "parked" for d in drives)
    sys.stdout.write(f"parked {parked}/{len(drives)} scenes; wrote {args.out}\n")
    return 0
