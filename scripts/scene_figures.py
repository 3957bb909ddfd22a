"""Draw one generated scene per (difficulty, slot type) into docs/scenes/.

Usage: python scripts/scene_figures.py [--out docs/scenes] [--seed 0]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from multipark.scenes.generator import generate_scenes
from multipark.viz.scene_plot import save_scene_png

DIFFICULTIES = ("normal", "complex", "extreme")
TYPES = ("perpendicular", "parallel", "angled")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="docs/scenes")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for d in DIFFICULTIES:
        for t in TYPES:
            scene = generate_scenes(d, t, 1, args.seed)[0]
            p = out / f"{d}-{t}.png"
            save_scene_png(p, scene, dpi=90)
            print(f"wrote {p}")


if __name__ == "__main__":
    main()
