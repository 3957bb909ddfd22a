"""The default dataset's difficulty and slot-type mix, derived from a planner's failures on a tuning set.

Reads the per-scene rows that ``benchmarks/bench_selection.py --json`` writes for the tuning set
(seed 2024, never the fixed test suites), and gives each difficulty and each slot type a share of
the training scenes proportional to its failure rate plus a floor, so the hard cells get more
data without starving the easy ones::

    for d in normal complex extreme; do
        multipark scenes --difficulty $d --type mixed --count 60 --seed 2024 --out runs/tune/$d.json; done
    python benchmarks/bench_selection.py runs/tune/{normal,complex,extreme}.json --workers 2 \\
        --json runs/tune/rows.json
    python benchmarks/data_mix.py runs/tune/rows.json --out docs/benchmarks/data_mix.md

The printed mix is what ``multipark/configs/dataset_default.yaml`` uses (rounded).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

LEVELS = ("normal", "complex", "extreme")
TYPES = ("perpendicular", "parallel", "angled")


def slot_type_of(scene_id: str) -> str:
    """The slot type in a generated scene id (``complex-parallel-2024-mixed-000012``)."""
    return scene_id.split("-")[1]


def shares(fail: dict[str, float], floor: float) -> dict[str, float]:
    """Shares proportional to ``failure rate + floor``, summing to 1."""
    w = {k: v + floor for k, v in fail.items()}
    total = sum(w.values())
    return {k: v / total for k, v in w.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rows", help="per-scene rows of bench_selection.py --json on the tuning set")
    ap.add_argument("--floor", type=float, default=0.25, help="added to every failure rate")
    ap.add_argument("--out", default="", help="Markdown report")
    args = ap.parse_args()
    data = json.loads(Path(args.rows).read_text())
    rows = data["rows"]
    cells: dict[tuple[str, str], list[bool]] = defaultdict(list)
    for r in rows:
        cells[(r["difficulty"], slot_type_of(r["scene_id"]))].append(bool(r["success"]))

    def fail(keys) -> float:
        runs = [s for k in keys for s in cells.get(k, [])]
        return 1.0 - sum(runs) / len(runs) if runs else 0.0

    by_level = {d: fail([(d, t) for t in TYPES]) for d in LEVELS}
    by_type = {t: fail([(d, t) for d in LEVELS]) for t in TYPES}
    mix_level, mix_type = shares(by_level, args.floor), shares(by_type, args.floor)
    lines = ["# The default dataset's mix", "",
             f"`python benchmarks/data_mix.py {args.rows} --floor {args.floor}" + (f" --out {args.out}`" if args.out
                                                                                  else "`"), "",
             f"- Rows: {len(rows)} tuning scenes planned by `{data.get('package', '?')}` (bench_selection.py).",
             f"- Rule: a share proportional to the failure rate plus {args.floor}, per difficulty and per slot "
             "type (the dataset draws the two independently).", "",
             "| difficulty | " + " | ".join(TYPES) + " | failure | share |", "|---|" + "---|" * (len(TYPES) + 2)]
    for d in LEVELS:
        cell = []
        for t in TYPES:
            s = cells.get((d, t), [])
            cell.append(f"{sum(s)}/{len(s)}" if s else "–")
        lines.append(f"| {d} | " + " | ".join(cell) + f" | {by_level[d]:.3f} | {mix_level[d]:.3f} |")
    lines.append("| failure | " + " | ".join(f"{by_type[t]:.3f}" for t in TYPES) + " | | |")
    lines.append("| share | " + " | ".join(f"{mix_type[t]:.3f}" for t in TYPES) + " | | |")
    lines += ["", "Cells: successes / scenes."]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
