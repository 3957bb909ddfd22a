"""``multipark suites``: write the fixed test suites (never trained on)."""

from __future__ import annotations

import sys

from multipark.cli.args import int_within


def add_parser(sub) -> None:
    p = sub.add_parser("suites", help="write the fixed test suites (one scene file per difficulty)",
                       description="Write test-normal.json, test-complex.json and test-extreme.json (mixed slot "
                                   "types, seed 1001, which no training dataset may use).")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--count", type=int_within(1, 10_000), default=200,
                   help="scenes per difficulty, at most 10,000 (default: 200)")
    p.set_defaults(run=run)


def run(args) -> int:
    from multipark.dataset.splits import write_test_suites

    for path in write_test_suites(args.out, args.count):
        sys.stdout.write(f"wrote {path}\n")
    return 0
