"""Measure the tracking error and the simulation speed of :func:`~multipark.sim.drive_path`.

Drives hand-built paths (lines, circles, arcs, Reeds–Shepp words at 1.1 R_min) and the expert's
paths on generated scenes (``--count`` per difficulty × slot type, seed ``--seed``), and prints
per scene and pooled: the p95 and largest |cross-track error|, the final pose's distance and
heading error to the path's end, the reason, and the simulation speed as simulated seconds per
CPU second of the process (one thread: run it under ``OMP_NUM_THREADS=1``). Planning is done
before the clock starts, so the speed excludes it.

    OMP_NUM_THREADS=1 python -m multipark.sim.measure --count 4 --seed 11
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from multipark.expert.pieces import sample_pieces
from multipark.expert.reeds_shepp import rs_path
from multipark.geometry.se2 import wrap_angle
from multipark.plan import Path, Segment
from multipark.sim.mpc import MPCConfig
from multipark.sim.tracking import drive_path
from multipark.sim.vehicle_model import SimConfig
from multipark.vehicle import DEFAULT_VEHICLE


def hand_built_paths() -> dict[str, Path]:
    """Lines, circles and multi-segment arc/line and Reeds–Shepp paths at curvature ``1 / (1.1 R_min)``."""
    k = 1.0 / (1.1 * DEFAULT_VEHICLE.min_turning_radius)

    def pieces(p) -> Path:
        return Path([Segment(g, q) for g, q in sample_pieces(np.zeros(3), p, 0.25)])

    def rs(goal) -> Path:
        return Path([Segment(g, q) for g, q in rs_path(np.zeros(3), np.asarray(goal, dtype=float), 1.0 / k, 0.25)])

    return {
        "line-forward": pieces([(8.0, 0.0)]),
        "line-reverse": pieces([(-8.0, 0.0)]),
        "circle-forward": pieces([(1.5 * math.pi / k, k)]),
        "circle-reverse": pieces([(-1.5 * math.pi / k, k)]),
        "arc-line-arc": pieces([(3.0, 0.0), (4.0, k), (-2.0, 0.0), (-3.0, -k), (2.5, 0.15)]),
        "s-flip": pieces([(4.0, k), (4.0, -k)]),
        "rs-reverse-in": rs([6.0, -4.0, math.pi / 2]),
        "rs-turnaround": rs([-3.0, 3.0, math.pi]),
    }


def expert_paths(count: int, seed: int) -> dict[str, Path]:
    """The expert's paths on ``count`` generated scenes per difficulty × slot type (unsolved ones left out)."""
    from multipark.expert import ExpertPlanner
    from multipark.scenes.generator import generate_scenes

    planner = ExpertPlanner()
    out: dict[str, Path] = {}
    for difficulty in ("normal", "complex", "extreme"):
        for slot_type in ("perpendicular", "parallel", "angled"):
            for scene in generate_scenes(difficulty, slot_type, count, seed):
                plan = planner.plan(scene)
                if plan.ok and plan.path is not None:
                    out[scene.id] = plan.path
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--count", type=int, default=4, help="generated scenes per difficulty and slot type (0: none)")
    ap.add_argument("--seed", type=int, default=11, help="scene seed")
    ap.add_argument("--delay", type=int, default=0, help="actuator delay [steps]")
    ap.add_argument("--steer-noise", type=float, default=0.0, help="std of the wheel-angle command noise [rad]")
    ap.add_argument("--accel-noise", type=float, default=0.0, help="std of the acceleration command noise [m/s²]")
    ap.add_argument("--noise-seed", type=int, default=0)
    ap.add_argument("--horizon", type=int, default=MPCConfig().horizon, help="MPC steps")
    ap.add_argument("--mpc-dt", type=float, default=MPCConfig().dt, help="MPC step [s]")
    args = ap.parse_args(argv)
    sim = SimConfig(delay_steps=args.delay, steer_noise=args.steer_noise, accel_noise=args.accel_noise,
                    seed=args.noise_seed)
    mpc = MPCConfig(horizon=args.horizon, dt=args.mpc_dt)
    groups = {"hand-built": hand_built_paths()}
    if args.count > 0:
        groups["expert"] = expert_paths(args.count, args.seed)
    print(f"sim {sim}\nmpc horizon {mpc.horizon} x {mpc.dt} s")
    print(f"{'path':42s} {'segs':>4s} {'p95 ct':>7s} {'max ct':>7s} {'end m':>6s} {'end deg':>7s} {'sim s':>6s}  reason")
    for name, paths in groups.items():
        pooled, ends, yaws, sim_s, cpu_s, planned, reasons = [], [], [], 0.0, 0.0, 0.0, {}
        for pid, path in paths.items():
            t0 = time.process_time()
            res = drive_path(path, sim=sim, mpc=mpc)
            cpu_s += time.process_time() - t0
            sim_s += res.duration
            planned += res.planned_time
            ct = np.abs(res.cross_track)
            end, final = path.final_pose(), res.final_pose
            d = math.hypot(*(final[:2] - end[:2]))
            y = abs(math.degrees(float(wrap_angle(final[2] - end[2]))))
            pooled.append(ct)
            ends.append(d)
            yaws.append(y)
            reasons[res.reason] = reasons.get(res.reason, 0) + 1
            print(f"{pid:42s} {len(path.segments):4d} {np.percentile(ct, 95):7.4f} {ct.max():7.4f} {d:6.3f} {y:7.2f} "
                  f"{res.duration:6.1f}  {res.reason}")
        allct = np.concatenate(pooled)
        print(f"== {name}: {len(paths)} paths, {sum(len(p.segments) for p in paths.values())} segments; pooled p95 "
              f"|cross-track| {np.percentile(allct, 95):.4f} m, max {allct.max():.4f} m; worst end {max(ends):.3f} m / "
              f"{max(yaws):.2f} deg; {reasons}; {sim_s:.0f} s simulated ({planned:.0f} s of speed profiles) in {cpu_s:.2f} CPU s = "
              f"{sim_s / max(cpu_s, 1e-9):.0f}x real time per core")


if __name__ == "__main__":
    main()
