"""Data-parallel training on CPU: 2 processes, gloo, DistributedDataParallel, DistributedSampler."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from torch.nn.parallel import DistributedDataParallel

from multipark.model import LossConfig, build_anchors, build_criterion, build_model
from multipark.training import NoiseConfig, SyntheticParkingDataset, TrainConfig, train
from multipark.training.distributed import params_in_sync, set_up
from multipark.training.step import train_step
from multipark.training.train_loop import epoch_loader, make_optimizer
from tests.test_model_batches import tiny_config


def _config(**kw) -> TrainConfig:
    base = dict(model=tiny_config(dropout=0.1), loss=LossConfig(rollout_top_k=2), noise=NoiseConfig(), batch_size=2,
                stage1_steps=1, stage2_steps=1, lr=1e-3, warmup_steps=0, log_every=1, val_every=0, ckpt_every=100,
                progress=False, num_threads=1)
    base.update(kw)
    return TrainConfig(**base)


def _worker(rank: int, world: int, port: int, out: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world),
                      LOCAL_RANK=str(rank))
    torch.set_num_threads(1)
    dist.init_process_group("gloo", rank=rank, world_size=world)
    cfg = _config()
    ds = SyntheticParkingDataset(8, cfg.model, seed=5, n_points=32)
    info = set_up("cpu")
    # (a) the building blocks: two steps (one per stage) of DDP on disjoint shards
    torch.manual_seed(0)
    model = build_model(cfg.model)
    init = torch.nn.utils.parameters_to_vector(model.parameters()).detach().clone()
    net = DistributedDataParallel(model)
    crit, anchors = build_criterion(cfg.loss, cfg.model), build_anchors(cfg.model)
    opt = make_optimizer(model, cfg)
    torch.manual_seed(100 + rank)  # different dropout on each rank: only gradient averaging keeps them equal
    seen = []
    for stage, batch in zip((1, 2), epoch_loader(ds, cfg, 0, 0, info)):
        seen.append(batch["target_pose"])
        train_step(net, crit, anchors, opt, batch, stage, cfg.grad_clip)
    params = torch.nn.utils.parameters_to_vector(model.parameters()).detach()
    torch.save({"init": init, "params": params, "seen": torch.cat(seen), "sync": params_in_sync(model, info)},
               Path(out) / f"rank{rank}.pt")
    # (b) the full train() on the same process group
    final = train(cfg, ds, None, Path(out) / "run")
    (Path(out) / f"final{rank}.txt").write_text(str(final))
    dist.destroy_process_group()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_process_ddp_step_keeps_ranks_in_sync(tmp_path):
    mp.spawn(_worker, args=(2, _free_port(), str(tmp_path)), nprocs=2, join=True)
    r0, r1 = torch.load(tmp_path / "rank0.pt"), torch.load(tmp_path / "rank1.pt")
    assert torch.equal(r0["init"], r1["init"])
    assert torch.equal(r0["params"], r1["params"]) and r0["sync"] and r1["sync"]
    assert not torch.equal(r0["params"], r0["init"])  # it did train
    assert not torch.equal(r0["seen"], r1["seen"])  # on different samples
    finals = {(tmp_path / f"final{r}.txt").read_text() for r in (0, 1)}
    assert finals == {str(tmp_path / "run" / "final.pt")}
    state = torch.load(tmp_path / "run" / "final.pt", weights_only=False)
    assert state["step"] == 2 and len(state["rng"]) == 2
