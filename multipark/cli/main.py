"""Entry point: ``multipark VERB ...``. Each verb lives in its own module with ``add_parser``/``run``."""

from __future__ import annotations

import sys
import warnings

from multipark.cli import (
    benchmark_cmd,
    camera_data_cmd,
    dataset_cmd,
    demo_cmd,
    drive_cmd,
    evaluate_cmd,
    expert_cmd,
    export_cmd,
    plan_cmd,
    render_cmd,
    scenes_cmd,
    show_cmd,
    suites_cmd,
    train_cmd,
)
from multipark.cli.args import OneLineParser
from multipark.io.errors import InputError

VERBS = (scenes_cmd, show_cmd, expert_cmd, dataset_cmd, suites_cmd, train_cmd, plan_cmd, evaluate_cmd, benchmark_cmd,
         demo_cmd, render_cmd, camera_data_cmd, drive_cmd, export_cmd)


def build_parser() -> OneLineParser:
    parser = OneLineParser(prog="multipark", description="MultiPark: learned multimodal, multi-segment parking "
                                                         "planning — data engine, planners, metrics.")
    from multipark import __version__

    parser.add_argument("--version", action="version", version=f"multipark {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=OneLineParser)
    sub.required = True
    for verb in VERBS:
        verb.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 on bad input, with one line on stderr)."""
    from multipark.allocator import keep_freed_memory

    keep_freed_memory()  # big tensors reused from the heap, not faulted in anew each step
    parser = build_parser()
    args = parser.parse_args(argv)
    warnings.formatwarning = lambda msg, cat, *a, **k: f"multipark: warning: {msg}\n"
    try:
        return int(args.run(args) or 0)
    except InputError as e:
        sys.stderr.write(f"multipark {args.verb}: error: {e}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"multipark {args.verb}: interrupted\n")
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
