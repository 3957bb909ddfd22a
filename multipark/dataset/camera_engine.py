"""``multipark camera-data``: render every training sample's camera images — resumable, parallel, shardable.

Sample ``i`` of dataset shard ``k`` is rendered from its start pose (``sample["start"]``, the
pose the planner plans from) by :class:`multipark.camera.renderer.Renderer`, its look drawn by
``default_rng(image_seed(dataset seed, k, i))``: the images are a deterministic function of the
shard, the rig and the JPEG quality, whatever the number of workers. Each camera image is stored
as JPEG in the shard's camera file (:mod:`multipark.dataset.camera_files`), written atomically once
all the shard's samples are rendered, so a killed run loses at most the shard in flight and
resumes with the missing files; a file that is there but is no valid camera file of its shard
(damaged, stale, another rig) is reported in one line and rendered again. ``shards=(a, b)``
restricts a run to shard indices ``a ≤ k < b``; a shard that the dataset does not hold (yet) is
skipped and counted.

Single frames: each sample is rendered at its own start pose only, without past frames (see
:mod:`multipark.model.camera_encoder` for why).
"""

from __future__ import annotations

import multiprocessing as mp
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from multipark.camera.jpeg import DEFAULT_QUALITY, encode_jpeg
from multipark.camera.rig import Rig, load_rig
from multipark.dataset.camera_files import (
    CameraDataSpec,
    camera_file_problem,
    camera_path,
    default_camera_dir,
    file_meta,
    image_seed,
    open_camera_dir,
    write_camera_file,
)
from multipark.dataset.shards import read_dataset_shard, read_manifest_digest
from multipark.io.errors import InputError

CHUNK = 16  # samples per worker job


@dataclass(frozen=True)
class RenderJob:
    """Samples of one shard for one worker: ``(sample index, scene dict, start [x, y, yaw])`` each."""

    rig: Rig
    quality: int
    dataset_seed: int
    shard: int
    samples: tuple[tuple[int, dict, list[float]], ...]


def render_samples(job: RenderJob) -> tuple[int, list[tuple[int, list[bytes]]], float]:
    """Worker: render and encode a job's samples.

    Returns:
        ``(shard, [(sample index, [JPEG bytes per camera, rig order]), ...], seconds)``.
    """
    from multipark.camera.renderer import Renderer
    from multipark.io.scene_io import scene_from_dict

    t0 = time.perf_counter()
    renderer = Renderer(job.rig)
    out = []
    for i, scene_dict, start in job.samples:
        rng = np.random.default_rng(image_seed(job.dataset_seed, job.shard, i))
        images = renderer.render(scene_from_dict(scene_dict), rng, pose=start)
        out.append((i, [encode_jpeg(images[name], job.quality) for name in job.rig.names]))
    return job.shard, out, time.perf_counter() - t0


def _jobs(spec: CameraDataSpec, seed: int, k: int, shard: dict, chunk: int) -> list[RenderJob]:
    rows = [(i, shard["scenes"][s["scene"]], s["start"]) for i, s in enumerate(shard["samples"])]
    return [RenderJob(spec.rig, spec.quality, seed, k, tuple(rows[a:a + chunk])) for a in range(0, len(rows), chunk)]


def _stderr_line(line: str) -> None:
    sys.stderr.write(line + "\n")
    sys.stderr.flush()


def build_camera_data(root: str | Path, *, rig: Rig | str | Path = "default", out: str | Path | None = None,
                      quality: int = DEFAULT_QUALITY, workers: int = 1, shards: tuple[int, int] | None = None,
                      progress: bool = True, report: Callable[[str], None] | None = _stderr_line,
                      chunk: int = CHUNK) -> dict:
    """Render (or complete) the camera images of a dataset directory.

    Args:
        root: the dataset directory (its shards must be valid; a missing shard is skipped).
        rig: the camera rig, or a rig file / packaged rig name.
        out: the camera folder (default ``root/cameras``); an existing one must hold this rig's images.
        quality: JPEG quality (1 … 100).
        workers: renderer processes.
        shards: optional ``(first, end)`` shard index range.
        progress: show a progress bar (in samples).
        report: called with one line per camera file that is there but invalid (it is rendered
            again); ``None``: silent. Default: standard error.
        chunk: samples per worker job.

    Returns:
        A summary: ``files_written`` now, ``files_present``, ``files_replaced`` (one line each in
        ``replaced``), ``shards_without_data`` (dataset shards missing, skipped), ``samples_rendered``
        now, ``samples`` (of the range's valid files), ``bytes`` (their size on disk), ``seconds`` (wall),
        ``render_seconds`` (rendering and encoding, summed over workers).

    Raises:
        InputError: no dataset directory, an invalid dataset shard, a shard range outside the
            dataset, a camera folder of another rig or quality, a bad quality.
    """
    config, digest = read_manifest_digest(root)
    first, end = shards if shards is not None else (0, config.num_shards)
    if not (0 <= first < end <= config.num_shards):
        raise InputError(f"shard range {first}:{end} is outside 0:{config.num_shards}", field="shards")
    if isinstance(quality, bool) or not isinstance(quality, int) or not 1 <= quality <= 100:
        raise InputError(f"JPEG quality must be a whole number within [1, 100], got {quality!r}", field="quality")
    if workers < 1 or chunk < 1:
        raise InputError(f"workers and chunk must be positive, got {workers} and {chunk}")
    rig = rig if isinstance(rig, Rig) else load_rig(rig)
    spec = CameraDataSpec(rig=rig, quality=quality, dataset_digest=digest)
    camera_dir = Path(out) if out is not None else default_camera_dir(root)
    open_camera_dir(camera_dir, spec)

    todo, replaced, missing_data, present = [], [], 0, []
    for k in range(first, end):
        try:
            shard = read_dataset_shard(root, k, config, digest)
        except InputError as e:
            if e.reason == "missing shard":
                missing_data += 1
                continue
            raise
        problem = camera_file_problem(camera_dir, k, file_meta(spec, k, shard))
        if problem is None:
            present.append((k, len(shard["samples"])))
            continue
        todo.append((k, len(shard["samples"])))
        if problem != "missing":
            replaced.append(f"{problem}; rendering it again")
            if report is not None:
                report(replaced[-1])
    total = sum(n for _, n in todo)
    t0 = time.perf_counter()
    render_seconds = 0.0
    bar = tqdm(total=total, desc="camera-data", unit="sample", disable=not progress or not total, dynamic_ncols=True)
    ctx = mp.get_context("spawn") if workers > 1 else None
    pool = ctx.Pool(workers) if ctx else None
    try:
        for k, n in todo:
            shard = read_dataset_shard(root, k, config, digest)
            jobs = _jobs(spec, config.seed, k, shard, chunk)
            images: list[list[bytes] | None] = [None] * n
            for _, rows, dt in (pool.imap(render_samples, jobs) if pool else map(render_samples, jobs)):
                render_seconds += dt
                for i, jpegs in rows:
                    images[i] = jpegs
                bar.update(len(rows))
            write_camera_file(camera_dir, k, file_meta(spec, k, shard), images)
    finally:
        bar.close()
        if pool:
            pool.terminate()
            pool.join()
    done = sorted(present + todo)
    return {"files_written": len(todo), "files_present": len(present), "files_replaced": len(replaced),
            "replaced": replaced, "shards_without_data": missing_data, "samples_rendered": total,
            "samples": sum(n for _, n in done), "bytes": sum(camera_path(camera_dir, k).stat().st_size for k, _ in done),
            "seconds": round(time.perf_counter() - t0, 2), "render_seconds": round(render_seconds, 3),
            "camera_dir": str(camera_dir)}
