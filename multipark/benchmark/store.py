"""The benchmark's results kept in the repository, so that its many hours of training add up across machines.

A benchmark at the shipped checkpoint's budget is many hours of training, one run at a time, far
more than one machine's session holds. Its output folder (``OUT``, under ``runs/``) is not in the
repository; the spec's ``store`` folder is. After each run is trained, and after each score, the
benchmark writes there what the tables need and what later runs start from:

    STORE/runs/NAME/weights.pt      the finished run's weights, config and step (no optimizer state); none for a
                                    run taken from a checkpoint file (``from_run``: the shipped ones), which
                                    the next call takes from there again
    STORE/runs/NAME/stage1.pt       the whole stage-1 checkpoint of a run whose stage 1 others share
    STORE/runs/NAME/last.pt         an unfinished run's last checkpoint, only where asked (``--store-only``), so a
                                    run longer than one machine's session resumes on the next (removed once the
                                    run is finished and stored)
    STORE/runs/NAME/{benchmark.json, config.yaml, train.csv, val.csv, adopted_from.json, stage1_source.json}
    STORE/metrics/NAME/SET.json, STORE/metrics/NAME/drives-SET.json    the per-scene scores
    STORE/timing/table_II.json      Table II's measurements
    STORE/figures/plans.json        the plans the figure draws

A benchmark call first restores into ``OUT`` what ``OUT`` lacks: a stored run whose recorded
effective config is the run's current one becomes ``OUT/runs/NAME`` with ``weights.pt`` as its
``final.pt`` (a stored run of another config is left out, with a note; a stored ``last.pt`` is
taken where it is further along than ``OUT``'s), and the stored scores and timing are copied
where ``OUT`` has none, or has one made from other weights or scenes than the current ones while
the stored one was made from these (so deleting a score in ``OUT`` alone does not redo it:
delete it in the store too). Whether a score is up to date is then decided as
for any other: by the digests of the weights and the scene file it records
(:mod:`multipark.benchmark.provenance`), not by its age, so scores restored on another machine
count exactly when they were made from these weights and these scenes. Plans and drives, which
are large, are not kept: a restored score stands without them, and a set whose score is stale
is planned again from the restored weights.

Every file is written atomically; a file whose content is already stored is not rewritten.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable
from pathlib import Path

from multipark.benchmark.layout import Layout
from multipark.io.atomic import copy_file_atomic
from multipark.io.errors import InputError

WEIGHTS = "weights.pt"
RUN_FILES = ("benchmark.json", "config.yaml", "train.csv", "val.csv", "adopted_from.json", "stage1_source.json")
OUTPUT_DIRS = ("metrics", "timing", "figures")
OUTPUT_FILES = ("figures/plans.json",)  # of the figures folder, only the plans (the picture is redrawn)


def _same_bytes(a: Path, b: Path) -> bool:
    return a.exists() and b.exists() and a.stat().st_size == b.stat().st_size and a.read_bytes() == b.read_bytes()


def _step(checkpoint: Path) -> int:
    """The optimizer steps a checkpoint holds (-1: none there, or unreadable)."""
    from multipark.training.checkpoint import load_checkpoint

    if not checkpoint.is_file():
        return -1
    try:
        return int(load_checkpoint(checkpoint).get("step", -1))
    except (OSError, ValueError):
        return -1


def _adopted_file(folder: Path) -> bool:
    """Whether the run folder was taken from a checkpoint file (``from_run``) that still exists: the store keeps
    no second copy of those weights, and a call takes them from there again."""
    from multipark.benchmark.adopt import adopted_source

    source = adopted_source(folder)
    return source is not None and Path(source).is_file()


def _copy(src: Path, dst: Path) -> bool:
    """Copy ``src`` to ``dst`` atomically unless it holds the same bytes; whether it was written."""
    if _same_bytes(src, dst):
        return False
    dst.parent.mkdir(parents=True, exist_ok=True)
    copy_file_atomic(src, dst)
    return True


class Store:
    """The ``store`` folder of a spec, beside the output folder ``layout``.

    Args:
        root: the store folder (created when first written).
        layout: the benchmark's output folder.
    """

    def __init__(self, root: str | Path, layout: Layout):
        self.root = Path(root)
        self.layout = layout

    def run_dir(self, name: str) -> Path:
        return self.root / "runs" / name

    # ------------------------------------------------------------------ restore
    def restore(self, runs: Iterable) -> list[str]:
        """Copy into the output folder what it lacks (module docstring); returns a line per run restored or
        left out."""
        from multipark.benchmark.runs import check_run_folder

        lines = []
        for run in runs:
            src, dst = self.run_dir(run.name), self.layout.run_dir(run.name)
            done = (src / WEIGHTS).is_file()
            unfinished = not done and (src / "last.pt").is_file() and _step(src / "last.pt") > _step(dst / "last.pt")
            if not (done or unfinished) or self.layout.checkpoint(run.name).exists():
                continue
            if not (src / "benchmark.json").is_file():
                lines.append(f"store: {src} holds no benchmark.json; not restored")
                continue
            try:
                check_run_folder(run, src)
            except InputError:
                lines.append(f"store: {src} was trained from another effective config than run {run.name!r}'s; "
                             "not restored (it trains again)")
                continue
            for name in (*RUN_FILES, "stage1.pt"):
                if (src / name).is_file():
                    _copy(src / name, dst / name)
            if unfinished:  # it resumes from there
                _copy(src / "last.pt", dst / "last.pt")
                lines.append(f"store: {run.name}'s unfinished run restored from {src} (it resumes)")
                continue
            _copy(src / WEIGHTS, self.layout.checkpoint(run.name))  # last: the run is done once it is there
            lines.append(f"store: {run.name} restored from {src}")
        return lines

    def restore_outputs(self, current: Callable[[Path], dict | None]) -> list[str]:
        """Copy the stored scores, timing and figure plans into the output folder where it lacks them, or where
        its own file was made from other sources than the current ones and the stored one from the current
        ones (``current``: a stored file's path relative to the store -> the current sources' digests, or
        ``None`` where they are unknown: then only a missing file is copied)."""
        from multipark.benchmark.provenance import recorded_sources
        from multipark.io.atomic import read_json_record

        restored = 0
        for sub in OUTPUT_DIRS:
            for src in sorted((self.root / sub).rglob("*.json")) if (self.root / sub).is_dir() else []:
                rel = src.relative_to(self.root)
                if sub == "figures" and rel.as_posix() not in OUTPUT_FILES:
                    continue
                dst = self.layout.root / rel
                if dst.exists():
                    now = current(rel)
                    if (now is None or recorded_sources(read_json_record(dst)) == now
                            or recorded_sources(read_json_record(src)) != now):
                        continue
                if _copy(src, dst):
                    restored += 1
        return [f"store: {restored} score, timing and figure files restored from {self.root}"] if restored else []

    # ------------------------------------------------------------------ keep
    def keep_run(self, run, stage1: bool, unfinished: bool = False) -> bool:
        """Store a finished run of the output folder (its weights, logs and, with ``stage1``, its ``stage1.pt``);
        whether anything was written. A run without ``final.pt`` is left alone, unless ``unfinished``: then
        its ``last.pt`` and logs are stored, to resume from."""
        final = self.layout.checkpoint(run.name)
        src, dst = self.layout.run_dir(run.name), self.run_dir(run.name)
        if not final.exists() and not (unfinished and (src / "last.pt").is_file()):
            return False
        wrote = False
        for name in RUN_FILES:
            if (src / name).is_file():
                wrote |= _copy(src / name, dst / name)
        if stage1 and (src / "stage1.pt").is_file():
            wrote |= _copy(src / "stage1.pt", dst / "stage1.pt")
        if not final.exists():
            if _step(src / "last.pt") <= _step(dst / "last.pt"):
                return wrote  # the stored one is as far along (another machine's, perhaps further)
            return _copy(src / "last.pt", dst / "last.pt") or wrote
        if _adopted_file(src):  # its weights are a checkpoint file in the repository already (a shipped one)
            return wrote
        wrote |= self._keep_weights(final, dst / WEIGHTS)
        if (dst / "last.pt").exists():
            (dst / "last.pt").unlink()  # finished: nothing to resume
            wrote = True
        return wrote

    @staticmethod
    def _keep_weights(final: Path, dst: Path) -> bool:
        from multipark.benchmark.provenance import weights_digest
        from multipark.training.export import export_weights

        if dst.exists() and weights_digest(dst) == weights_digest(final):
            return False
        dst.parent.mkdir(parents=True, exist_ok=True)
        export_weights(final, dst)  # what `multipark train --export` writes: no optimizer state
        return True

    def keep_output(self, path: Path) -> bool:
        """Store one score, timing or figure-plans file of the output folder (a path under it); whether it was
        written."""
        rel = Path(path).relative_to(self.layout.root)
        if rel.parts[0] not in OUTPUT_DIRS:
            raise ValueError(f"{path} is not a score, timing or figure file of {self.layout.root}")
        return _copy(Path(path), self.root / rel)


def report(lines: list[str]) -> None:
    for line in lines:
        sys.stdout.write(line + "\n")
