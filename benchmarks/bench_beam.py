"""Benchmark of the learned planner's decodings: the paper's rollout against beam decoding of several sizes.

The scenes are a tuning set, apart from the fixed test suites (seed 1001) and the training
seeds: ``--n`` generated scenes per difficulty (mixed slot types) from ``--seed`` (default 2024).
The shipped beam sizes were chosen on this set, so the test-suite figures of the model card stay
untouched by the choice. Each configuration plans every scene at batch 1, one thread, and is
scored by the metrics module that ``multipark evaluate`` uses. Prints a Markdown table with
machine information (``--out`` also writes it). ``--workers K`` runs K difficulties at once in
single-threaded processes.

    python benchmarks/bench_beam.py --n 60 --seed 2024 --beams 16x4x8,8x3,16x4,32x5 --workers 2 --out docs/benchmarks/beam.md
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core, before numpy loads

import argparse  # noqa: E402
import multiprocessing  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from functools import partial  # noqa: E402

import numpy as np  # noqa: E402
from branching import branches_text  # noqa: E402  (benchmarks/branching.py, beside this script)
from machine import cpu_name  # noqa: E402  (benchmarks/machine.py, beside this script)

from multipark.planner.beam import BeamConfig  # noqa: E402
from multipark.planner.selection import SelectionConfig  # noqa: E402

DIFFICULTIES = ("normal", "complex", "extreme")


def _configs(beams: str) -> list[tuple[str, dict]]:
    """``WIDTHxBRANCH[xSEGMENTS][+WIDTHxBRANCHxSEGMENTS]`` items: a beam without retry, or with one (the ``+`` part)."""
    out = [("rollout", {})]
    for item in filter(None, beams.split(",")):
        item, cf = (item[:-3], True) if item.lower().endswith("@cf") else (item, False)
        first, *again = item.lower().split("+")
        w, b, *n = (int(v) for v in first.split("x"))
        kw = {"width": w, "branch": b, **({"max_segments": n[0]} if n else {}), "retry_width": None}
        segs = kw.get("max_segments", BeamConfig.max_segments)
        label = f"beam {w} x {b}, {segs} segments"
        if again:
            sizes, *flag = again[0].split(":")
            rw, rb, rn = (int(v) for v in sizes.split("x"))
            kw.update(retry_width=rw, retry_branch=rb, retry_segments=rn, retry_unclear="reach" not in flag,
                      retry_takes_unclear="clear" not in flag)
            label += (f"; retry {rw} x {rb}, {rn} segments" + (" unless at the target" if "reach" in flag else "")
                      + (", taken only when clear" if "clear" in flag else ""))
        if cf:
            kw["clear_first"] = True
            label += "; clear first (--clear-first)"
        out.append((label, kw))
    return out


def _run(difficulty: str, checkpoint: str | None, n: int, seed: int, beams: str, top_k: int) -> list[dict]:
    """Every configuration on one difficulty (a top-level function for worker processes)."""
    import torch

    from multipark.metrics.evaluate import evaluate
    from multipark.plan import PlanFile
    from multipark.planner.learned import LearnedPlanner
    from multipark.scenes.generator import generate_scenes

    torch.set_num_threads(1)
    scenes = generate_scenes(difficulty, "mixed", n, seed)
    rows = []
    for label, kw in _configs(beams):
        decoding = "rollout" if not kw else "beam"
        kw = dict(kw)
        selection = SelectionConfig(clear_first=kw.pop("clear_first", False))
        planner = LearnedPlanner(checkpoint, top_k=top_k, decoding=decoding, beam_config=BeamConfig(**kw),
                                 selection_config=selection)
        times, plans = [], []
        for s in scenes:
            t0 = time.perf_counter()
            plans.append(planner.plan(s))
            times.append((time.perf_counter() - t0) * 1000.0)
        ev = evaluate(scenes, PlanFile(planner="multipark", plans=plans), progress=False)
        m = ev["overall"]
        rows.append({"difficulty": difficulty, "config": label, "succ": m["succ_rate"], "coll": m["coll_rate"],
                     "parallel": ev["by_slot_type"].get("parallel", {}).get("succ_rate", float("nan")),
                     "median_ms": float(np.median(times)), "p95_ms": float(np.percentile(times, 95))})
    return rows


def main() -> None:
    from multipark.planner.learned import BEAM_TOP_K, ROLLOUT_TOP_K  # after the thread settings above
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default=None, help="weights (default: the shipped checkpoint)")
    ap.add_argument("--n", type=int, default=60, help="scenes per difficulty")
    ap.add_argument("--seed", type=int, default=2024, help="scene seed (not the test suites' 1001)")
    ap.add_argument("--beams", default="16x4x8,8x3,16x4,32x5",
                    help="beam sizes WIDTHxBRANCH[xSEGMENTS][+WIDTHxBRANCHxSEGMENTS], comma-separated (segments: "
                         "default of BeamConfig; the + part: the retry's sizes, none without it; a :reach suffix retries "
                         "only scenes without a safe path to the target, clear or not; :clear takes the retry's path "
                         "only when it is clear; a trailing @cf ranks and prunes clear first, as plan --clear-first)")
    ap.add_argument("--top-k", type=int, default=None,
                    help="first-segment branches per gear (default: each decoding's, as `multipark plan`: "
                         f"{BEAM_TOP_K} for the beam, {ROLLOUT_TOP_K} for the rollout, within a model's queries)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default="")
    args = ap.parse_args()
    if args.seed == 1001:
        ap.error("seed 1001 is the fixed test suites'; tune on another")
    t0 = time.perf_counter()
    work = partial(_run, checkpoint=args.checkpoint, n=args.n, seed=args.seed, beams=args.beams, top_k=args.top_k)
    if args.workers > 1:
        with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
            results = pool.map(work, DIFFICULTIES)
    else:
        results = [work(d) for d in DIFFICULTIES]
    rows = [r for part in results for r in part]
    labels = [c for c, _ in _configs(args.beams)]
    lines = ["# Learned planner: rollout vs beam decoding", "",
             f"`python benchmarks/bench_beam.py{' --checkpoint ' + args.checkpoint if args.checkpoint else ''} "
             f"--n {args.n} --seed {args.seed} --beams '{args.beams}' "
             f"{'' if args.top_k is None else f'--top-k {args.top_k} '}--workers {args.workers}{' --out ' + args.out if args.out else ''}`", "",
             f"- Machine: {cpu_name()}, {os.cpu_count()} cores, {platform.platform()}; batch 1, one thread per "
             f"process, {args.workers} process(es) at once; {time.perf_counter() - t0:.0f} s wall.",
             f"- Checkpoint: {args.checkpoint or 'the shipped default'}; {branches_text(args.top_k, BEAM_TOP_K, ROLLOUT_TOP_K)}.",
             f"- Scenes: {args.n} per difficulty, generated with seed {args.seed}, mixed slot types "
             "(a tuning set: not the fixed test suites).",
             "- Cells: success rate / collision rate / median ms / p95 ms of the whole `plan` per scene.", "",
             "- Last column: the success rate of the parallel slots alone (about a third of each level's scenes).", "",
             "| decoding | " + " | ".join(DIFFICULTIES) + " | parallel slots (normal / complex / extreme) |",
             "|---|" + "---|" * (len(DIFFICULTIES) + 1)]
    for label in labels:
        cells = []
        for d in DIFFICULTIES:
            r = next(x for x in rows if x["difficulty"] == d and x["config"] == label)
            cells.append(f"{r['succ']:.3f} / {r['coll']:.3f} / {r['median_ms']:.0f} / {r['p95_ms']:.0f}")
        cells.append(" / ".join(f"{next(x for x in rows if x['difficulty'] == d and x['config'] == label)['parallel']:.2f}"
                                for d in DIFFICULTIES))
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text)


if __name__ == "__main__":
    main()
