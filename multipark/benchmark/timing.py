"""Table II: inference time of the autoregressive models, batch 1, one thread.

All models are timed in one process, one after another, on the same scenes: per scene the
whole ``plan`` (rasterise, network and everything after it) and the network alone
(``generate`` on features built beforehand), twice:

- with the spec's planner settings, each method's default: MultiPark decodes ``2 · top_k``
  candidates (30 at the spec's default top_k, 15) and ranks them, OnlyReg, ParkingE2E, TransParking and TransFuser
  one path, ParkingMLP its ``n_paths``; how many each plan held is recorded (``candidates``);
- at one candidate for every method (:data:`ONE_CANDIDATE`): the rollout at ``top_k`` 1, the
  network's best chain kept (``selection: score``, ``max_candidates`` 1), so MultiPark decodes
  its two chains, one per first gear, as OnlyReg does, and returns the better one.

The measurements are kept in ``OUT/timing/table_II.json`` and redone only when a checkpoint's
weights (their digest: :mod:`multipark.benchmark.provenance`), the models, the scene ids, the
planner settings or the machine (CPU model, cores, torch) changed.
"""

from __future__ import annotations

import time
from pathlib import Path

import torch
from tqdm import tqdm

from multipark.benchmark.provenance import weights_digest
from multipark.benchmark.runner import make_planner, plan_settings
from multipark.benchmark.spec import BenchmarkSpec
from multipark.io.atomic import read_json_record, write_json_atomic
from multipark.scenes.model import Scene

ONE_CANDIDATE = {"top_k": 1, "selection": "score", "decoding": "rollout", "max_candidates": 1}  # equal counts


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1000.0


def time_planner(planner, scenes: list[Scene], warmup: int) -> dict[str, list]:
    """Per-scene milliseconds of a :class:`~multipark.planner.learned.LearnedPlanner`'s ``plan`` and of its
    network alone, and the candidates each plan held (its path and the others; 0 without a plan)."""
    for s in scenes[:warmup]:
        planner.plan(s)
    plan_ms, counts = [], []
    for s in scenes:
        t0 = time.perf_counter()
        plan = planner.plan(s)
        plan_ms.append(_ms(t0))
        counts.append(1 + len(plan.candidates) if plan.ok else 0)
    feats = [planner.features(s) for s in scenes]  # rasters built before timing the network
    net_ms = []
    with torch.no_grad():
        for f in feats:
            t0 = time.perf_counter()
            planner.model.generate(f["bev"], f["target_pose"], top_k=planner.top_k)
            net_ms.append(_ms(t0))
    return {"plan_ms": plan_ms, "network_ms": net_ms, "candidates": counts}


def _settings(spec: BenchmarkSpec) -> dict:
    """What a timing record must have been measured with: the settings and the machine (a record restored on
    another CPU is measured again)."""
    import os

    from multipark.benchmark.report import cpu_model

    return {"threads": 1, "batch": 1, "warmup": spec.timing.warmup, **plan_settings(spec, "learned"),
            "one_candidate": ONE_CANDIDATE,
            "machine": f"{cpu_model()}, {os.cpu_count()} cores, torch {torch.__version__}"}


def timing_fresh(path: Path, spec: BenchmarkSpec, checkpoints: dict[str, Path], scenes: list[Scene]) -> bool:
    """The stored measurements cover these models (their weights' digests), scenes and settings."""
    old = read_json_record(path)
    if not all(p.exists() for p in checkpoints.values()):
        return False
    return (old is not None and sorted(old.get("results", {})) == sorted(checkpoints)
            and old.get("weights") == {k: weights_digest(v) for k, v in checkpoints.items()}
            and old.get("scenes") == [s.id for s in scenes] and old.get("settings") == _settings(spec))


def measure(path: Path, spec: BenchmarkSpec, checkpoints: dict[str, Path], scenes: list[Scene],
            progress: bool = True) -> dict:
    """Time every checkpoint (run name -> path) on ``scenes`` with one torch thread, with the spec's settings and
    at one candidate (``results[name]["one"]``); write and return the record."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        results = {}
        for name, ckpt in tqdm(checkpoints.items(), desc="time (Table II)", unit="model", disable=not progress):
            results[name] = time_planner(make_planner(spec, ckpt), scenes, spec.timing.warmup)
            results[name]["one"] = time_planner(make_planner(spec, ckpt, **ONE_CANDIDATE), scenes, spec.timing.warmup)
    finally:
        torch.set_num_threads(threads)
    record = {"settings": _settings(spec), "scenes": [s.id for s in scenes],
              "checkpoints": {k: str(v) for k, v in checkpoints.items()},
              "weights": {k: weights_digest(v) for k, v in checkpoints.items()}, "results": results}
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, record, indent=1)
    return record
