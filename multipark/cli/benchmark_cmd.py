"""``multipark benchmark``: the paper's Tables I–V on our data, resumable per run and per table."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from multipark.cli.args import positive_int


def _names(text: str) -> tuple[str, ...]:
    """A comma-separated list of names (``I,II`` or ``multipark,onlyreg``)."""
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        raise argparse.ArgumentTypeError(f"expected comma-separated names, got {text!r}")
    return names


def add_parser(sub) -> None:
    p = sub.add_parser("benchmark", help="the paper's Tables I-V: train, plan and score every method (resumable)",
                       description="Train every run of a benchmark spec with the same budget (runs with identical "
                                   "effective configs once), plan the fixed test suites and the DLP scenes with each, "
                                   "score them, drive the spec's closed_loop runs in closed loop (Table I's CL "
                                   "columns), time the AR models, and write OUT/tables/table_N.{md,csv}, "
                                   "OUT/figures/methods.png and OUT/results.md. Resumable: training continues from "
                                   "the last checkpoint, and plans and scores that are up to date are kept.")
    p.add_argument("--config", default="benchmark_cpu",
                   help="benchmark spec YAML or packaged name (default: benchmark_cpu)")
    p.add_argument("--out", default="runs/benchmark", help="output folder (default: runs/benchmark)")
    p.add_argument("--tables", type=_names, help="comma-separated tables to make, e.g. I,II (default: all of the spec)")
    p.add_argument("--runs", type=_names,
                   help="comma-separated run names to train, plan and score (default: every run the tables need; "
                        "'expert' is the expert planner)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--train-only", action="store_true", help="only train; no plans, scores or tables")
    g.add_argument("--no-train", action="store_true", help="train nothing; plan and score the runs already trained")
    g.add_argument("--store-only", action="store_true",
                   help="do no work: copy into the spec's store what OUT holds (finished runs, and the last "
                        "checkpoint of unfinished ones, so that they resume from there on another machine)")
    p.add_argument("--threads", type=positive_int,
                   help="torch threads for training (per data-parallel process) and planning (default: each "
                        "config's for training, 1 for planning; Table II always times with one thread)")
    p.add_argument("--docs", help="also write results.md to this path, e.g. docs/results.md (the figure beside it)")
    p.add_argument("--no-closed-loop", action="store_true",
                   help="drive nothing in closed loop for this call: Table I and results.md as without the spec's "
                        "closed_loop section (drive files already written are kept)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    p.set_defaults(run=run)


def command_line(args) -> str:
    """The call as a command line, every option that was given (for results.md)."""
    argv = ["multipark", "benchmark", "--config", args.config, "--out", args.out]
    if args.tables:
        argv += ["--tables", ",".join(args.tables)]
    if args.runs:
        argv += ["--runs", ",".join(args.runs)]
    argv += (["--train-only"] if args.train_only else ["--no-train"] if args.no_train
             else ["--store-only"] if args.store_only else [])
    if args.threads:
        argv += ["--threads", str(args.threads)]
    if args.docs:
        argv += ["--docs", args.docs]
    if args.no_closed_loop:
        argv += ["--no-closed-loop"]
    return shlex.join(argv)


def run(args) -> int:
    from multipark.benchmark.pipeline import Options, run_benchmark
    from multipark.benchmark.spec import load_spec
    from multipark.io.atomic import check_folder_writable, check_writable
    from multipark.training.config import resolve_config

    spec = load_spec(resolve_config(args.config))
    check_folder_writable(args.out)
    if args.docs:
        check_writable(args.docs)
    options = Options(out=Path(args.out), command=command_line(args), tables=args.tables, runs=args.runs,
                      train=not (args.no_train or args.store_only),
                      evaluate=not (args.train_only or args.store_only), threads=args.threads,
                      docs=Path(args.docs) if args.docs else None, progress=not args.no_progress,
                      closed_loop=not args.no_closed_loop, store_only=args.store_only)
    if args.store_only and not spec.store:
        from multipark.io.errors import InputError

        raise InputError("--store-only: the spec names no store folder", file=spec.path, field="store")
    tables = run_benchmark(spec, options)
    for t in tables.values():
        state = "complete" if t.complete else f"pending ({len(t.missing)} missing: {', '.join(t.missing[:4])}" + (
            ", ...)" if len(t.missing) > 4 else ")")
        sys.stdout.write(f"Table {t.id}: {state}\n")
    if options.evaluate:
        sys.stdout.write(f"wrote {Path(args.out) / 'results.md'}\n")
    return 0
