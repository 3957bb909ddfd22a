"""Camera-mode planning on a tuning set, for several OCC thresholds: success and collision per difficulty.

A camera planner tests its candidates (the beam's segments and the safety selection) against its
network's own OCC head, a cell counted occupied from a probability (``CameraPlanner.occ_threshold``,
``multipark plan --occ-threshold``). This benchmark plans the same scenes at each threshold of
``--thresholds`` and scores the plans on the true obstacles with the metrics module that
``multipark evaluate`` uses, so that the threshold is chosen on a tuning set: ``--n`` generated
scenes per difficulty (mixed slot types) from ``--seed`` (default 2024; never the fixed test
suites' 1001). Each scene is rendered from its start (look seed ``--camera-seed``) once per
threshold, as ``multipark plan --checkpoint camera`` does. ``--workers K`` runs K difficulties at
once in single-threaded processes. Prints a Markdown table with machine information and a Wilson
95 % interval on every success rate (``--out`` also writes it).

    python benchmarks/bench_camera_planning.py --checkpoint runs/cam/weights.pt --n 100 --seed 2024 \
        --thresholds 0.1,0.2,0.3,0.4,0.5,0.6,0.7 --workers 2 --out runs/tune/camera_threshold.md

(the grid and the 300 scenes over which the camera planner's default threshold was chosen,
docs/benchmarks/camera_options_ab.md).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core, before numpy loads

import argparse  # noqa: E402
import multiprocessing  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from functools import partial  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from machine import cpu_name  # noqa: E402  (benchmarks/machine.py, beside this script)

from multipark.io.atomic import write_bytes_atomic  # noqa: E402
from multipark.metrics.interval import wilson  # noqa: E402

DIFFICULTIES = ("normal", "complex", "extreme")
THRESHOLD_GRID = "0.1,0.2,0.3,0.4,0.5,0.6,0.7"  # the grid the default threshold was chosen over


def _run(difficulty: str, checkpoint: str, n: int, seed: int, camera_seed: int, thresholds: tuple[float, ...]
         ) -> list[dict]:
    """Every threshold on one difficulty (a top-level function for worker processes)."""
    import torch

    from multipark.metrics.evaluate import evaluate
    from multipark.plan import PlanFile
    from multipark.planner.factory import learned_planner
    from multipark.scenes.generator import generate_scenes

    torch.set_num_threads(1)
    scenes = generate_scenes(difficulty, "mixed", n, seed)
    rows = []
    for t in thresholds:
        planner = learned_planner(checkpoint, camera_seed=camera_seed, occ_threshold=t)
        times, plans = [], []
        for s in scenes:
            t0 = time.perf_counter()
            plans.append(planner.plan(s))
            times.append((time.perf_counter() - t0) * 1000.0)
        m = evaluate(scenes, PlanFile(planner=planner.name, plans=plans), progress=False)["overall"]
        rows.append({"difficulty": difficulty, "threshold": t, "scenes": len(scenes), "succ": m["succ_rate"],
                     "coll": m["coll_rate"],
                     "median_ms": float(np.median(times))})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default="camera", help="camera-mode weights (default: the shipped 'camera')")
    ap.add_argument("--n", type=int, default=100, help="scenes per difficulty (default: 100)")
    ap.add_argument("--seed", type=int, default=2024, help="scene seed (default: 2024; not the test suites' 1001)")
    ap.add_argument("--camera-seed", type=int, default=0, help="seed of the rendered images' look (default: 0)")
    ap.add_argument("--thresholds", default=THRESHOLD_GRID,
                    help=f"comma-separated OCC thresholds (default: {THRESHOLD_GRID})")
    ap.add_argument("--workers", type=int, default=1, help="difficulties planned at once (default: 1)")
    ap.add_argument("--out", default="", help="also write the table here")
    args = ap.parse_args()
    if args.seed == 1001:
        ap.error("seed 1001 is the fixed test suites'; tune on another")
    if args.n < 1 or args.workers < 1:
        ap.error("--n and --workers must be at least 1")
    try:
        thresholds = tuple(float(t) for t in args.thresholds.split(",") if t.strip())
    except ValueError:
        ap.error(f"--thresholds: not a comma-separated list of numbers: {args.thresholds!r}")
    if not thresholds or not all(0.0 < t <= 1.0 for t in thresholds):
        ap.error(f"--thresholds: each must be in (0, 1], got {args.thresholds!r}")
    from multipark.io.errors import InputError
    from multipark.planner.factory import resolve_checkpoint

    try:
        checkpoint = str(resolve_checkpoint(args.checkpoint))
    except InputError as e:  # a shipped name not installed
        raise SystemExit(f"{args.checkpoint}: {e}") from None
    if not Path(checkpoint).exists():
        raise SystemExit(f"{checkpoint}: no such checkpoint")
    from multipark.planner.factory import learned_planner

    if not hasattr(learned_planner(checkpoint), "sensor"):
        raise SystemExit(f"{checkpoint}: not a camera-mode checkpoint")
    t0 = time.perf_counter()
    work = partial(_run, checkpoint=checkpoint, n=args.n, seed=args.seed, camera_seed=args.camera_seed,
                   thresholds=thresholds)
    if args.workers > 1:
        with multiprocessing.get_context("spawn").Pool(min(args.workers, len(DIFFICULTIES))) as pool:
            results = pool.map(work, DIFFICULTIES)
    else:
        results = [work(d) for d in DIFFICULTIES]
    rows = [r for part in results for r in part]
    cmd = "python benchmarks/bench_camera_planning.py " + " ".join(
        a if " " not in a else repr(a) for a in sys.argv[1:])
    lines = ["# Camera-mode planning by OCC threshold, on a tuning set", "", f"`{cmd}`", "",
             f"- Machine: {cpu_name()}, {os.cpu_count()} cores, {platform.platform()}; batch 1, one thread per "
             f"process, {args.workers} process(es) at once; {time.perf_counter() - t0:.0f} s wall.",
             f"- Checkpoint: `{args.checkpoint}` ({checkpoint}); the planner's defaults otherwise (beam decoding, "
             "safety selection).",
             f"- Scenes: {args.n} per difficulty, generated with seed {args.seed}, mixed slot types (a tuning set: "
             f"not the fixed test suites); images rendered from each start with look seed {args.camera_seed}.",
             "- Cells: success rate [Wilson 95 % interval] / collision rate / median ms of the whole plan per "
             "scene (rendering included), scored on the true obstacles.", "",
             "| OCC threshold | " + " | ".join(DIFFICULTIES) + " | all |", "|---|" + "---|" * (len(DIFFICULTIES) + 1)]
    for t in thresholds:
        cells, succ, coll, total = [], 0.0, 0.0, 0
        for d in DIFFICULTIES:
            r = next(x for x in rows if x["difficulty"] == d and x["threshold"] == t)
            lo, hi = wilson(round(r["succ"] * r["scenes"]), r["scenes"])
            cells.append(f"{r['succ']:.2f} [{lo:.2f}, {hi:.2f}] / {r['coll']:.2f} / {r['median_ms']:.0f}")
            succ += r["succ"] * r["scenes"]
            coll += r["coll"] * r["scenes"]
            total += r["scenes"]
        lo, hi = wilson(round(succ), total)
        cells.append(f"{succ / total:.2f} [{lo:.2f}, {hi:.2f}] / {coll / total:.2f}")
        lines.append(f"| {t:g} | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        write_bytes_atomic(args.out, text.encode())


if __name__ == "__main__":
    main()
