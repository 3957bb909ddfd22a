"""``multipark train``: build the run's datasets when missing, then train both stages."""

from __future__ import annotations

import sys

from multipark.cli.args import positive_int


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train MultiPark (teacher forcing, then argmax finetuning)",
                       description="Train from a YAML config (a bare name such as multipark_cpu refers to the "
                                   "packaged configs; a config may start from another with 'base: NAME'). Missing "
                                   "dataset directories named by the config's data section are generated first "
                                   "(resumable). --resume continues a killed run exactly from its last checkpoint, "
                                   "and only with the config it was started with.")
    p.add_argument("--config", required=True, help="training YAML or packaged config name")
    p.add_argument("--out", default="runs/multipark", help="run folder (default: runs/multipark)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    p.add_argument("--extend", action="store_true",
                   help="with --resume: allow other step counts than the run's (train a stopped or finished run "
                        "further)")
    p.add_argument("--export", help="also write the trained weights (model + config only) to this file")
    p.add_argument("--threads", type=positive_int, help="torch threads per process (overrides num_threads)")
    p.set_defaults(run=run)


def run(args) -> int:
    from multipark.training.launch import is_rank0, train_from_config

    final = train_from_config(args.config, args.out, resume=args.resume, extend=args.extend, export=args.export,
                              threads=args.threads)
    if not is_rank0():
        return 0  # the launching process reports
    sys.stdout.write(f"checkpoint: {final}\n")
    if args.export:
        sys.stdout.write(f"weights: {args.export}\n")
    return 0
