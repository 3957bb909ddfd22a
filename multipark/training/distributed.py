"""Data-parallel plumbing (torch.distributed): process group set-up from torchrun's environment."""

from __future__ import annotations

import gc
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass
class DistInfo:
    """Where this process stands in the run."""

    rank: int  # global rank
    world_size: int  # number of processes
    local_rank: int  # rank on this machine
    device: torch.device  # the device this process trains on
    owns_group: bool  # True when set_up created the process group (and tear_down destroys it)

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1


def resolve_device(name: str, local_rank: int = 0) -> torch.device:
    """``"auto"`` -> CUDA when available; ``"cuda"`` under several processes -> ``cuda:LOCAL_RANK``."""
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    dev = torch.device(name)
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise RuntimeError(f"device {name!r} requested but CUDA is not available")
        if dev.index is None:
            dev = torch.device("cuda", local_rank)
        torch.cuda.set_device(dev)
    return dev


def set_up(device: str) -> DistInfo:
    """Join (or create, from ``RANK`` / ``WORLD_SIZE`` / ``MASTER_ADDR`` / ``MASTER_PORT``) the process group.

    One process and no group: a plain single-process run. The backend is NCCL on CUDA, gloo on CPU.
    """
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    owns = False
    if not dist.is_initialized() and int(os.environ.get("WORLD_SIZE", "1")) > 1:
        wants_cuda = device.startswith("cuda") or (device == "auto" and torch.cuda.is_available())
        dist.init_process_group(backend="nccl" if wants_cuda else "gloo", init_method="env://")
        owns = True
    if dist.is_initialized():
        rank, world = dist.get_rank(), dist.get_world_size()
    else:
        rank, world = 0, 1
    return DistInfo(rank, world, local_rank, resolve_device(device, local_rank), owns)


def tear_down(info: DistInfo) -> None:
    """Destroy the group set_up created, after a collection: a ``DistributedDataParallel`` wrapper left in a
    reference cycle would otherwise keep gloo's work objects until interpreter exit, where destroying
    them can abort the process ("terminate called without an active exception")."""
    if info.owns_group and dist.is_initialized():
        gc.collect()
        dist.destroy_process_group()


def barrier(info: DistInfo) -> None:
    if info.distributed:
        dist.barrier()


def params_in_sync(model: torch.nn.Module, info: DistInfo) -> bool:
    """Whether every rank holds bit-identical parameters (one MAX and one MIN all-reduce)."""
    if not info.distributed:
        return True
    vec = torch.nn.utils.parameters_to_vector([p.detach() for p in model.parameters()])
    hi, lo = vec.clone(), vec.clone()
    dist.all_reduce(hi, op=dist.ReduceOp.MAX)
    dist.all_reduce(lo, op=dist.ReduceOp.MIN)
    return bool(torch.equal(hi, lo))


def gather_objects(obj, info: DistInfo) -> list:
    """``[obj of rank 0, obj of rank 1, ...]`` on every rank."""
    if not info.distributed:
        return [obj]
    out = [None] * info.world_size
    dist.all_gather_object(out, obj)
    return out
