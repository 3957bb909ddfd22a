"""The benchmark's test sets: the fixed suites (generated when missing) and the DLP scenes (when present)."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from multipark.benchmark.spec import BenchmarkSpec
from multipark.dataset.splits import SUITE_DIFFICULTIES, suite_path, write_test_suites
from multipark.io.scene_io import read_scenes
from multipark.scenes.model import Scene

DLP = "dlp"


@dataclass(frozen=True)
class EvalSet:
    """One test set as the benchmark uses it."""

    name: str  # normal, complex, extreme or dlp
    file: Path
    scenes: list[Scene]  # the scenes used (the first ones of the file)
    total: int  # scenes in the file


def suite_files_missing(spec: BenchmarkSpec) -> bool:
    return not all(suite_path(spec.suites.dir, d).exists() for d in SUITE_DIFFICULTIES)


def load_eval_sets(spec: BenchmarkSpec) -> tuple[dict[str, EvalSet], list[str]]:
    """The test sets by name (suites first, then ``dlp``), and notes for the report.

    Writes the fixed suites into ``spec.suites.dir`` first when any is missing.

    Raises:
        InputError: a suite or the DLP file cannot be read.
    """
    notes: list[str] = []
    if suite_files_missing(spec):
        sys.stdout.write(f"benchmark: writing the test suites ({spec.suites.count} scenes per difficulty) "
                         f"to {spec.suites.dir}\n")
        write_test_suites(spec.suites.dir, spec.suites.count)
    sets = {}
    for d in SUITE_DIFFICULTIES:
        sets[d] = _subset(d, suite_path(spec.suites.dir, d), spec.suites.scenes, notes)
    dlp = Path(spec.dlp.file)
    if dlp.exists():
        sets[DLP] = _subset(DLP, dlp, spec.dlp.scenes, notes)
    else:
        notes.append(f"DLP scenes skipped: {dlp} is absent.")
    return sets, notes


def _subset(name: str, file: Path, first: int | None, notes: list[str]) -> EvalSet:
    scenes = read_scenes(file, require_scenes=True)
    used = scenes if first is None else scenes[:first]
    if first is not None and len(scenes) < first:
        notes.append(f"{file} holds {len(scenes)} scenes, fewer than the {first} the spec asks for; all are used.")
    return EvalSet(name=name, file=file, scenes=used, total=len(scenes))
