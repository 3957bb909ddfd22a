"""Write the Markdown report of a built dataset: recipe, what the expert solved and dropped, samples per cell.

    multipark dataset --config multipark/configs/dataset_default.yaml --out runs/data/train --workers 2
    python scripts/dataset_report.py runs/data/train --wall-s SECONDS --out docs/benchmarks/dataset.md

``--wall-s`` is the build's wall time as the build reported it (its progress bar's final
elapsed time); the expert's own time per scene comes from the shards' timing files. Besides the
totals it counts, per difficulty x slot type, the scenes solved and the samples, and the
distribution of gear segments over the training solutions, so the share of multi-move data shows.
"""

from __future__ import annotations

import argparse
import json
import platform
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from multipark.dataset.shards import read_dataset_shard, read_manifest_digest, timing_path
from multipark.dataset.stats import dataset_stats

LEVELS = ("normal", "complex", "extreme")
TYPES = ("perpendicular", "parallel", "angled")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", help="dataset directory")
    ap.add_argument("--wall-s", type=float, default=None, help="the build's wall time [s]")
    ap.add_argument("--command", default="multipark dataset --config multipark/configs/dataset_default.yaml "
                                          "--out runs/data/train --workers 2")
    ap.add_argument("--title", default="The default dataset")
    ap.add_argument("--out", default="")
    args = ap.parse_args()
    root = Path(args.root)
    config, digest = read_manifest_digest(root)
    st = dataset_stats(root)
    scenes, solved, samples = Counter(), Counter(), Counter()
    segments: Counter = Counter()
    dist = defaultdict(list)
    per_scene_s = []
    for k in range(config.num_shards):
        shard = read_dataset_shard(root, k, config, digest)
        ok = {s["scene"] for s in shard["samples"]}
        for i, sc in enumerate(shard["scenes"]):
            cell = (sc["difficulty"], sc["slot_type"])
            scenes[cell] += 1
            solved[cell] += i in ok
            dist[cell].append(float(np.hypot(sc["start"][0] - sc["target"]["pose"][0],
                                             sc["start"][1] - sc["target"]["pose"][1])))
        for s in shard["samples"]:
            cell = (shard["scenes"][s["scene"]]["difficulty"], shard["scenes"][s["scene"]]["slot_type"])
            samples[cell] += 1
            if s["kind"] == "full":
                for sol in s["solutions"]:
                    segments[len(sol)] += 1
        try:
            per_scene_s += json.loads(timing_path(root, k).read_text())["scene_seconds"]
        except (OSError, ValueError, KeyError):
            pass
    c = config
    lines = [f"# {args.title}", "", f"Command: `{args.command}`", "",
             f"Report: `python scripts/dataset_report.py {args.root}"
             + (f" --wall-s {args.wall_s:.0f}" if args.wall_s else "") + (f" --out {args.out}`" if args.out else "`"),
             "", f"- Machine: {platform.machine()}, Python {platform.python_version()}.",
             f"- Recipe: {c.scenes} scenes, seed {c.seed}, difficulty mix "
             + " / ".join(f"{k} {v}" for k, v in c.difficulty_mix.items()) + ", slot types "
             + " / ".join(f"{k} {v}" for k, v in c.type_mix.items())
             + f", expert budget {c.expert_max_expansions} expansions a scene, at most {c.max_segments} gear "
               f"segments a solution, far starts for {c.far_start_share:.0%} of the lots (along-aisle range "
               f"{c.far_start_along} m).", "",
             "| figure | value |", "|---|---|"]
    if args.wall_s:
        lines.append(f"| wall time (2 expert processes) | {args.wall_s:.0f} s ({args.wall_s / 60:.1f} min) |")
    if per_scene_s:
        t = np.array(per_scene_s)
        lines.append(f"| expert time per scene | median {np.median(t):.2f} s, p95 {np.percentile(t, 95):.2f} s, "
                     f"max {t.max():.1f} s |")
    reasons = ", ".join(f"{n} {r}" for r, n in sorted(st["drop_reasons"].items())) or "none"
    lines += [f"| scenes solved | {st['solved']} of {st['scenes']} ({st['solved'] / max(st['scenes'], 1):.1%}) |",
              f"| scenes dropped | {st['dropped']}: {reasons} |",
              f"| expert time cap fired | {st['time_capped']} scenes |",
              f"| samples | {st['samples']:,} (full {st['kinds']['full']:,}, gear-shift starts "
              f"{st['kinds']['shift']:,}, along-path starts {st['kinds']['along']:,}) |",
              f"| size on disk | {st['bytes'] / 1e6:.1f} MB |", "",
              "Per difficulty x slot type: scenes solved / generated, samples, and the start's distance to the "
              "target (median, 95th percentile) [m].", "",
              "| difficulty | " + " | ".join(TYPES) + " |", "|---|" + "---|" * len(TYPES)]
    for d in LEVELS:
        cells = []
        for t in TYPES:
            x = dist[(d, t)]
            cells.append(f"{solved[(d, t)]}/{scenes[(d, t)]}, {samples[(d, t)]:,} samples, "
                         f"{np.median(x):.1f} / {np.percentile(x, 95):.1f} m" if x else "–")
        lines.append(f"| {d} | " + " | ".join(cells) + " |")
    total = sum(segments.values())
    lines += ["", "Gear segments of the expert solutions of the full samples (every solution kept):", "",
              "| segments | " + " | ".join(str(n) for n in sorted(segments)) + " |",
              "|---|" + "---|" * len(segments),
              "| solutions | " + " | ".join(f"{segments[n]} ({segments[n] / total:.0%})" for n in sorted(segments))
              + " |"]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
