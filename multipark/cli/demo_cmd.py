"""``multipark demo``: the embedded default, end to end (:func:`multipark.demo.run_demo`)."""

from __future__ import annotations

from multipark.cli.args import nonneg_int


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="run the embedded default end to end",
                       description="Generate 9 scenes (3 difficulties x 3 slot types), plan them with the expert "
                                   "and with the shipped MultiPark checkpoint, print the metrics of both and draw "
                                   "the plans (selected path thick, candidates thin) to PNGs.")
    p.add_argument("--out", default="multipark-demo", help="output folder (default: ./multipark-demo)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="random seed (default: 0)")
    p.set_defaults(run=run)


def run(args) -> int:
    from multipark.demo import run_demo

    run_demo(args.out, args.seed)
    return 0
