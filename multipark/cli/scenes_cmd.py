"""``multipark scenes``: generate garage scenes."""

from __future__ import annotations

import sys

from multipark.cli.args import int_within, nonneg_int
from multipark.io.atomic import check_writable

MAX_SCENES = 100_000  # scenes in one file (about 200 MB of JSON)

DIFFICULTY_CHOICES = ("normal", "complex", "extreme")
TYPE_CHOICES = ("perpendicular", "parallel", "angled", "mixed")


def add_parser(sub) -> None:
    p = sub.add_parser("scenes", help="generate procedural garage scenes (scene JSON v1)",
                       description="Generate procedural garage scenes, deterministic from (difficulty, type, seed).")
    p.add_argument("--difficulty", required=True, choices=DIFFICULTY_CHOICES, help="difficulty level")
    p.add_argument("--type", dest="slot_type", default="mixed", choices=TYPE_CHOICES,
                   help="slot type; 'mixed' picks one per lot (default: mixed)")
    p.add_argument("--count", type=int_within(1, MAX_SCENES), required=True,
                   help=f"number of scenes, at most {MAX_SCENES:,} (one file)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="random seed (default: 0)")
    p.add_argument("--out", required=True, help="output scene file (.json)")
    p.set_defaults(run=run)


def run(args) -> int:
    from multipark.io.scene_io import write_scenes
    from multipark.scenes.generator import generate_scenes

    check_writable(args.out)
    scenes = generate_scenes(args.difficulty, args.slot_type, args.count, args.seed)
    write_scenes(args.out, scenes, extra={"generator": {"difficulty": args.difficulty, "type": args.slot_type,
                                                        "count": args.count, "seed": args.seed}})
    sys.stdout.write(f"wrote {len(scenes)} scenes to {args.out}\n")
    return 0
