"""Why the paper's rollout fails where it fails: per scene, whether any candidate reaches the slot, is safe, or both.

The scenes are a tuning set, apart from the fixed test suites (seed 1001) and the training seeds:
``--n`` generated scenes of ``--difficulty`` (mixed slot types) from ``--seed`` (default 2024). Each
checkpoint plans every scene with ``--decoding rollout`` (``--top-k`` first-segment branches per
gear, argmax afterwards; ``multipark plan --decoding rollout`` takes 15 by default), and every
candidate is tested as the planner's selection tests it, on the OCC raster the planner sees
(:meth:`~multipark.planner.selection.CandidateSelector.rank`): *safe* (its footprint meets no
occupied cell) and *reaches* (its final pose within the reach tolerances of the target). A scene
falls in one class, by its candidates:

- *safe and reaches*: some candidate is both: the planner parks (what the success rate counts,
  up to the independent checker's verdict);
- *reaches, only unsafe*: candidates reach the slot, but every one of those collides; the
  column beside it gives the median of the best clearance [m] among them (negative: overlap);
- *safe, never reaches*: safe candidates exist, but none ends within the tolerances;
- *neither*, and *no candidate*.

Prints a Markdown table with machine information (``--out`` also writes it).

    python benchmarks/bench_rollout_failures.py --checkpoint shipped=multipark/assets/multipark_default.pt \
        --difficulty extreme --n 100 --seed 2024
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import torch
from machine import cpu_name  # benchmarks/machine.py, beside this script

from multipark.io.atomic import write_bytes_atomic
from multipark.planner.learned import LearnedPlanner
from multipark.scenes.generator import generate_scenes

CLASSES = ("safe and reaches", "reaches, only unsafe", "safe, never reaches", "neither", "no candidate")


def classify(planner: LearnedPlanner, scene) -> tuple[str, float | None]:
    """The scene's class (:data:`CLASSES`) and, for *reaches, only unsafe*, the best clearance [m] of the
    reaching candidates."""
    feats = planner.features(scene)
    cands, selectors = planner.ranked([feats])
    cands, sel = cands[0], selectors[0]
    if not cands:
        return "no candidate", None
    _, reports = sel.rank(cands, feats["target_pose"][0].double().cpu().numpy())
    reach = [r for r in reports if r.reaches]
    if any(r.safe for r in reach):
        return "safe and reaches", None
    if reach:
        return "reaches, only unsafe", max(r.clearance for r in reach)
    return ("safe, never reaches" if any(r.safe for r in reports) else "neither"), None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", action="append", default=[],
                    help="LABEL=PATH of a raster-mode checkpoint (repeat; default: the shipped one)")
    ap.add_argument("--difficulty", default="extreme", choices=("normal", "complex", "extreme"))
    ap.add_argument("--n", type=int, default=100, help="scenes (default: 100)")
    ap.add_argument("--seed", type=int, default=2024, help="tuning-set seed (default: 2024; not 1001)")
    ap.add_argument("--top-k", type=int, default=4, help="first-segment branches per gear (default: 4, the planner's earlier default)")
    ap.add_argument("--out", default="", help="also write the table here")
    args = ap.parse_args()
    if args.n < 1 or args.top_k < 1:
        ap.error("--n and --top-k must be at least 1")
    if args.seed == 1001:
        ap.error("seed 1001 is the fixed test suites': diagnose on a tuning seed")
    torch.set_num_threads(1)
    scenes = generate_scenes(args.difficulty, "mixed", args.n, args.seed)
    items = [tuple(c.partition("=")[::2]) if "=" in c else (c, c) for c in args.checkpoint] or [("shipped", None)]
    t0 = time.perf_counter()
    rows = []
    for label, path in items:
        if path is not None and not Path(path).exists():
            raise SystemExit(f"{path}: no such checkpoint")
        planner = LearnedPlanner(path, top_k=args.top_k, decoding="rollout")
        tally, clear = defaultdict(Counter), defaultdict(list)
        for s in scenes:
            cls, c = classify(planner, s)
            for key in (s.slot_type, "all"):
                tally[key][cls] += 1
                if c is not None:
                    clear[key].append(c)
        rows.append((label, path or "the shipped default", tally, clear))
        print(f"{label}: " + ", ".join(f"{k} {tally['all'][k]}" for k in CLASSES), file=sys.stderr, flush=True)
    wall = time.perf_counter() - t0
    cmd = "python benchmarks/bench_rollout_failures.py " + " ".join(sys.argv[1:])
    lines = [f"# Why the rollout fails: {args.difficulty} scenes of a tuning set", "", f"`{cmd}`", "",
             f"- Machine: {cpu_name()}, {os.cpu_count()} cores, {platform.platform()}; one torch thread; "
             f"{wall:.0f} s wall.",
             f"- Scenes: {args.n} {args.difficulty} scenes generated with seed {args.seed}, mixed slot types (a tuning "
             f"set: not the fixed test suites); rollout decoding, {args.top_k} first-segment branches per gear.",
             "- Cells: scenes per class (module docstring); *best clearance*: the median over the *reaches, only "
             "unsafe* scenes of the best clearance [m] among their reaching candidates (negative: overlap).", "",
             "| checkpoint | slots | " + " | ".join(CLASSES) + " | best clearance |",
             "|---|---|" + "---:|" * (len(CLASSES) + 1)]
    for label, path, tally, clear in rows:
        for key in sorted(k for k in tally if k != "all") + ["all"]:
            med = f"{np.median(clear[key]):.2f}" if clear[key] else "–"
            lines.append(f"| {label} (`{path}`) | {key} | " + " | ".join(str(tally[key][c]) for c in CLASSES) + f" | {med} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        write_bytes_atomic(args.out, text.encode())


if __name__ == "__main__":
    main()
