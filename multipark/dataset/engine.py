"""``multipark dataset``: generate scenes, run the expert, write shards — resumable and parallel.

Scene ``i`` of a dataset is target ``i mod 3`` of lot ``i // 3``; the lot's difficulty and slot
type are drawn from the config's mixes with ``default_rng([seed, lot, 0x5eed])``, so a dataset's
scenes are a deterministic function of its config. Its expert solutions are not quite: the
expert works to wall-clock budgets, so on a slower or busier machine a scene may get fewer
alternative solutions (or, rarely, none within the budget). Shard ``k`` holds scenes ``[k·shard_size, (k+1)·shard_size)``.
A shard file is written atomically once all its scenes are planned, so a killed run loses at
most the shards in flight and resumes with the missing ones; ``shards=(a, b)`` restricts a run
to shard indices ``a ≤ k < b`` so separate machines can build disjoint parts of one dataset.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from multipark.dataset.config import DATASET_FORMAT_VERSION, DatasetConfig
from multipark.dataset.samples import expand_samples
from multipark.dataset.shards import open_dataset_dir, shard_is_complete, write_shard
from multipark.dataset.splits import VAL_SEED, check_training_seed
from multipark.io.errors import InputError
from multipark.scenes.generator import TARGETS_PER_LOT, lot_scenes
from multipark.scenes.model import Scene


def _draw(mix: dict, rng: np.random.Generator) -> str:
    names = sorted(mix)
    p = np.array([float(mix[n]) for n in names])
    return names[int(rng.choice(len(names), p=p / p.sum()))]


def dataset_scene(config: DatasetConfig, index: int) -> Scene:
    """Scene ``index`` of the dataset described by ``config``."""
    lot = index // TARGETS_PER_LOT
    rng = np.random.default_rng([config.seed, lot, 0x5EED])
    difficulty = _draw(config.difficulty_mix, rng)
    slot_type = _draw(config.type_mix, rng)
    return lot_scenes(difficulty, slot_type, config.seed, lot)[index % TARGETS_PER_LOT]


def _solve(job: tuple[DatasetConfig, int]) -> tuple[int, dict, object, float]:
    """Worker: build scene ``index`` and plan it with the expert."""
    from multipark.expert.planner import plan_scene

    config, index = job
    t0 = time.perf_counter()
    scene = dataset_scene(config, index)
    plan = plan_scene(scene, time_limit=config.expert_time_limit)
    return index, scene.to_dict(), plan, time.perf_counter() - t0


def _shard_scene_range(config: DatasetConfig, k: int) -> range:
    return range(k * config.shard_size, min((k + 1) * config.shard_size, config.scenes))


def _finish_shard(config: DatasetConfig, k: int, results: dict[int, tuple]) -> dict:
    from multipark.io.scene_io import scene_from_dict

    scenes, samples, dropped = [], [], []
    solved, seconds = 0, 0.0
    for pos, index in enumerate(_shard_scene_range(config, k)):
        scene_dict, plan, dt = results[index]
        seconds += dt
        scenes.append(scene_dict)
        if not plan.ok:
            dropped.append({"scene_id": scene_dict["id"], "reason": plan.error or "expert failed"})
            continue
        rng = np.random.default_rng([config.seed, index, 0xA1])
        new = expand_samples(pos, scene_from_dict(scene_dict), plan, rng, shift_starts=config.shift_starts,
                             along_starts=config.along_starts, max_segments=config.max_segments,
                             pieces=config.pieces)
        if not new:
            dropped.append({"scene_id": scene_dict["id"], "reason": f"more than {config.max_segments} segments"})
            continue
        solved += 1
        samples += new
    kinds = {kind: sum(s["kind"] == kind for s in samples) for kind in ("full", "shift", "along")}
    stats = {"scenes": len(scenes), "solved": solved, "dropped": dropped, "samples": len(samples), "kinds": kinds,
             "expert_seconds": round(seconds, 3)}
    return {"version": DATASET_FORMAT_VERSION, "shard": k, "digest": config.digest(), "scenes": scenes,
            "samples": samples, "stats": stats}


def build_dataset(root: str | Path, config: DatasetConfig, *, workers: int = 1, shards: tuple[int, int] | None = None,
                  progress: bool = True, validation: bool = False) -> dict:
    """Generate (or complete) a dataset directory.

    Args:
        root: output directory (created; an existing one must hold the same config).
        config: the recipe.
        workers: expert processes.
        shards: optional ``(first, end)`` shard index range.
        progress: show a progress bar.
        validation: a validation set, whose seed must be the reserved validation seed.

    Returns:
        A summary: shards written now, shards already present, scenes planned now, seconds.
    """
    if validation:
        if config.seed != VAL_SEED:
            raise InputError(f"a validation dataset uses seed {VAL_SEED}, got {config.seed}", field="seed")
    else:
        check_training_seed(config.seed)
    first, end = shards if shards is not None else (0, config.num_shards)
    if not (0 <= first < end <= config.num_shards):
        raise InputError(f"shard range {first}:{end} is outside 0:{config.num_shards}", field="shards")
    open_dataset_dir(root, config)
    todo = [k for k in range(first, end) if not shard_is_complete(root, k)]
    jobs = [(config, i) for k in todo for i in _shard_scene_range(config, k)]
    t0 = time.perf_counter()
    pending: dict[int, dict[int, tuple]] = {k: {} for k in todo}
    shard_of = {i: k for k in todo for i in _shard_scene_range(config, k)}
    bar = tqdm(total=len(jobs), desc="dataset", unit="scene", disable=not progress or not jobs, dynamic_ncols=True)
    ctx = mp.get_context("spawn") if workers > 1 else None
    pool = ctx.Pool(workers) if ctx else None
    try:
        results = pool.imap_unordered(_solve, jobs, chunksize=1) if pool else map(_solve, jobs)
        for index, scene_dict, plan, dt in results:
            k = shard_of[index]
            pending[k][index] = (scene_dict, plan, dt)
            bar.update(1)
            if len(pending[k]) == len(_shard_scene_range(config, k)):
                write_shard(root, k, _finish_shard(config, k, pending.pop(k)))
    finally:
        bar.close()
        if pool:
            pool.terminate()
            pool.join()
    return {"shards_written": len(todo), "shards_present": (end - first) - len(todo), "scenes_planned": len(jobs),
            "seconds": round(time.perf_counter() - t0, 1)}
