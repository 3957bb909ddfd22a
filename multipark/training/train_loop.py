"""The training loop: stage 1 (teacher forcing) then stage 2 (argmax finetuning), in one run.

Read top to bottom: set up processes and seeds; build model, criterion, AdamW and the LR
schedule; resume from ``out_dir/last.pt`` when asked; then for each step draw a batch (a
per-epoch DistributedSampler order, so a resumed run sees the same batches), add perception
noise, take an optimizer step, log, validate and checkpoint. Single process, or data-parallel
under torchrun (``DistributedDataParallel``; gloo on CPU, NCCL on CUDA).

Outputs in ``out_dir``: ``config.yaml``, ``train.csv``, ``val.csv``, ``last.pt`` (periodic,
atomic), ``stage1.pt`` (the model at the end of teacher forcing, when a stage 2 follows) and ``final.pt`` (when all steps are done), ``tb/`` if TensorBoard is installed.
"""

from __future__ import annotations

import random
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Dataset, DistributedSampler
from tqdm import tqdm

from multipark.model.build import build_anchors, build_criterion, build_model
from multipark.model.criterion import DEPTH_KEYS, HEATMAP_KEYS, IMITATION_KEYS, OUTCOME_KEYS
from multipark.training import distributed as ddp
from multipark.training.batching import length_grouped_batches
from multipark.training.checkpoint import load_checkpoint, rng_state, save_checkpoint, set_rng_state
from multipark.training.collate import collate, to_device
from multipark.training.config import TrainConfig, save_config
from multipark.training.logger import TrainLogger
from multipark.training.perception_noise import PerceptionNoise
from multipark.training.schedule import lr_multiplier
from multipark.training.stage2_focus import stage_dataset
from multipark.training.step import train_step
from multipark.training.validation import ValHook, validate
from multipark.training.warm_start import warm_start

LOSS_COLUMNS = ("loss",) + IMITATION_KEYS + HEATMAP_KEYS + OUTCOME_KEYS + DEPTH_KEYS + ("grad_norm",)


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def make_optimizer(model: torch.nn.Module, config: TrainConfig) -> torch.optim.AdamW:
    """AdamW with weight decay on weight matrices / kernels only (not biases, norms, query embeddings)."""
    decay, no_decay = [], []
    for name, p in model.named_parameters():
        (decay if p.dim() >= 2 and not name.startswith("decoder.queries.") else no_decay).append(p)
    groups = [{"params": decay, "weight_decay": config.weight_decay}, {"params": no_decay, "weight_decay": 0.0}]
    return torch.optim.AdamW(groups, lr=config.lr, betas=config.betas)


def epoch_loader(dataset: Dataset, config: TrainConfig, epoch: int, skip: int, info: ddp.DistInfo) -> DataLoader:
    """This rank's batches of ``epoch`` (a seeded permutation), the first ``skip`` left out."""
    bs = config.batch_size
    if config.length_grouping > 0:
        if not hasattr(dataset, "segment_counts"):
            raise ValueError(f"length_grouping={config.length_grouping} needs a dataset with segment_counts() "
                             f"(ShardDataset), got {type(dataset).__name__}; set length_grouping: 0")
        batches = length_grouped_batches(dataset.segment_counts(), bs, info.world_size, info.rank, config.seed,
                                         epoch, config.length_grouping)[skip:]
    else:
        sampler = DistributedSampler(dataset, num_replicas=info.world_size, rank=info.rank, shuffle=True,
                                     seed=config.seed, drop_last=True)
        sampler.set_epoch(epoch)
        order = list(sampler)
        batches = [order[i:i + bs] for i in range(0, len(order) - bs + 1, bs)][skip:]
    gen = torch.Generator().manual_seed(config.seed * 100003 + epoch)  # worker seeds: not from the global RNG
    return DataLoader(dataset, batch_sampler=batches, collate_fn=collate, num_workers=config.num_workers,
                      generator=gen, pin_memory=False)


def train(config: TrainConfig, dataset_train: Dataset, dataset_val: Dataset | None, out_dir: str | Path,
          resume: bool = False, val_hook: ValHook | None = None) -> Path:
    """Train MultiPark (both stages) and return the path of the final checkpoint.

    Args:
        config: the run's settings.
        dataset_train, dataset_val: map-style datasets of per-sample dicts in the batch contract.
        out_dir: run folder (created).
        resume: continue from ``out_dir/last.pt`` if it exists (exactly: same batches, noise, RNG).
        val_hook: extra validation metrics from rollout results (see :mod:`multipark.training.validation`).

    Returns:
        ``out_dir/final.pt`` when all steps are done, else (``stop_at_step``) ``out_dir/last.pt``.
    """
    info = ddp.set_up(config.device)
    try:
        return _train(config, dataset_train, dataset_val, Path(out_dir), resume, val_hook, info)
    finally:
        ddp.tear_down(info)


def _train(config: TrainConfig, dataset_train: Dataset, dataset_val: Dataset | None, out_dir: Path, resume: bool,
           val_hook: ValHook | None, info: ddp.DistInfo) -> Path:
    """The body of :func:`train`, in a joined (or single-process) group."""
    # --- threads, folders
    if config.num_threads > 0:
        torch.set_num_threads(config.num_threads)
    if info.is_main:
        out_dir.mkdir(parents=True, exist_ok=True)
        save_config(config, out_dir / "config.yaml")
    ddp.barrier(info)
    device = info.device

    # --- model, criterion, optimiser, schedule (same init on every rank)
    seed_everything(config.seed)
    model = build_model(config.model).to(device)
    criterion = build_criterion(config.loss, config.model, config.get_vehicle()).to(device)
    anchors = build_anchors(config.model)
    noise = PerceptionNoise(config.noise)
    optimizer = make_optimizer(model, config)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda s: lr_multiplier(config, s))

    # --- resume, or a warm start from another run's weights
    step = 0
    last = out_dir / "last.pt"
    if config.init_from and not (resume and last.exists()):
        started = warm_start(model, config.init_from)
        if info.is_main:
            sys.stdout.write(started.summary(config.init_from) + "\n")
    if resume and last.exists():
        state = load_checkpoint(last, map_location=device)
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        step = state["step"]
        rngs = state["rng"]
        if len(rngs) != info.world_size:
            raise RuntimeError(f"{last}: saved by {len(rngs)} process(es), resuming with {info.world_size}")
        set_rng_state(rngs[info.rank])
    else:
        seed_everything(config.seed + 1 + info.rank)  # per-rank streams for noise and dropout

    net = model
    if info.distributed:
        unused = config.stage2_steps > 0 and config.loss.imitation_weight == 0.0  # score/validity heads idle
        net = DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None,
                                      find_unused_parameters=unused)
    logger = TrainLogger(out_dir, enabled=info.is_main, resume_step=step if step > 0 else None)

    # --- loop
    per_epoch = len(dataset_train) // (config.batch_size * info.world_size)
    if per_epoch == 0:
        raise ValueError(f"{len(dataset_train)} training samples are fewer than one global batch "
                         f"({config.batch_size} x {info.world_size})")
    end = config.total_steps if config.stop_at_step is None else min(config.total_steps, config.stop_at_step)
    bar = tqdm(total=config.total_steps, initial=step, disable=not (info.is_main and config.progress),
               dynamic_ncols=True, desc="train")
    t_last, steps_since = time.perf_counter(), 0
    model.train()
    focus = config.stage2_min_segments > 0 and config.stage2_steps > 0
    if focus:  # stage 2's own samples (multipark/training/stage2_focus.py), checked before stage 1 runs
        stage2_data = stage_dataset(dataset_train, config.stage2_min_segments, 2)
        per_epoch2 = len(stage2_data) // (config.batch_size * info.world_size)
        if per_epoch2 == 0:
            raise ValueError(f"stage2_min_segments={config.stage2_min_segments}: {len(stage2_data)} samples "
                             f"are fewer than one global batch ({config.batch_size} x {info.world_size})")
    while step < end:
        data, epoch, skip = dataset_train, *divmod(step, per_epoch)
        if focus and config.stage(step) == 2:
            data, epoch, skip = stage2_data, *divmod(step - config.stage1_steps, per_epoch2)
        for batch in epoch_loader(data, config, epoch, skip, info):
            stage = config.stage(step)
            batch = noise(to_device(batch, device))
            terms = train_step(net, criterion, anchors, optimizer, batch, stage, config.grad_clip)
            scheduler.step()
            step += 1
            bar.update(1)
            steps_since += 1
            if step % config.log_every == 0 or step == end:
                now = time.perf_counter()
                row = {"stage": stage, "lr": optimizer.param_groups[0]["lr"],
                       **{k: terms.get(k, float("nan")) for k in LOSS_COLUMNS},
                       "sec_per_step": (now - t_last) / steps_since}
                t_last, steps_since = now, 0
                logger.log("train", step, row)
                bar.set_postfix(stage=stage, loss=f"{terms['loss']:.4f}")
            val_due = bool(dataset_val is not None and len(dataset_val)) and (step == config.total_steps or
                                                   (config.val_every > 0 and step % config.val_every == 0))
            if val_due and info.is_main:
                metrics = validate(model, criterion, anchors, dataset_val, device, config.val_batch_size,
                                   config.val_top_k, config.val_max_samples, val_hook)
                logger.log("val", step, {"stage": stage, **metrics})
                bar.write(f"step {step}: " + ", ".join(f"{k}={v:.4g}" for k, v in metrics.items()))
            stage1_done = step == config.stage1_steps and config.stage2_steps > 0
            if step % config.ckpt_every == 0 or step == end or stage1_done:
                rngs = ddp.gather_objects(rng_state(), info)
                if info.is_main:
                    save_checkpoint(last, model, optimizer, scheduler, step, config, rngs)
                    if stage1_done:  # keep the teacher-forcing-only model for comparison
                        shutil.copyfile(last, out_dir / ".stage1.pt.tmp")
                        (out_dir / ".stage1.pt.tmp").replace(out_dir / "stage1.pt")
            if val_due or step % config.ckpt_every == 0 or stage1_done:
                ddp.barrier(info)
            if step >= end or (focus and step == config.stage1_steps):
                break  # the end, or stage 2 begins and draws from its own samples
    bar.close()
    logger.close()

    # --- finish
    if not ddp.params_in_sync(model, info):
        raise RuntimeError("data-parallel ranks ended with different parameters")
    done = step >= config.total_steps
    final = out_dir / ("final.pt" if done else "last.pt")
    if done and info.is_main:
        shutil.copyfile(last, out_dir / ".final.pt.tmp")
        (out_dir / ".final.pt.tmp").replace(final)
    ddp.barrier(info)
    return final
