"""Benchmark of the expert planner, per difficulty × slot type, one core per scene.

For each cell, ``--n`` scenes are generated (``generate_scenes(difficulty, slot_type, n, seed)``)
and planned with :class:`multipark.expert.ExpertPlanner`; the DLP scenes are planned too when
their file is there. The expert's budget is ``--max-expansions`` search expansions per scene
(deterministic: the same plans on any machine); ``--time-limit`` is only its safety cap, and
the scenes where that cap fired are counted. Reported per cell: success (the metrics' success
— cover rate > 0.9, no collision, a valid path), median and p95 planning time, mean gear
shifts and path length of successful plans, mean distinct solutions per scene (selected path +
candidates), and the share of emitted candidate paths that pass the same checks. Prints a
Markdown table with machine information. ``--workers K`` plans K scenes at once in separate
single-threaded processes (use no more than the machine has cores, or the times measure the
contention). Tune on other seeds than the fixed test suites' (1001), e.g. ``--seed 2024``.

    python benchmarks/bench_expert.py --n 10 --seed 2024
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

import numpy as np  # noqa: E402
from machine import cpu_name  # noqa: E402  (benchmarks/machine.py, beside this script)

from multipark.checks import cover_rate, path_problems  # noqa: E402
from multipark.collision import ExactCollisionChecker  # noqa: E402
from multipark.expert import ExpertConfig, ExpertPlanner  # noqa: E402
from multipark.io import read_scenes  # noqa: E402
from multipark.metrics import score_plan  # noqa: E402
from multipark.scenes.model import Scene  # noqa: E402

DIFFICULTIES = ("normal", "complex", "extreme")
SLOT_TYPES = ("perpendicular", "parallel", "angled")
DLP_DEFAULT = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "dlp_dev.json")


def _candidate_ok(scene: Scene, path, exact: ExactCollisionChecker) -> bool:
    return (not path_problems(path, scene) and not exact.path_collides(path, 0.1).any()
            and cover_rate(scene, path.final_pose()) > 0.9)


def _evaluate(scene: Scene, max_expansions: int, time_limit: float) -> dict:
    """Plan one scene with a fresh expert and score it (a top-level function for worker processes)."""
    planner = ExpertPlanner(max_expansions=max_expansions, time_limit=time_limit)
    plan = planner.plan(scene)
    m = score_plan(scene, plan)
    t = plan.time_ms / 1e3
    good = bool(m["success"])
    capped = bool(plan.extra.get("expert", {}).get("time_capped"))
    out = {"id": scene.id, "time": t, "good": good, "capped": capped,
           "shifts": m["gear_shifts"], "length": m["path_length"],
           "solutions": (1 + len(plan.candidates)) if plan.ok else 0, "candidates": len(plan.candidates),
           "candidates_good": 0,
           "failure": "" if good else (plan.error or "; ".join(m.get("problems") or []) or "not a success")}
    if plan.candidates:
        exact = ExactCollisionChecker(scene)
        out["candidates_good"] = sum(_candidate_ok(scene, c.path, exact) for c in plan.candidates)
    return out


def run_cell(name: str, scenes: list[Scene], max_expansions: int, time_limit: float, verbose: bool,
             pool=None) -> dict:
    """Plan and score every scene of one cell (in ``pool``'s worker processes when given)."""
    work = partial(_evaluate, max_expansions=max_expansions, time_limit=time_limit)
    results = pool.imap(work, scenes) if pool is not None else map(work, scenes)
    times, ok, shifts, lengths, sols = [], [], [], [], []
    cand_total = cand_good = capped = 0
    failures = []
    for r in results:
        capped += r["capped"]
        times.append(r["time"])
        ok.append(r["good"])
        if r["good"]:
            shifts.append(r["shifts"])
            lengths.append(r["length"])
        else:
            failures.append(f"{r['id']}: {r['failure']}")
        sols.append(r["solutions"])
        cand_total += r["candidates"]
        cand_good += r["candidates_good"]
        if verbose:
            print(f"  {r['id']}: {'ok' if r['good'] else 'FAIL'} {r['time']:.3f} s {r['solutions']} paths",
                  file=sys.stderr, flush=True)
    return {
        "cell": name, "scenes": len(scenes), "success": float(np.mean(ok)) if ok else float("nan"),
        "median_s": float(np.median(times)) if times else float("nan"),
        "p95_s": float(np.percentile(times, 95)) if times else float("nan"),
        "shifts": float(np.mean(shifts)) if shifts else float("nan"),
        "length": float(np.mean(lengths)) if lengths else float("nan"),
        "solutions": float(np.mean(sols)) if sols else float("nan"),
        "candidates_valid": (cand_good / cand_total) if cand_total else float("nan"),
        "failures": failures,
        "capped": capped,
    }


def _f(value: float, fmt: str, scale: float = 1.0, unit: str = "") -> str:
    """``value`` formatted, or a dash when there is none (NaN)."""
    return "–" if not np.isfinite(value) else f"{scale * value:{fmt}}{unit}"


def format_rows(rows: list[dict]) -> str:
    head = ("| cell | scenes | success | median [s] | p95 [s] | gear shifts | length [m] | solutions "
            "| candidates valid |")
    lines = [head, "|" + "---|" * 9]
    for r in rows:
        lines.append(f"| {r['cell']} | {r['scenes']} | {_f(r['success'], '.1f', 100, ' %')} | "
                     f"{_f(r['median_s'], '.3f')} | {_f(r['p95_s'], '.3f')} | {_f(r['shifts'], '.2f')} | "
                     f"{_f(r['length'], '.1f')} | {_f(r['solutions'], '.2f')} | "
                     f"{_f(r['candidates_valid'], '.1f', 100, ' %')} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=10, help="scenes per difficulty × slot type (default 10)")
    ap.add_argument("--max-expansions", type=int, default=ExpertConfig.max_expansions,
                    help=f"the expert's budget per scene in search expansions (default {ExpertConfig.max_expansions})")
    ap.add_argument("--time-limit", type=float, default=ExpertConfig.time_limit,
                    help=f"safety cap on the wall time per scene [s] (default {ExpertConfig.time_limit:g})")
    ap.add_argument("--seed", type=int, default=0, help="scene generator seed (default 0)")
    ap.add_argument("--difficulties", default=",".join(DIFFICULTIES), help="comma-separated difficulties")
    ap.add_argument("--types", default=",".join(SLOT_TYPES), help="comma-separated slot types")
    ap.add_argument("--dlp", default=DLP_DEFAULT, help="DLP scene file (skipped when absent; '' to skip)")
    ap.add_argument("--dlp-n", type=int, default=0, help="plan only the first N DLP scenes (0: all)")
    ap.add_argument("--out", default="", help="also write the Markdown report to this file")
    ap.add_argument("--verbose", action="store_true", help="one line per scene on stderr")
    ap.add_argument("--workers", type=int, default=1,
                    help="worker processes, each planning one scene at a time on one core (default 1)")
    args = ap.parse_args(argv)
    if args.n <= 0 or args.max_expansions <= 0 or args.time_limit <= 0 or args.workers <= 0:
        ap.error("--n, --max-expansions, --time-limit and --workers must be positive")

    from multipark.scenes.generator import generate_scenes

    rows = []
    t0 = time.perf_counter()
    pool = multiprocessing.get_context("fork").Pool(args.workers) if args.workers > 1 else None
    try:
        for d in [x for x in args.difficulties.split(",") if x]:
            for t in [x for x in args.types.split(",") if x]:
                scenes = generate_scenes(d, t, args.n, args.seed)
                rows.append(run_cell(f"{d} / {t}", scenes, args.max_expansions, args.time_limit, args.verbose,
                                     pool))
                print(format_rows(rows[-1:]).splitlines()[-1], file=sys.stderr, flush=True)
        if args.dlp and os.path.exists(args.dlp):
            scenes = read_scenes(args.dlp)
            if args.dlp_n > 0:
                scenes = scenes[: args.dlp_n]
            rows.append(run_cell("real / DLP", scenes, args.max_expansions, args.time_limit, args.verbose, pool))
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    wall = time.perf_counter() - t0
    command = " ".join([os.path.relpath(sys.argv[0])] + (argv if argv is not None else sys.argv[1:]))
    report = [
        "# Expert planner benchmark", "",
        f"- command: `python {command}`",
        f"- scenes: `generate_scenes(difficulty, slot_type, {args.n}, seed={args.seed})` per cell"
        + (f"; DLP: `{os.path.normpath(args.dlp)}`" if args.dlp and os.path.exists(args.dlp) else ""),
        f"- budget: {args.max_expansions} search expansions per scene (time cap {args.time_limit:g} s, fired for "
        f"{sum(r['capped'] for r in rows)} scenes), one scene per process, "
        f"{args.workers} process{'es' if args.workers > 1 else ''} at once, BLAS threads 1",
        f"- machine: {cpu_name()}, {os.cpu_count()} logical CPUs, Python {platform.python_version()}, "
        f"numpy {np.__version__}, {platform.system()} {platform.release()}",
        f"- wall time: {wall:.0f} s", "",
        format_rows(rows), "",
    ]
    fails = [f for r in rows for f in r["failures"]]
    if fails:
        report += ["Failures:", ""] + [f"- {f}" for f in fails] + [""]
    text = "\n".join(report)
    print(text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
