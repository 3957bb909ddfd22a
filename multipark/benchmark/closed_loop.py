"""Table I's closed loop: drive the listed runs' planners on the fixed suites, score the drives, resumably.

Each run of ``closed_loop.runs`` (``expert``: the expert planner) drives the first
``closed_loop.scenes`` scenes of each fixed suite's test set (at most the ones its open-loop
plans cover, so that both score the same scenes) with the planner object its plans are made
with (:meth:`~multipark.benchmark.runner.Runner.planner`): the simulated car of
:class:`~multipark.sim.closed_loop.ClosedLoopDriver`, as ``multipark drive`` drives it.

Files, beside the open-loop ones (:class:`~multipark.benchmark.layout.Layout`):

- ``OUT/plans/NAME/drives-SET.json``: the drive file (drive JSON v1), kept while up to date:
  made from the current checkpoint and scene file (their digests:
  :mod:`multipark.benchmark.provenance`), for the same scenes, with the same settings
  (:func:`drive_settings`: the planner's and the driving's);
- ``OUT/plans/NAME/drives-SET.json.partial.jsonl``: while a set is driven, each finished drive
  is appended (a header line with the settings, then a drive per line, as ``multipark drive``
  keeps them), so a killed benchmark loses only the drives in progress;
- ``OUT/metrics/NAME/drives-SET.json``: their scores (:func:`~multipark.metrics.closed_loop.evaluate_drives`),
  redone only when missing, made from other sources or settings, or for other scenes (a suite
  whose scores are up to date is not driven again even where its drive file is gone).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from tqdm import tqdm

from multipark.benchmark.eval_sets import EvalSet
from multipark.benchmark.layout import Layout
from multipark.benchmark.provenance import recorded_sources, sources
from multipark.benchmark.runner import _ids, plan_settings
from multipark.benchmark.runs import Run
from multipark.benchmark.spec import EXPERT, BenchmarkSpec
from multipark.dataset.splits import SUITE_DIFFICULTIES
from multipark.io.atomic import read_json, read_json_record, write_bytes_atomic, write_json_atomic
from multipark.io.drive_io import Drive, drive_from_dict, drive_to_dict, write_drives
from multipark.io.errors import InputError
from multipark.planner.base import Planner
from multipark.scenes.model import Scene
from multipark.sim.closed_loop import ClosedLoopDriver, DriveConfig, drive_scenes


def drive_config(replan: bool) -> DriveConfig:
    """The driving of ``multipark drive`` (its defaults), with or without replanning (``--no-replan``)."""
    if replan:
        return DriveConfig()
    return DriveConfig(replan_at_gear_shift=False, drift_distance=1e9, drift_heading_deg=1e9, stop_short_attempts=0)


def drive_settings(spec: BenchmarkSpec, run: str) -> dict:
    """What a drive file of ``run`` must have been made with: the planner's settings and the driving's."""
    c = drive_config(spec.closed_loop.replan)
    return {"planner": plan_settings(spec, run),
            "drive": {"replan": spec.closed_loop.replan, "stop_short_attempts": c.stop_short_attempts,
                      "time_limit": c.time_limit}}


def driven_scenes(spec: BenchmarkSpec, es: EvalSet) -> list[Scene]:
    """The scenes of ``es`` that are driven: its first ``closed_loop.scenes`` (null: all it uses)."""
    n = spec.closed_loop.scenes
    return list(es.scenes if n is None else es.scenes[:n])


def driven_folders(spec: BenchmarkSpec, runs: dict[str, Run]) -> list[str]:
    """The run folders (and ``expert``) of ``closed_loop.runs``, in its order, each once."""
    return list(dict.fromkeys(EXPERT if n == EXPERT else runs[n].name for n in spec.closed_loop.runs))


def drives_fresh(layout: Layout, spec: BenchmarkSpec, run: str, es: EvalSet) -> bool:
    """The drive file of ``run`` on ``es`` is up to date: made from the current checkpoint and scene file (their
    digests: :mod:`multipark.benchmark.provenance`), for the driven scenes, with :func:`drive_settings`."""
    current = sources(layout, run, es.file)
    obj = read_json_record(layout.drives(run, es.name)) if current is not None else None
    return (obj is not None and recorded_sources(obj) == current
            and _ids(obj.get("drives")) == [s.id for s in driven_scenes(spec, es)]
            and (obj.get("benchmark") or {}).get("settings") == drive_settings(spec, run))


def drive_metrics_fresh(layout: Layout, spec: BenchmarkSpec, run: str, es: EvalSet) -> bool:
    """The closed-loop scores of ``run`` on ``es`` are up to date: they score drives made from the current
    checkpoint and scene file with :func:`drive_settings` (their record), for the driven scenes; the drive file
    itself need not be there any more."""
    current = sources(layout, run, es.file)
    obj = read_json_record(layout.drive_metrics(run, es.name)) if current is not None else None
    return (obj is not None and recorded_sources(obj) == current
            and _ids(obj.get("scenes")) == [s.id for s in driven_scenes(spec, es)]
            and (obj.get("benchmark") or {}).get("settings") == drive_settings(spec, run))


def partial_path(drives: Path) -> Path:
    """Where the finished drives of a set in progress are kept."""
    return drives.with_name(drives.name + ".partial.jsonl")


def finished_drives(partial: Path, settings: dict, scene_ids: Sequence[str], made_from: dict | None) -> list[Drive]:
    """The drives a killed call finished: those of ``partial`` that drove ``scene_ids`` in order, up to the first
    unreadable (cut) line or another scene.

    Nothing is kept when the file is missing, or was made with other settings or from other sources (the
    digests ``made_from`` of :func:`~multipark.benchmark.provenance.sources`, in its header line).
    """
    if not partial.exists():
        return []
    lines = partial.read_text(encoding="utf-8", errors="replace").splitlines()
    try:
        head = json.loads(lines[0]) if lines else {}
        if head.get("settings") != settings or head.get("sources") != made_from:
            return []
    except (ValueError, AttributeError):
        return []
    done: list[Drive] = []
    for line, sid in zip(lines[1:], scene_ids):
        try:
            d = drive_from_dict(json.loads(line))
        except (ValueError, InputError):
            break  # a line cut by the kill: driven again
        if d.scene_id != sid:
            break
        done.append(d)
    return done


def drive_set(driver: ClosedLoopDriver, scenes: Sequence[Scene], path: Path, planner_name: str, extra: dict,
              workers: int = 1, progress: bool = True, desc: str = "drive") -> list[Drive]:
    """Drive ``scenes`` (reusing the drives a killed call finished) and write the drive file ``path``.

    Args:
        driver: the closed-loop driver (its planner built as for the plans).
        scenes: the scenes to drive, in order.
        path: the drive file to write; its sidecar (:func:`partial_path`) holds the finished drives meanwhile.
        planner_name: the drive file's planner name.
        extra: the drive file's ``benchmark`` record; its ``settings`` and ``sources`` (the digests of the
            checkpoint and the scene file) also stamp the sidecar, whose drives are kept only for the same.
        workers: scenes driven in parallel.
        progress: show a progress bar.
        desc: the bar's label.

    Returns:
        The drives in the order of ``scenes``.
    """
    settings, made_from = extra["settings"], extra.get("sources")
    partial = partial_path(path)
    done = finished_drives(partial, settings, [s.id for s in scenes], made_from)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = json.dumps({"settings": settings, "sources": made_from}) + "\n"  # rewritten without a line a kill may have cut
    write_bytes_atomic(partial, (header + "".join(json.dumps(drive_to_dict(d)) + "\n" for d in done)).encode())
    bar = tqdm(total=len(scenes), initial=len(done), desc=desc, unit="scene", disable=not progress,
               dynamic_ncols=True)

    def save(d: Drive) -> None:
        with partial.open("a", encoding="utf-8") as f:
            f.write(json.dumps(drive_to_dict(d)) + "\n")
        bar.update(1)

    drives = list(done)
    try:
        drives += list(drive_scenes(driver, list(scenes[len(done):]), workers, done=save))
    finally:
        bar.close()
    write_drives(path, planner_name, drives, extra={"benchmark": extra})
    partial.unlink(missing_ok=True)
    return drives


def drive_and_score(layout: Layout, spec: BenchmarkSpec, run: str, sets: dict[str, EvalSet],
                    planner: Callable[[], tuple[Planner, str]], progress: bool = True) -> None:
    """Drive (when stale) and score (when stale) ``run`` (a run folder or ``expert``) on every fixed suite.

    Args:
        layout: the output folder.
        spec: the benchmark spec.
        run: the run folder's name, or ``expert``.
        sets: the test sets (the fixed suites among them are driven).
        planner: builds the planner and the name its plan files carry; called only when a set must be driven.
        progress: show progress bars.
    """
    cl = spec.closed_loop
    built: tuple[Planner, str] | None = None
    for d in SUITE_DIFFICULTIES:
        es = sets[d]
        scenes = driven_scenes(spec, es)
        if drive_metrics_fresh(layout, spec, run, es):
            continue
        if not drives_fresh(layout, spec, run, es):
            if built is None:
                built = planner()
            sys.stdout.write(f"benchmark: closed loop, {run} on {es.name} ({len(scenes)} scenes)\n")
            extra = {"run": run, "set": es.name, "scene_file": str(es.file), "settings": drive_settings(spec, run),
                     "sources": sources(layout, run, es.file)}
            if run != EXPERT:
                extra["checkpoint"] = str(layout.checkpoint(run))
            drive_set(ClosedLoopDriver(built[0], drive_config(cl.replan)), scenes, layout.drives(run, es.name),
                      built[1], extra, workers=cl.workers, progress=progress,
                      desc=f"drive {run}/{es.name}")
        _score(layout, spec, run, es, scenes, progress)


def _score(layout: Layout, spec: BenchmarkSpec, run: str, es: EvalSet, scenes: list[Scene], progress: bool) -> None:
    from multipark.io.drive_io import read_drives
    from multipark.metrics.closed_loop import evaluate_drives

    if drive_metrics_fresh(layout, spec, run, es):
        return
    path = layout.drives(run, es.name)
    try:
        name, drives = read_drives(path)
        result = evaluate_drives(scenes, name, drives, progress=progress)
    except InputError as e:
        raise e.located(file=str(path)) from None
    result["benchmark"] = {"run": run, "set": es.name, "settings": drive_settings(spec, run),
                           "sources": sources(layout, run, es.file)}  # those of the drives (fresh)
    out = layout.drive_metrics(run, es.name)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out, result, indent=1)


class ClosedLoopStore:
    """Up-to-date closed-loop scores of the driven run folders, read once; pooled over suites on request.

    Args:
        spec: the benchmark spec.
        layout: the output folder.
        sets: the test sets.
        driven: the run folders (and ``expert``) that are driven.
    """

    def __init__(self, spec: BenchmarkSpec, layout: Layout, sets: dict[str, EvalSet], driven: Sequence[str]):
        self.spec = spec
        self.layout = layout
        self.sets = sets
        self.driven = tuple(dict.fromkeys(driven))
        self._rows: dict[tuple[str, str], list[dict] | None] = {}

    def rows(self, run: str, set_name: str) -> list[dict] | None:
        """The per-scene closed-loop rows of ``run`` on one suite (``None``: not up to date)."""
        key = (run, set_name)
        if key not in self._rows:
            fresh = set_name in self.sets and drive_metrics_fresh(self.layout, self.spec, run, self.sets[set_name])
            self._rows[key] = read_json(self.layout.drive_metrics(run, set_name))["scenes"] if fresh else None
        return self._rows[key]

    def metrics(self, run: str, parts: Sequence[str]) -> tuple[dict | None, list[str]]:
        """The closed-loop metric set of ``run`` over the suites ``parts`` pooled, and the ``run/drives-SET``
        files missing for it."""
        from multipark.metrics.closed_loop import aggregate_drives

        rows, missing = [], []
        for p in parts:
            r = self.rows(run, p)
            if r is None:
                missing.append(f"{run}/drives-{p}")
            else:
                rows += r
        return (aggregate_drives(rows) if not missing else None), missing
