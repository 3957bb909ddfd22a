"""``multipark dataset``: generate scenes, run the expert, write shards — resumable and parallel.

Scene ``i`` of a dataset is target ``i mod 3`` of lot ``i // 3``; the lot's difficulty and slot
type are drawn from the config's mixes with ``default_rng([seed, lot, 0x5eed])``, so a dataset's
scenes are a deterministic function of its config, and so are its expert solutions: the
expert's budget is a number of search expansions (``expert_max_expansions``), not time. Its
wall-time cap (``expert_time_limit``) is a safety net only; the shards list the scenes where it
fired (``stats.time_capped``), the only ones whose solutions can differ between runs. Shards
hold no timings (those go to ``shard-NNNNN.timing.json``), so two builds of one config on one
machine write byte-identical shards, whatever the number of workers.
Shard ``k`` holds scenes ``[k·shard_size, (k+1)·shard_size)``.
A shard file is written atomically once all its scenes are planned, so a killed run loses at
most the shards in flight and resumes with the missing ones; a shard that is there but is no
valid shard of this dataset (damaged, another index, another config, missing fields) is
reported in one line and regenerated. ``shards=(a, b)`` restricts a run to shard indices
``a ≤ k < b`` so separate machines can build disjoint parts of one dataset.
"""

from __future__ import annotations

import multiprocessing as mp
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from multipark.dataset.config import DATASET_FORMAT_VERSION, DatasetConfig
from multipark.dataset.samples import expand_samples
from multipark.dataset.shards import open_dataset_dir, shard_problem, write_shard
from multipark.dataset.splits import VAL_SEED, check_training_seed
from multipark.io.errors import InputError
from multipark.scenes.generator import TARGETS_PER_LOT, lot_scenes
from multipark.scenes.levels import StartSampling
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
    if config.far_start_share and rng.random() < config.far_start_share:
        # starts farther along the aisle, as in real lots (DLP: 5-17 m from the slot); a lot too
        # short for them is drawn with the usual ranges
        far = StartSampling(along_bay=config.far_start_along, along_parallel=config.far_start_along)
        try:
            return lot_scenes(difficulty, slot_type, config.seed, lot, sampling=far)[index % TARGETS_PER_LOT]
        except RuntimeError:
            pass
    return lot_scenes(difficulty, slot_type, config.seed, lot)[index % TARGETS_PER_LOT]


def _solve(job: tuple[DatasetConfig, int]) -> tuple[int, dict, object, float]:
    """Worker: build scene ``index`` and plan it with the expert."""
    from multipark.expert.planner import plan_scene

    config, index = job
    t0 = time.perf_counter()
    scene = dataset_scene(config, index)
    plan = plan_scene(scene, max_expansions=config.expert_max_expansions, time_limit=config.expert_time_limit)
    return index, scene.to_dict(), plan, time.perf_counter() - t0


def _shard_scene_range(config: DatasetConfig, k: int) -> range:
    return range(k * config.shard_size, min((k + 1) * config.shard_size, config.scenes))


def _finish_shard(config: DatasetConfig, k: int, results: dict[int, tuple]) -> tuple[dict, dict]:
    """The shard ``k`` (nothing in it depends on the clock) and its timing record."""
    from multipark.io.scene_io import scene_from_dict

    scenes, samples, dropped, capped = [], [], [], []
    solved, seconds = 0, []
    for pos, index in enumerate(_shard_scene_range(config, k)):
        scene_dict, plan, dt = results[index]
        seconds.append(round(dt, 3))
        scenes.append(scene_dict)
        if plan.extra.get("expert", {}).get("time_capped"):
            capped.append(scene_dict["id"])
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
             "time_capped": capped}
    shard = {"version": DATASET_FORMAT_VERSION, "shard": k, "digest": config.digest(), "scenes": scenes,
             "samples": samples, "stats": stats}
    timing = {"shard": k, "expert_seconds": round(sum(seconds), 3), "scene_seconds": seconds}
    return shard, timing


def _stderr_line(line: str) -> None:
    sys.stderr.write(line + "\n")
    sys.stderr.flush()


def build_dataset(root: str | Path, config: DatasetConfig, *, workers: int = 1, shards: tuple[int, int] | None = None,
                  progress: bool = True, validation: bool = False,
                  report: Callable[[str], None] | None = _stderr_line) -> dict:
    """Generate (or complete) a dataset directory.

    Args:
        root: output directory (created; an existing one must hold the same config).
        config: the recipe.
        workers: expert processes.
        shards: optional ``(first, end)`` shard index range.
        progress: show a progress bar.
        validation: a validation set, whose seed must be the reserved validation seed.
        report: called with one line per shard that is there but invalid (it is regenerated);
            ``None``: silent. Default: standard error.

    Returns:
        A summary: shards written now, shards already present, shards that were invalid and
        are regenerated (``shards_replaced``, one line each in ``replaced``), scenes planned
        now, seconds.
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
    todo, replaced = [], []
    for k in range(first, end):
        problem = shard_problem(root, k, config)
        if problem is None:
            continue
        todo.append(k)
        if problem != "missing":
            replaced.append(f"{problem}; regenerating it")
            if report is not None:
                report(replaced[-1])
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
                write_shard(root, k, *_finish_shard(config, k, pending.pop(k)))
    finally:
        bar.close()
        if pool:
            pool.terminate()
            pool.join()
    return {"shards_written": len(todo), "shards_present": (end - first) - len(todo),
            "shards_replaced": len(replaced), "replaced": replaced, "scenes_planned": len(jobs),
            "seconds": round(time.perf_counter() - t0, 1)}
