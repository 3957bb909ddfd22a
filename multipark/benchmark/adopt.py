"""A benchmark run taken from a finished run folder (or checkpoint) of the same effective config, instead of trained again.

The shipped raster checkpoint is a run of ``multipark_cpu`` (``multipark train --config multipark_cpu
--out runs/multipark``) at the very budget, seed and settings of the benchmark's ``multipark`` run.
Training it again would spend the same 80 minutes on the same steps, so the spec's ``from_run``
names that folder (relative to the working directory, as every path of the spec) and the benchmark
takes it: its ``final.pt``, its ``stage1.pt`` (from which the
stage-2 ablations of Tables III and IV start their stage 2) and its logs are copied into
``OUT/runs/NAME``, and ``adopted_from.json`` records where they came from. A folder is taken only
when the config its ``final.pt`` records trains as the run's effective config does
(:func:`~multipark.benchmark.runs.same_config`: equal up to speed fields); otherwise the run
trains as any other, and the reason is printed.

``from_run`` may also name a checkpoint file, e.g. the shipped ``multipark/assets/multipark_default.pt``,
which is that run's exported ``final.pt`` (its weights, config and step, without the optimizer state):
it is copied as the run's ``final.pt``, under the same check. Such a run has no ``stage1.pt``, so
the stage-2 ablations that would start from it train their own stage 1.
"""

from __future__ import annotations

from pathlib import Path

from multipark.io.atomic import copy_file_atomic, write_json_atomic

ADOPTED_FILE = "adopted_from.json"  # written into a run folder taken from another
COPIED = ("config.yaml", "train.csv", "val.csv", "stage1.pt")  # copied when present; final.pt last
FINAL = "final.pt"


def adoption_problem(run, source: str | Path) -> str | None:
    """Why ``source`` cannot stand for the benchmark run ``run`` (``None``: it can).

    Args:
        run: a :class:`~multipark.benchmark.runs.Run`.
        source: a run folder written by ``multipark train``, or a checkpoint file (its ``final.pt``, exported).
    """
    from multipark.benchmark.runs import same_config
    from multipark.training.checkpoint import load_checkpoint

    source = Path(source)
    if source.is_file():
        final = source
    elif not source.is_dir():
        return f"{source} is neither a run folder nor a checkpoint"
    elif not (source / FINAL).is_file():
        return f"{source} holds no {FINAL} (the run is not finished)"
    else:
        final = source / FINAL
    try:
        recorded = load_checkpoint(final)["config"]
    except (OSError, ValueError) as e:
        return f"{final} cannot be read ({' '.join(str(e).split())})"
    if not same_config(recorded, run.config):
        return f"{final} was trained from another config than run {run.name!r}'s effective one"
    return None


def adopted_source(run_dir: str | Path) -> str | None:
    """The folder or checkpoint a benchmark run folder was taken from, or ``None`` (trained itself, or an
    unreadable record)."""
    from multipark.io.atomic import read_json_record

    record = read_json_record(Path(run_dir) / ADOPTED_FILE)
    return str(record["source"]) if record and record.get("source") else None


def discard_adoption(folder: str | Path) -> None:
    """Remove what a copy killed before its ``final.pt`` left in ``folder`` (its record and the files it lists)."""
    folder = Path(folder)
    record = folder / ADOPTED_FILE
    if not record.exists() or (folder / FINAL).exists():
        return
    for name in COPIED:
        (folder / name).unlink(missing_ok=True)
    record.unlink()


def adopt_run(run, source: str | Path, folder: str | Path) -> str | None:
    """Copy the finished run folder (or checkpoint) ``source`` into the benchmark run folder ``folder`` if it stands
    for ``run``.

    The logs and ``stage1.pt`` are copied first, then the record, and ``final.pt`` last, each
    atomically: a copy killed half way leaves a folder without ``final.pt``, which the next call
    copies again, or, where the source no longer stands for the run, cleans (:func:`discard_adoption`)
    before the run trains.

    Returns:
        ``None`` when taken, else why not (nothing is then left of an earlier, unfinished copy).
    """
    problem = adoption_problem(run, source)
    if problem is not None:
        discard_adoption(folder)
        return problem
    source, folder = Path(source), Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if source.is_file():  # a checkpoint: the finished run's weights alone
        write_json_atomic(folder / ADOPTED_FILE, {"source": str(source), "fingerprint": run.fingerprint,
                                                  "copied": [FINAL]}, indent=1)
        copy_file_atomic(source, folder / FINAL)
        return None
    for name in COPIED:
        if (source / name).is_file():
            copy_file_atomic(source / name, folder / name)
    write_json_atomic(folder / ADOPTED_FILE, {"source": str(source), "fingerprint": run.fingerprint,
                                              "copied": [n for n in (*COPIED, FINAL) if (source / n).is_file()]},
                      indent=1)
    copy_file_atomic(source / FINAL, folder / FINAL)
    return None
