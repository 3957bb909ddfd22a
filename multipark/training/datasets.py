"""The datasets a training config names: checked against their folders, built when missing, opened."""

from __future__ import annotations

import sys
from pathlib import Path

from multipark.io.errors import InputError
from multipark.training.config import TrainConfig, resolve_config


def val_recipe(config: TrainConfig, train_cfg):
    """The validation dataset config of ``config.data`` (``None`` without validation scenes): ``train_cfg``
    (the ``train_dataset`` recipe) with the validation seed and full samples only, checked against its
    directory before anything is built.

    Raises:
        InputError: the validation folder naming the training folder, or a folder of another dataset.
    """
    from multipark.dataset.config import DatasetConfig
    from multipark.dataset.shards import check_dataset_dir
    from multipark.dataset.splits import VAL_SEED

    d = config.data
    if d.val_scenes <= 0:
        return None
    if Path(d.val_dir).absolute() == Path(d.train_dir).absolute():
        raise InputError("data.val_dir names the training directory; validation scenes need their own",
                         file=d.val_dir)
    val_cfg = DatasetConfig(**{**train_cfg.to_dict(), "scenes": d.val_scenes, "seed": VAL_SEED,
                               "shift_starts": False, "along_starts": 0})
    check_dataset_dir(d.val_dir, val_cfg)
    return val_cfg


def train_recipes(config: TrainConfig) -> list:
    """``(directory, DatasetConfig)`` of every training dataset (``train_dir``, then ``extra_train``), each
    recipe read, its seed checked and its directory checked against it.

    Raises:
        InputError: a recipe that is missing or uses a test seed, or a folder of another dataset.
    """
    from multipark.dataset.config import DatasetConfig
    from multipark.dataset.shards import check_dataset_dir
    from multipark.dataset.splits import check_training_seed

    out = []
    for n, (folder, name) in enumerate(config.data.train_sources):
        try:
            recipe = str(resolve_config(name))
        except InputError as e:
            field = "data.train_dataset" if n == 0 else f"data.extra_train[{n - 1}].dataset"
            raise InputError(e.reason, file=e.file, field=field) from None
        cfg = DatasetConfig.from_yaml(recipe)
        try:
            check_training_seed(cfg.seed)
        except InputError as e:
            raise e.located(file=recipe) from None
        check_dataset_dir(folder, cfg)
        out.append((folder, cfg))
    return out


def prepare_data(config: TrainConfig, report: bool = True):
    """Build (or complete) the datasets of ``config.data`` and open them: ``(train, val or None)``.

    A camera-mode model (``model.input_mode: camera``) also gets each dataset's camera images,
    rendered first where missing (``DIR/cameras``, the model's ``camera_rig``; resumable), and its
    items carry them (``images``).

    ``report``: name the folders on stdout (off in all but one of several training processes).
    """
    from multipark.data.features import bev_config_of
    from multipark.dataset.engine import build_dataset
    from multipark.dataset.torch_dataset import ShardDataset

    d = config.data
    m = config.model
    sources = train_recipes(config)  # every recipe and folder checked before anything is built
    val_cfg = val_recipe(config, sources[0][1])
    for folder, cfg in sources:
        if report:
            sys.stdout.write(f"training data: {folder}\n")
        build_dataset(folder, cfg, workers=d.workers)
        _render_cameras(config, folder, report)
    opts = dict(bev=bev_config_of(m), max_segments=m.n_segments, pieces=m.n_pieces, max_points=d.max_points,
                images=m.camera_mode)
    roots = [folder for folder, _ in sources]
    dataset = ShardDataset
    obstacle_kinds = config.loss.occ_kind_weight != 1.0  # items with the obstacle kind of each OCC cell
    depth = m.depth_lift and config.loss.w_depth > 0.0  # items with the rendered depths of the feature rays
    if obstacle_kinds or depth:
        from functools import partial

        from multipark.dataset.labelled import DepthLabels, LabelledShardDataset

        labels = None
        if depth:
            from multipark.camera.rig import load_rig
            from multipark.model.camera_backbone import STRIDE

            labels = DepthLabels(rig=load_rig(m.camera_rig), stride=STRIDE, bins=m.depth_bins())
        dataset = partial(LabelledShardDataset, depth=labels, obstacle_kinds=obstacle_kinds)
    train = dataset(roots if len(roots) > 1 else roots[0], kinds=d.kinds, cache=True,
                    cache_dir=Path(d.train_dir) / ".items", **opts)
    val = None
    if val_cfg is not None:
        if report:
            sys.stdout.write(f"validation data: {d.val_dir}\n")
        build_dataset(d.val_dir, val_cfg, workers=d.workers, validation=True)
        _render_cameras(config, d.val_dir, report)
        val = dataset(d.val_dir, kinds=("full",), **opts)
    return train, val


def _render_cameras(config: TrainConfig, folder: str, report: bool) -> None:
    """Render a dataset folder's missing camera images for a camera-mode model (nothing in raster mode)."""
    m = config.model
    if not m.camera_mode:
        return
    from multipark.dataset.camera_engine import build_camera_data

    if report:
        sys.stdout.write(f"camera images: {Path(folder) / 'cameras'} (rig {m.camera_rig})\n")
    build_camera_data(folder, rig=m.camera_rig, workers=config.data.workers, progress=report and config.progress)
