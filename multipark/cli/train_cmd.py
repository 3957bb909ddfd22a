"""``multipark train``: build the run's datasets when missing, then train both stages."""

from __future__ import annotations

import sys
from pathlib import Path

from multipark.cli.args import positive_int
from multipark.io.errors import InputError

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"


def resolve_config(name: str) -> Path:
    """A config path; a bare name (``multipark_cpu``) refers to the packaged ``multipark/configs/``."""
    p = Path(name)
    if not p.exists() and not p.suffix and (CONFIG_DIR / f"{p.name}.yaml").exists():
        return CONFIG_DIR / f"{p.name}.yaml"
    if not p.exists():
        raise InputError("no such config file", file=name)
    return p


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train MultiPark (teacher forcing, then argmax finetuning)",
                       description="Train from a YAML config (a bare name such as multipark_cpu refers to the "
                                   "packaged configs). Missing dataset directories named by the config's data "
                                   "section are generated first (resumable). --resume continues a killed run "
                                   "exactly from its last checkpoint.")
    p.add_argument("--config", required=True, help="training YAML or packaged config name")
    p.add_argument("--out", default="runs/multipark", help="run folder (default: runs/multipark)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    p.add_argument("--export", help="also write the trained weights (model + config only) to this file")
    p.add_argument("--threads", type=positive_int, help="torch threads per process (overrides num_threads)")
    p.set_defaults(run=run)


def prepare_data(config):
    """Build (or complete) the datasets of ``config.data`` and open them."""
    from multipark.data.features import bev_config_of
    from multipark.dataset.config import DatasetConfig
    from multipark.dataset.engine import build_dataset
    from multipark.dataset.splits import VAL_SEED
    from multipark.dataset.torch_dataset import ShardDataset

    d = config.data
    train_cfg = DatasetConfig.from_yaml(str(resolve_config(d.train_dataset)))
    sys.stdout.write(f"training data: {d.train_dir}\n")
    build_dataset(d.train_dir, train_cfg, workers=d.workers)
    m = config.model
    opts = dict(bev=bev_config_of(m), max_segments=m.n_segments, pieces=m.n_pieces, max_points=d.max_points)
    train = ShardDataset(d.train_dir, kinds=d.kinds, **opts)
    val = None
    if d.val_scenes > 0:
        val_cfg = DatasetConfig(**{**train_cfg.to_dict(), "scenes": d.val_scenes, "seed": VAL_SEED,
                                   "shift_starts": False, "along_starts": 0})
        sys.stdout.write(f"validation data: {d.val_dir}\n")
        build_dataset(d.val_dir, val_cfg, workers=d.workers, validation=True)
        val = ShardDataset(d.val_dir, kinds=("full",), **opts)
    return train, val


def export_weights(checkpoint: str | Path, out: str | Path) -> None:
    """Write a small weights-only file (model state and config) that ``load_model`` reads."""
    import io

    import torch

    from multipark.io.atomic import write_bytes_atomic
    from multipark.training.checkpoint import load_checkpoint

    state = load_checkpoint(checkpoint)
    buf = io.BytesIO()
    torch.save({k: state[k] for k in ("format", "model", "config", "step") if k in state}, buf)
    write_bytes_atomic(out, buf.getvalue())


def run(args) -> int:
    from multipark.training.config import load_config
    from multipark.training.train_loop import train

    path = resolve_config(args.config)
    try:
        config = load_config(path)
    except (FileNotFoundError, ValueError) as e:
        raise InputError(" ".join(str(e).split())) from None
    if args.threads:
        config.num_threads = args.threads  # speed only
    if args.export:
        from multipark.io.atomic import check_writable

        check_writable(args.export)
    train_set, val_set = prepare_data(config)
    sys.stdout.write(f"{len(train_set)} training items, {len(val_set) if val_set else 0} validation items\n")
    final = train(config, train_set, val_set, args.out, resume=args.resume)
    sys.stdout.write(f"checkpoint: {final}\n")
    if args.export:
        export_weights(final, args.export)
        sys.stdout.write(f"weights: {args.export}\n")
    return 0
