"""Closed loop against open loop on the fixed suites, movers, tracking error and simulation speed.

For each planner (the expert; the shipped MultiPark; optionally a camera checkpoint) and each
level, the first ``--scenes`` scenes of the fixed suites are planned once (open loop, ``multipark
plan`` / ``expert`` semantics) and driven in closed loop (``multipark drive``: replanning at gear
shifts, after drifting and after stopping short); both are scored exactly (``multipark
evaluate``). The same scenes with ``--movers`` movers each (``add_movers``, seeded from
``--mover-seed`` and the scene id) are driven again, to count mover collisions and the time lost
yielding. Per drive, the worker's process time minus the planning time gives the simulation
speed; the cross-track error is each executed pose's distance to the path it was driving.

A mover collision is *avoidable* when the car was moving at the contact and the mover had been
within the car's stopping distance (reaction 0.4 s plus v²/2a at 2 m/s²) plus its footprint for
longer than that stopping time before it; a mover walking into a standing car is not.

    python benchmarks/bench_closed_loop.py --suites runs/suites --scenes 100 --workers 2 \\
        --work runs/closed_loop --out docs/benchmarks/closed_loop.md

Resumable: each planner x level x setting writes ``WORK/NAME-LEVEL-SETTING-nSCENES.json`` (drives or plans)
and is skipped when present (``-nSCENES`` in the name: another ``--scenes`` is driven anew).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import platform
import sys
import time
from pathlib import Path

import numpy as np
import shapely

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from machine import cpu_name  # noqa: E402

from multipark.io.drive_io import drive_from_dict, drive_to_dict  # noqa: E402
from multipark.io.scene_io import read_scenes  # noqa: E402
from multipark.metrics.closed_loop import evaluate_drives  # noqa: E402
from multipark.metrics.evaluate import evaluate  # noqa: E402
from multipark.metrics.interval import rate_text  # noqa: E402
from multipark.plan import PlanFile  # noqa: E402
from multipark.scenes.movers import add_movers  # noqa: E402
from multipark.sim.closed_loop import ClosedLoopDriver  # noqa: E402

LEVELS = ("normal", "complex", "extreme")
REACTION, DECEL = 0.4, 2.0


def make_planner(name: str, checkpoint: str | None):
    if name == "expert":
        from multipark.expert.planner import ExpertPlanner

        return ExpertPlanner()
    from multipark.planner.factory import learned_planner

    return learned_planner(checkpoint)


_WORKER: dict = {}


class TimedPlanner:
    """A planner that adds up the process time of its plans."""

    def __init__(self, planner):
        self.planner, self.name, self.cpu = planner, planner.name, 0.0

    def plan(self, scene):
        t0 = time.process_time()
        try:
            return self.planner.plan(scene)
        finally:
            self.cpu += time.process_time() - t0


def _init(name: str, checkpoint: str | None) -> None:
    import torch

    torch.set_num_threads(1)
    planner = make_planner(name, checkpoint)
    _WORKER["planner"] = planner
    _WORKER["timed"] = TimedPlanner(planner)
    _WORKER["driver"] = ClosedLoopDriver(_WORKER["timed"])


def _plan(scene):
    return _WORKER["planner"].plan(scene)


def _drive(scene):
    timed = _WORKER["timed"]
    t0, p0 = time.process_time(), timed.cpu
    d = _WORKER["driver"].drive(scene)
    return drive_to_dict(d), time.process_time() - t0, timed.cpu - p0  # all, planning [s of process time]


def pool_map(fn, items, name, checkpoint, workers):
    ctx = mp.get_context("spawn")
    with ctx.Pool(workers, initializer=_init, initargs=(name, checkpoint)) as pool:
        return list(pool.imap(fn, items, chunksize=1))


def with_movers(scenes, count: int, seed: int):
    out = []
    for s in scenes:
        rng = np.random.default_rng([seed, *s.id.encode()])
        try:
            out.append(add_movers(s, rng, count))
        except ValueError:
            out.append(s)  # no room for a mover: driven without
    return out


def cross_track(drive) -> np.ndarray:
    """Each executed row's distance to the path being driven (the latest plan at or before its time) [m]."""
    plans = sorted(drive.plans, key=lambda p: p["t"])
    if not plans:
        return np.zeros(0)
    times = np.array([p["t"] for p in plans])
    lines = [shapely.LineString(np.concatenate([np.asarray(s["poses"])[:, :2] for s in p["path"]["segments"]]))
             for p in plans]
    rows = drive.trajectory
    which = np.clip(np.searchsorted(times, rows[:, 0], side="right") - 1, 0, len(plans) - 1)
    pts = shapely.points(rows[:, 1:3])
    return np.array([lines[k].distance(p) for k, p in zip(which, pts)])


def mover_contacts(scene, drive) -> tuple[int, int]:
    """(avoidable, unavoidable) mover contacts of a drive (module docstring)."""
    if not scene.movers:
        return 0, 0
    rows = drive.trajectory
    feet = scene.vehicle.footprint(rows[:, 1:4])
    avoidable = unavoidable = 0
    for m in scene.movers:
        polys, present = m.polygons_at(rows[:, 0])
        hit = np.zeros(len(rows), dtype=bool)
        for i in np.nonzero(present)[0]:
            hit[i] = shapely.Polygon(feet[i]).intersects(shapely.Polygon(polys[i]))
        if not hit.any():
            continue
        i = int(np.argmax(hit))
        v = abs(rows[i, 4])
        stop_t = REACTION + v / DECEL
        reach = v * REACTION + v * v / (2 * DECEL) + 1.0
        car = shapely.Polygon(feet[i])
        seen = [j for j in range(i + 1) if present[j] and rows[i, 0] - rows[j, 0] <= stop_t + 1e-9]
        near_long = all(car.distance(shapely.Polygon(polys[j])) <= reach for j in seen) and len(seen) > 0 and \
            rows[i, 0] - rows[seen[0], 0] >= stop_t - 1e-9
        if v > 1e-6 and near_long:
            avoidable += 1
        else:
            unavoidable += 1
    return avoidable, unavoidable


def load_or(path: Path, make):
    if path.exists():
        return json.loads(path.read_text())
    obj = make()
    path.write_text(json.dumps(obj))
    return obj


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suites", default="runs/suites")
    ap.add_argument("--scenes", type=int, default=100, help="first N scenes of each level's suite")
    ap.add_argument("--planners", default="expert,multipark", help="expert, multipark (the shipped raster "
                                                                   "checkpoint), camera (the shipped camera one)")
    ap.add_argument("--movers", type=int, default=2, help="movers per scene in the mover setting")
    ap.add_argument("--mover-seed", type=int, default=7)
    ap.add_argument("--mover-planners", default="multipark", help="planners also driven with movers")
    ap.add_argument("--levels", default=",".join(LEVELS), help="comma-separated levels to run")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--work", default="runs/closed_loop")
    ap.add_argument("--out", default="docs/benchmarks/closed_loop.md")
    args = ap.parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    checkpoints = {"expert": None, "multipark": "default", "camera": "camera"}
    suites = {lv: read_scenes(Path(args.suites) / f"test-{lv}.json")[:args.scenes] for lv in args.levels.split(",")}
    results: dict = {}
    speed = {"sim_s": 0.0, "cpu_s": 0.0, "plan_s": 0.0}
    crosses = []
    for name in args.planners.split(","):
        ckpt = checkpoints[name]
        settings = [("open", False), ("closed", False)]
        if name in args.mover_planners.split(","):
            settings.append(("movers", True))
        for lv in [lv for lv in LEVELS if lv in args.levels.split(",")]:
            for setting, movers in settings:
                scenes = with_movers(suites[lv], args.movers, args.mover_seed) if movers else suites[lv]
                path = work / f"{name}-{lv}-{setting}-n{args.scenes}.json"
                t0 = time.time()
                if setting == "open":
                    obj = load_or(path, lambda sc=scenes, n=name, ck=ckpt: [
                        p.to_dict() for p in pool_map(_plan, sc, n, ck, args.workers)])
                    from multipark.io.plan_io import plan_from_dict

                    plans = [plan_from_dict(p) for p in obj]
                    res = evaluate(scenes, PlanFile(planner=name, plans=plans), progress=False)
                else:
                    obj = load_or(path, lambda sc=scenes, n=name, ck=ckpt: pool_map(_drive, sc, n, ck, args.workers))
                    drives = [drive_from_dict(d) for d, _, _ in obj]
                    res = evaluate_drives(scenes, name, drives, progress=False)
                    for (_, cpu, plan_s), drv in zip(obj, drives):
                        speed["sim_s"] += float(drv.trajectory[-1, 0] - drv.trajectory[0, 0])
                        speed["cpu_s"] += cpu
                        speed["plan_s"] += plan_s
                        if setting == "closed":
                            crosses.append(cross_track(drv))
                    res["contacts"] = [mover_contacts(s, drv) for s, drv in zip(scenes, drives)]
                    res["durations"] = {drv.scene_id: float(drv.trajectory[-1, 0]) for drv in drives
                                        if drv.reason == "parked"}
                results[(name, lv, setting)] = res
                print(f"{name} {lv} {setting}: success {rate_text(sum(r['success'] for r in res['scenes']), len(res['scenes']))} "
                      f"({time.time() - t0:.0f} s)", flush=True)
    write_report(args, results, speed, crosses)


def write_report(args, results: dict, speed: dict, crosses: list) -> None:
    lines = ["# Closed loop against open loop", "",
             "Written by `benchmarks/bench_closed_loop.py` (its docstring has the definitions):", "",
             f"    python benchmarks/bench_closed_loop.py --suites {args.suites} --scenes {args.scenes} --levels {args.levels} --planners "
             f"{args.planners} --movers {args.movers} --mover-seed {args.mover_seed} --mover-planners "
             f"{args.mover_planners} --workers {args.workers} --work {args.work} --out {args.out}", "",
             f"Machine: {cpu_name()}, {platform.platform()}; {args.workers} worker processes of one thread. Data: the "
             f"first {args.scenes} scenes of each fixed suite (`multipark suites`, seed 1001). Closed loop: "
             "`multipark drive` defaults (20 Hz bicycle, MPC, replanning at every gear shift, after 0.5 m / 20° "
             "of drift and after stopping short of the slot, up to 3 times; 240 s limit). The simulated clock "
             "stands while the car plans (it plans standing). Scores: `multipark evaluate` on the executed "
             "trajectory (closed) or the plan (open).", "",
             "| planner | level | open succ [95 % CI] | closed succ [95 % CI] | open coll | closed coll | "
             "closed-only collisions | time to park med [s] | replans | reasons |",
             "|---|---|---|---|---:|---:|---:|---:|---:|---|"]
    for (name, lv, setting), res in results.items():
        if setting != "closed":
            continue
        op = results[(name, lv, "open")]
        o_rows = {r["scene_id"]: r for r in op["scenes"]}
        c_rows = res["scenes"]
        new_coll = sum(bool(r["collision"]) and not o_rows[r["scene_id"]]["collision"] for r in c_rows)
        m = res["overall"]
        lines.append(f"| {name} | {lv} | {rate_text(sum(r['success'] for r in op['scenes']), len(op['scenes']))} | "
                     f"{rate_text(sum(r['success'] for r in c_rows), len(c_rows))} | "
                     f"{op['overall']['coll_rate']:.3f} | {m['coll_rate']:.3f} | {new_coll} | "
                     f"{m.get('time_to_park_median') or float('nan'):.1f} | {m.get('replans_mean') or 0:.2f} | "
                     f"{', '.join(f'{k} {v}' for k, v in sorted(m.get('reasons', {}).items()))} |")
    mover_rows = [(k, v) for k, v in results.items() if k[2] == "movers"]
    if mover_rows:
        lines += ["", f"## With movers ({args.movers} per scene, `add_movers`, seed {args.mover_seed})", "",
                  "| planner | level | succ [95 % CI] | avoidable mover contacts | unavoidable (car standing) | "
                  "mover coll rate | time lost yielding, median / mean [s] (scenes parked both ways) |",
                  "|---|---|---|---:|---:|---:|---|"]
        for (name, lv, _), res in mover_rows:
            base = results[(name, lv, "closed")]["durations"]
            lost = [t - base[k] for k, t in res["durations"].items() if k in base]
            av = sum(a for a, _ in res["contacts"])
            un = sum(u for _, u in res["contacts"])
            rows = res["scenes"]
            lines.append(f"| {name} | {lv} | {rate_text(sum(r['success'] for r in rows), len(rows))} | {av} | {un} | "
                         f"{res['overall'].get('mover_coll_rate', 0):.3f} | "
                         + (f"{np.median(lost):.1f} / {np.mean(lost):.1f} ({len(lost)})" if lost else "–") + " |")
    ct = np.concatenate(crosses) if crosses else np.zeros(0)
    sim_cpu = speed["cpu_s"] - speed["plan_s"]
    lines += ["", "## Tracking and speed", "",
              f"- Cross-track error (each executed pose's distance to the path it drove, no movers, every planner "
              f"and level): p50 {np.percentile(ct, 50):.3f} m, p95 {np.percentile(ct, 95):.3f} m, max "
              f"{ct.max():.3f} m over {len(ct)} rows." if len(ct) else "- no drives",
              f"- Simulation speed: {speed['sim_s']:.0f} s simulated in {sim_cpu:.0f} s of process time without "
              f"planning = {speed['sim_s'] / max(sim_cpu, 1e-9):.0f}x real time per core; with planning "
              f"{speed['sim_s'] / max(speed['cpu_s'], 1e-9):.0f}x."]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
