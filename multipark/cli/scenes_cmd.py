"""``multipark scenes``: generate garage scenes."""

from __future__ import annotations

import sys

from multipark.cli.args import int_within, nonneg_int
from multipark.io.atomic import check_writable
from multipark.io.errors import InputError

MAX_SCENES = 100_000  # scenes in one file (about 200 MB of JSON)
MAX_MOVERS = 50  # movers per scene
MOVERS_STREAM = 0x6D6F76  # tags the movers' random stream, apart from the scene generator's

DIFFICULTY_CHOICES = ("normal", "complex", "extreme")
TYPE_CHOICES = ("perpendicular", "parallel", "angled", "mixed")


def add_parser(sub) -> None:
    p = sub.add_parser("scenes", help="generate procedural garage scenes (scene JSON v1; v2 with --movers)",
                       description="Generate procedural garage scenes, deterministic from (difficulty, type, seed).")
    p.add_argument("--difficulty", required=True, choices=DIFFICULTY_CHOICES, help="difficulty level")
    p.add_argument("--type", dest="slot_type", default="mixed", choices=TYPE_CHOICES,
                   help="slot type; 'mixed' picks one per lot (default: mixed)")
    p.add_argument("--count", type=int_within(1, MAX_SCENES), required=True,
                   help=f"number of scenes, at most {MAX_SCENES:,} (one file)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="random seed (default: 0)")
    p.add_argument("--movers", type=int_within(0, MAX_MOVERS), default=0,
                   help="moving obstacles (pedestrians, cars) per scene that cross the ego's likely path; "
                        "they make the file scene version 2 (default: 0)")
    p.add_argument("--out", required=True, help="output scene file (.json)")
    p.set_defaults(run=run)


def run(args) -> int:
    import numpy as np

    from multipark.io.scene_io import write_scenes
    from multipark.scenes.generator import generate_scenes
    from multipark.scenes.movers import add_movers

    check_writable(args.out)
    scenes = generate_scenes(args.difficulty, args.slot_type, args.count, args.seed)
    generator = {"difficulty": args.difficulty, "type": args.slot_type, "count": args.count, "seed": args.seed}
    if args.movers:
        # scene i's movers depend only on (seed, i): the first k scenes of a longer run keep theirs
        try:
            scenes = [add_movers(s, np.random.default_rng([args.seed, i, MOVERS_STREAM]), args.movers)
                      for i, s in enumerate(scenes)]
        except ValueError as e:  # a scene with no room for a crossing (never seen on generated scenes)
            raise InputError(f"{e}; try fewer --movers or another --seed", field="--movers") from None
        generator["movers"] = args.movers
    write_scenes(args.out, scenes, extra={"generator": generator})
    sys.stdout.write(f"wrote {len(scenes)} scenes to {args.out}\n")
    return 0
