"""Benchmark of the learned planner's safety selection: success, collision and avoidable collisions.

Every scene of the given scene files is planned with the learned planner (batch 1, one thread per
process) and scored on the true obstacles by the metrics module that ``multipark evaluate``
uses (:func:`multipark.metrics.scene_metrics.score_plan`: exact footprint-versus-polygon test on
the path densified to 0.1 m). For every selected path that collides, each of the plan's other
candidates is checked the same way: the collision is *avoidable* when at least one candidate is
collision-free (and *avoidable with a success* when one is a success as well). Per difficulty
it reports the success and collision rates with 95% Wilson intervals, the colliding selections,
the avoidable ones, and the median / p95 time of the whole ``plan`` call. Prints a Markdown
table with machine information (``--out`` also writes it; ``--json`` the per-scene rows).

The package is imported from ``PYTHONPATH`` when set, so one script measures several source
trees (the report names the one it imported)::

    multipark suites --out runs/suites
    PYTHONPATH=/tmp/tree-before python benchmarks/bench_selection.py \\
        runs/suites/test-{normal,complex,extreme}.json --workers 2 --out docs/benchmarks/selection.md --label before
    PYTHONPATH=/tmp/tree-after python benchmarks/bench_selection.py \\
        runs/suites/test-{normal,complex,extreme}.json --workers 2 --out docs/benchmarks/selection.md --label after --append

(``/tmp/tree-*``: e.g. ``git worktree add /tmp/tree-after COMMIT``.)
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core, before numpy loads

import argparse  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from functools import partial  # noqa: E402

import numpy as np  # noqa: E402
from branching import branches_text  # noqa: E402  (benchmarks/branching.py, beside this script)
from machine import cpu_name  # noqa: E402  (benchmarks/machine.py, beside this script)

from multipark.metrics.interval import wilson  # noqa: E402

DIFFICULTIES = ("normal", "complex", "extreme", "real")


_PLANNER = None


def _planner(checkpoint: str | None, decoding: str, selection: str, top_k: int, clear_first: bool):
    global _PLANNER
    if _PLANNER is None:
        import torch

        from multipark.planner.learned import LearnedPlanner
        from multipark.planner.selection import SelectionConfig

        torch.set_num_threads(1)
        config = SelectionConfig(clear_first=True) if clear_first else SelectionConfig()
        _PLANNER = LearnedPlanner(checkpoint, top_k=top_k, decoding=decoding, selection=selection,
                                  selection_config=config)
    return _PLANNER


def _run(scenes: list, checkpoint: str | None, decoding: str, selection: str, top_k: int,
         clear_first: bool) -> list[dict]:
    """Plan and score a chunk of scenes (a top-level function for worker processes)."""
    import multipark
    from multipark.collision.exact import ExactCollisionChecker
    from multipark.metrics.scene_metrics import DENSIFY_STEP, score_plan

    planner = _planner(checkpoint, decoding, selection, top_k, clear_first)
    package = os.path.dirname(os.path.abspath(multipark.__file__))
    kinds_of = [[o.kind for o in s.obstacles] for s in scenes]
    rows = []
    for scene, kinds in zip(scenes, kinds_of):
        t0, c0 = time.perf_counter(), time.process_time()
        plan = planner.plan(scene)
        ms, cpu_ms = (time.perf_counter() - t0) * 1000.0, (time.process_time() - c0) * 1000.0
        m = score_plan(scene, plan)
        row = {"package": package, "scene_id": scene.id, "difficulty": scene.difficulty, "success": bool(m["success"]),
               "collision": bool(m["collision"]), "planned": bool(m["planned"]), "time_ms": ms, "cpu_ms": cpu_ms,
               "candidates": 1 + len(plan.candidates) if plan.ok else 0,
               "free_candidate": None, "successful_free_candidate": None, "hit_kinds": []}
        if m["collision"]:
            exact = ExactCollisionChecker(scene)
            hit = exact.colliding_obstacles(_dense(plan.path, DENSIFY_STEP))[1]
            row["hit_kinds"] = sorted({kinds[i] for i in hit})
            free = [c for c in plan.candidates if not exact.path_collides(c.path, DENSIFY_STEP).any()]
            row["free_candidate"] = bool(free)
            row["successful_free_candidate"] = any(
                score_plan(scene, _as_plan(plan, c.path))["success"] for c in free)
        rows.append(row)
    return rows


def _dense(path, step: float) -> np.ndarray:
    from multipark.collision.exact import densify

    return densify(path, step)[0]


def _as_plan(plan, path):
    from dataclasses import replace

    return replace(plan, path=path, candidates=[])


def _describe(path: str, seed: str) -> str:
    """A scene file, its size, digest and generation record (its ``suite`` or ``generator`` entry, else ``--seed``)."""
    with open(path, "rb") as f:
        data = f.read()
    obj = json.loads(data)
    suite = (obj.get("suite") or obj.get("generator")) if isinstance(obj, dict) else None
    made = (", ".join(f"{k} {v}" for k, v in suite.items()) if isinstance(suite, dict)
            else f"seed {seed or 'not given'}")
    return f"`{path}` ({len(obj.get('scenes', []))} scenes, {made}; sha256 {hashlib.sha256(data).hexdigest()[:12]}…)"


def _revision(package: str) -> str:
    """The git commit of the tree holding ``package`` (with ``+changes`` when its files differ from it)."""
    import subprocess

    def git(*cmd: str) -> str:
        return subprocess.run(["git", "-C", package, *cmd], capture_output=True, text=True, check=True).stdout.strip()

    try:
        head = git("rev-parse", "--short", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", ".")
    except (OSError, subprocess.CalledProcessError):
        return "not a git tree"
    return f"commit {head}" + (" +changes" if dirty else "")


def _summary(rows: list[dict]) -> dict:
    n = len(rows)
    succ = sum(r["success"] for r in rows)
    coll = sum(r["collision"] for r in rows)
    times = [r["time_ms"] for r in rows]
    cpu = [r["cpu_ms"] for r in rows]
    return {"cpu_median_ms": float(np.median(cpu)) if cpu else float("nan"),"n": n, "succ": succ, "coll": coll,
            "avoidable": sum(bool(r["free_candidate"]) for r in rows),
            "avoidable_success": sum(bool(r["successful_free_candidate"]) for r in rows),
            "median_ms": float(np.median(times)) if times else float("nan"),
            "p95_ms": float(np.percentile(times, 95)) if times else float("nan")}


def main() -> None:
    from multipark.planner.learned import BEAM_TOP_K, ROLLOUT_TOP_K  # after the thread settings above
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="+", help="scene files (all their scenes are planned)")
    ap.add_argument("--seed", default="", help="the seed of scene files without a suite record, for the report")
    ap.add_argument("--checkpoint", default=None, help="weights (default: the shipped checkpoint)")
    ap.add_argument("--decoding", default="auto", choices=("auto", "beam", "rollout"))
    ap.add_argument("--selection", default="safety", choices=("safety", "score"))
    ap.add_argument("--top-k", type=int, default=None,
                    help="first-segment branches per gear (default: each decoding's, as `multipark plan`: "
                         f"{BEAM_TOP_K} for the beam, {ROLLOUT_TOP_K} for the rollout, within a model's queries)")
    ap.add_argument("--clear-first", action="store_true", help="SelectionConfig(clear_first=True)")
    ap.add_argument("--workers", type=int, default=1, help="single-threaded worker processes (at most 2 here)")
    ap.add_argument("--chunk", type=int, default=10, help="scenes per work item")
    ap.add_argument("--out", default="", help="Markdown report")
    ap.add_argument("--label", default="", help="heading of this run's section")
    ap.add_argument("--append", action="store_true", help="add this run's section to --out instead of replacing it")
    ap.add_argument("--json", default="", help="per-scene rows")
    args = ap.parse_args()

    import multipark
    from multipark.io.scene_io import read_scenes

    package = os.path.dirname(os.path.abspath(multipark.__file__))
    print(f"multipark imported from {package}", flush=True)
    scenes = [s for path in args.scenes for s in read_scenes(path, require_scenes=True)]
    chunks = [scenes[i:i + args.chunk] for i in range(0, len(scenes), args.chunk)]
    work = partial(_run, checkpoint=args.checkpoint, decoding=args.decoding, selection=args.selection,
                   top_k=args.top_k, clear_first=args.clear_first)
    t0 = time.perf_counter()
    if args.workers > 1:
        with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
            results = pool.map(work, chunks, chunksize=1)
    else:
        results = [work(c) for c in chunks]
    wall = time.perf_counter() - t0
    rows = [r for part in results for r in part]
    if any(r.pop("package") != package for r in rows):
        raise SystemExit("a worker imported multipark from another tree than the report names")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump({"package": package, "rows": rows}, f, indent=1)

    groups = [d for d in DIFFICULTIES if any(r["difficulty"] == d for r in rows)]
    groups += sorted({r["difficulty"] for r in rows} - set(groups))
    command = " ".join(["python benchmarks/bench_selection.py", *args.scenes]
                       + ([f"--seed {args.seed}"] if args.seed else [])
                       + ([f"--checkpoint {args.checkpoint}"] if args.checkpoint else [])
                       + ([f"--decoding {args.decoding}"] if args.decoding != "auto" else [])
                       + ([f"--selection {args.selection}"] if args.selection != "safety" else [])
                       + ([f"--top-k {args.top_k}"] if args.top_k is not None else [])
                       + (["--clear-first"] if args.clear_first else [])
                       + [f"--workers {args.workers}"] + ([f"--out {args.out}"] if args.out else [])
                       + ([f"--label '{args.label}'"] if args.label else []) + (["--append"] if args.append else []))
    if os.environ.get("PYTHONPATH"):
        command = f"PYTHONPATH={os.environ['PYTHONPATH']} {command}"
    files = "; ".join(_describe(p, args.seed) for p in args.scenes)
    lines = ([] if args.append else ["# Learned planner: safety selection against the true obstacles", ""])
    lines += ([f"## {args.label}", ""] if args.label else []) + [f"`{command}`", "",
             f"- Machine: {cpu_name()}, {os.cpu_count()} cores, {platform.platform()}; batch 1, one thread per "
             f"process, {args.workers} process(es) at once; {wall:.0f} s wall.",
             f"- Package: `{package}` ({_revision(package)}); checkpoint: {args.checkpoint or 'the shipped default'}; decoding "
             f"{args.decoding}, selection {args.selection}{' (clear first)' if args.clear_first else ''}, "
             f"{branches_text(args.top_k, BEAM_TOP_K, ROLLOUT_TOP_K)}.",
             f"- Scenes: {files}.",
             "- Success and collision: the metrics of `multipark evaluate` (exact footprint against the obstacle "
             "polygons, path densified to 0.1 m); rates with 95% Wilson intervals.",
             "- Colliding: selected paths that collide; avoidable: of those, how many had a collision-free "
             "candidate (with a success: a candidate that is also a success); time: the whole `plan` call, wall "
             "clock (median, p95) and the process's CPU time (median; less sensitive to other load).", "",
             "| difficulty | scenes | success | collision | colliding | avoidable | avoidable with a success "
             "| median ms | p95 ms | median CPU ms |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for g in groups + ["all"]:
        sub = rows if g == "all" else [r for r in rows if r["difficulty"] == g]
        s = _summary(sub)
        ls, hs = wilson(s["succ"], s["n"])
        lc, hc = wilson(s["coll"], s["n"])
        lines.append(f"| {g} | {s['n']} | {s['succ'] / s['n']:.3f} [{ls:.3f}, {hs:.3f}] "
                     f"| {s['coll'] / s['n']:.3f} [{lc:.3f}, {hc:.3f}] | {s['coll']} | {s['avoidable']} "
                     f"| {s['avoidable_success']} | {s['median_ms']:.0f} | {s['p95_ms']:.0f} "
                     f"| {s['cpu_median_ms']:.0f} |")
    kinds: dict[str, int] = {}
    for r in rows:
        for k in r["hit_kinds"]:
            kinds[k] = kinds.get(k, 0) + 1
    if kinds:
        lines += ["", "Obstacle kinds the colliding selections touch (paths per kind): "
                  + ", ".join(f"{k} {v}" for k, v in sorted(kinds.items())) + "."]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        with open(args.out, "a" if args.append else "w", encoding="utf-8") as f:
            f.write(("\n" if args.append else "") + text)


if __name__ == "__main__":
    main()
