"""``multipark camera-data``: render the camera images of a dataset's samples (resumable, parallel, shardable)."""

from __future__ import annotations

import sys

from multipark.cli.args import int_within, positive_int
from multipark.cli.dataset_cmd import _shard_range


def add_parser(sub) -> None:
    p = sub.add_parser("camera-data", help="render the camera images of a dataset's training samples",
                       description="Ray-cast the rig's camera images of every sample of a dataset directory from "
                                   "the sample's start pose and store them as JPEG, one zip file per shard, in "
                                   "DATA/cameras (or --out). The look of each sample is drawn from the dataset's "
                                   "seed, the shard and the sample's index: the same dataset and rig give the same "
                                   "files. A killed run resumes with the missing files; a damaged or stale file is "
                                   "reported in one line and rendered again; --shards splits the work over machines.")
    p.add_argument("--data", required=True, help="dataset directory (built by multipark dataset)")
    p.add_argument("--rig", default="default",
                   help="camera rig file (.yaml or .json) or a packaged rig: default, paper (default: default)")
    p.add_argument("--out", help="camera folder (default: DATA/cameras)")
    p.add_argument("--quality", type=int_within(1, 100), default=90, help="JPEG quality, 1 to 100 (default: 90)")
    p.add_argument("--workers", type=positive_int, default=1, help="renderer processes (default: 1)")
    p.add_argument("--shards", type=_shard_range, help="only shard indices FIRST:END (to split over machines)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(run=run)


def run(args) -> int:
    from pathlib import Path

    from multipark.dataset.camera_engine import build_camera_data
    from multipark.io.atomic import check_folder_writable
    from multipark.io.errors import InputError

    if not Path(args.data).is_dir():
        raise InputError("no such dataset directory", file=args.data)
    if args.out is not None:
        check_folder_writable(args.out)
    done = build_camera_data(args.data, rig=args.rig, out=args.out, quality=args.quality, workers=args.workers,
                             shards=args.shards, progress=not args.no_progress)
    per = 1000.0 * done["render_seconds"] / done["samples_rendered"] if done["samples_rendered"] else 0.0
    disk = 1000.0 * done["bytes"] / done["samples"] / 1e6 if done["samples"] else 0.0
    skipped = f", {done['shards_without_data']} shards not in the dataset (skipped)" if done["shards_without_data"] else ""
    sys.stdout.write(f"{done['files_written']} camera files written now ({done['files_replaced']} of them replaced), "
                     f"{done['files_present']} already present{skipped}; {done['samples_rendered']} samples rendered "
                     f"in {done['seconds']} s ({per:.1f} ms a sample, one worker's time); {done['samples']} samples, "
                     f"{done['bytes'] / 1e6:.1f} MB ({disk:.1f} MB per 1,000 samples) in {done['camera_dir']}\n")
    return 0
