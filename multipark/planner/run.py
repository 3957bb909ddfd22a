"""Driving a planner over many scenes: in order, with a progress bar, in one or several processes."""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Sequence

from tqdm import tqdm

from multipark.plan import Plan
from multipark.planner.base import Planner
from multipark.scenes.model import Scene


def _init_worker(threads: int) -> None:
    """Per worker process: torch threads (two workers on two cores must not each take both) and the allocator
    as the ``multipark`` entry point sets it."""
    import torch

    from multipark.allocator import keep_freed_memory

    keep_freed_memory()
    torch.set_num_threads(threads)


def plan_scenes(planner: Planner, scenes: Sequence[Scene], workers: int = 1, progress: bool = True,
                desc: str | None = None) -> list[Plan]:
    """Plans of ``planner`` for ``scenes``, in their order.

    Args:
        planner: any :class:`~multipark.planner.base.Planner`; it must pickle when ``workers > 1``.
        scenes: the scenes.
        workers: processes planning in parallel (``spawn``; each worker gets one torch thread; the
            planner travels with each scene); 1 plans in this process, one scene at a time (batch 1), so ``time_ms`` is a
            batch-1 latency.
        progress: show a progress bar.
        desc: the progress bar's label (default: the planner's name).
    """
    bar = tqdm(total=len(scenes), desc=desc or planner.name, unit="scene", disable=not progress, dynamic_ncols=True)
    plans: list[Plan] = []
    try:
        if workers > 1 and len(scenes) > 1:
            ctx = mp.get_context("spawn")
            with ctx.Pool(min(workers, len(scenes)), initializer=_init_worker, initargs=(1,)) as pool:
                for plan in pool.imap(planner.plan, scenes, chunksize=1):
                    plans.append(plan)
                    bar.update(1)
        else:
            for scene in scenes:
                plans.append(planner.plan(scene))
                bar.update(1)
    finally:
        bar.close()
    return plans
