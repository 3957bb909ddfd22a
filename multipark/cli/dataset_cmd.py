"""``multipark dataset``: generate a training dataset (resumable, parallel, shardable)."""

from __future__ import annotations

import sys

from multipark.cli.args import int_within, nonneg_int, positive_int
from multipark.io.errors import InputError

MAX_DATASET_SCENES = 1_000_000  # = multipark.dataset.config's bound


def _shard_range(text: str) -> tuple[int, int]:
    import argparse

    try:
        a, b = (int(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected FIRST:END shard indices, got {text!r}") from None
    if not 0 <= a < b:
        raise argparse.ArgumentTypeError(f"expected FIRST:END with 0 <= FIRST < END, got {text!r}")
    return a, b


def add_parser(sub) -> None:
    p = sub.add_parser("dataset", help="generate a training dataset of expert solutions",
                       description="Generate scenes (mixed difficulties and slot types), plan them with the expert "
                                   "and write gzip JSON shards with scenes, samples (full, gear-shift and "
                                   "along-path starts) and statistics. A killed run resumes where it stopped; an "
                                   "existing directory must hold a dataset of the same config.")
    p.add_argument("--out", required=True, help="dataset directory")
    p.add_argument("--config", help="dataset YAML (a 'dataset:' mapping or plain keys); defaults below")
    p.add_argument("--scenes", type=int_within(1, MAX_DATASET_SCENES),
                   help=f"number of scenes, at most {MAX_DATASET_SCENES:,} (overrides the config)")
    p.add_argument("--seed", type=nonneg_int, help="generator seed (overrides the config; < 1000)")
    p.add_argument("--workers", type=positive_int, default=1, help="expert processes (default: 1)")
    p.add_argument("--shards", type=_shard_range, help="only shard indices FIRST:END (to split over machines)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(run=run)


def run(args) -> int:
    from dataclasses import replace

    from multipark.dataset.config import DatasetConfig
    from multipark.dataset.engine import build_dataset
    from multipark.dataset.stats import summarize

    config = DatasetConfig.from_yaml(args.config) if args.config else DatasetConfig()
    over = {k: v for k, v in (("scenes", args.scenes), ("seed", args.seed)) if v is not None}
    if over:
        config = replace(config, **over)
    try:
        done = build_dataset(args.out, config, workers=args.workers, shards=args.shards,
                             progress=not args.no_progress)
    except InputError as e:
        raise e.located(file=args.out) from None
    sys.stdout.write(f"{done['shards_written']} shards written now, {done['shards_present']} already present, "
                     f"{done['seconds']} s\n")
    sys.stdout.write(summarize(args.out) + "\n")
    return 0
