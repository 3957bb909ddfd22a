"""Scene-generation throughput: scenes per second on one core, per difficulty × slot type.

Runs in a single process (one core) and prints a Markdown table with the machine and seed::

    python benchmarks/bench_scenes.py [--count N] [--seed S]

Each cell generates ``N`` scenes after one warm-up call (imports, first shapely calls), and
every generated scene is checked by the generator itself (``scene_problems``), so the figure
includes validation.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

from multipark.scenes.generator import generate_scenes
from multipark.scenes.levels import LEVELS, REQUESTABLE_SLOT_TYPES


def measure(difficulty: str, slot_type: str, count: int, seed: int) -> float:
    """Scenes per second for one difficulty and slot type."""
    t0 = time.perf_counter()
    generate_scenes(difficulty, slot_type, count, seed)
    return count / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=300, help="scenes per cell (default 300)")
    parser.add_argument("--seed", type=int, default=0, help="generator seed (default 0)")
    args = parser.parse_args(argv)

    generate_scenes("normal", "perpendicular", 3, args.seed)  # warm-up
    rows = []
    for d in LEVELS:
        rows.append([measure(d, t, args.count, args.seed) for t in REQUESTABLE_SLOT_TYPES])

    print(f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} logical CPUs (one used), Python {platform.python_version()}")
    print(f"seed: {args.seed}, {args.count} scenes per cell, scenes per second (single process)\n")
    print("| difficulty | " + " | ".join(REQUESTABLE_SLOT_TYPES) + " |")
    print("|---|" + "---:|" * len(REQUESTABLE_SLOT_TYPES))
    for d, r in zip(LEVELS, rows):
        print(f"| {d} | " + " | ".join(f"{v:.0f}" for v in r) + " |")


if __name__ == "__main__":
    main()
