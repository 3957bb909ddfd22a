"""``multipark train``: build the run's datasets when missing, then train both stages."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from multipark.cli.args import positive_int
from multipark.io.atomic import check_folder_writable, check_writable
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


def data_recipes(config):
    """The dataset configs of ``config.data`` (training, validation or None), checked against their
    directories before anything is built: a directory of another dataset is refused up front."""
    from multipark.dataset.config import DatasetConfig
    from multipark.dataset.shards import check_dataset_dir
    from multipark.dataset.splits import VAL_SEED, check_training_seed

    d = config.data
    recipe = str(resolve_config(d.train_dataset))
    train_cfg = DatasetConfig.from_yaml(recipe)
    try:
        check_training_seed(train_cfg.seed)
    except InputError as e:
        raise e.located(file=recipe) from None
    check_dataset_dir(d.train_dir, train_cfg)
    val_cfg = None
    if d.val_scenes > 0:
        if Path(d.val_dir).absolute() == Path(d.train_dir).absolute():
            raise InputError("data.val_dir names the training directory; validation scenes need their own",
                             file=d.val_dir)
        val_cfg = DatasetConfig(**{**train_cfg.to_dict(), "scenes": d.val_scenes, "seed": VAL_SEED,
                                   "shift_starts": False, "along_starts": 0})
        check_dataset_dir(d.val_dir, val_cfg)
    return train_cfg, val_cfg


def prepare_data(config):
    """Build (or complete) the datasets of ``config.data`` and open them."""
    from multipark.data.features import bev_config_of
    from multipark.dataset.engine import build_dataset
    from multipark.dataset.torch_dataset import ShardDataset

    d = config.data
    train_cfg, val_cfg = data_recipes(config)
    sys.stdout.write(f"training data: {d.train_dir}\n")
    build_dataset(d.train_dir, train_cfg, workers=d.workers)
    m = config.model
    opts = dict(bev=bev_config_of(m), max_segments=m.n_segments, pieces=m.n_pieces, max_points=d.max_points)
    train = ShardDataset(d.train_dir, kinds=d.kinds, **opts)
    val = None
    if val_cfg is not None:
        sys.stdout.write(f"validation data: {d.val_dir}\n")
        build_dataset(d.val_dir, val_cfg, workers=d.workers, validation=True)
        val = ShardDataset(d.val_dir, kinds=("full",), **opts)
    return train, val


def check_resume(config, out: str | Path) -> None:
    """Refuse ``--resume`` from a ``last.pt`` that is no checkpoint or holds another model."""
    from multipark.training.checkpoint import load_checkpoint

    last = Path(out) / "last.pt"
    if not last.exists():
        return  # nothing written yet: the run starts from step 0
    state = load_checkpoint(last)  # InputError: not a checkpoint
    missing = [k for k in ("optimizer", "scheduler", "step", "rng") if k not in state]
    if missing:
        raise InputError(f"holds no training state ({', '.join(missing)} missing), so a run cannot resume from "
                         "it", file=str(last))
    if state["config"].get("model") != config.model.to_dict():
        raise InputError("was written by a run with another model config; resume with that config or use "
                         "another --out", file=str(last))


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
    check_folder_writable(args.out)
    if args.export:
        check_writable(args.export)
    if args.resume:
        check_resume(config, args.out)
    train_set, val_set = prepare_data(config)
    sys.stdout.write(f"{len(train_set)} training items, {len(val_set) if val_set else 0} validation items\n")
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if len(train_set) < config.batch_size * world:
        raise InputError(f"{len(train_set)} training items are fewer than one global batch "
                         f"(batch_size {config.batch_size} x {world} process(es))", file=config.data.train_dir)
    final = train(config, train_set, val_set, args.out, resume=args.resume)
    sys.stdout.write(f"checkpoint: {final}\n")
    if args.export:
        export_weights(final, args.export)
        sys.stdout.write(f"weights: {args.export}\n")
    return 0
