"""One benchmark call, top to bottom: which runs the tables need, then train, plan, score, time, write.

Each run is trained and then planned and scored before the next starts, and the tables and
``results.md`` are rewritten after each, so a long benchmark shows its results as they come
and a killed one resumes where it stopped (see :mod:`multipark.benchmark.runner`). The runs of
the spec's ``closed_loop`` section are also driven in closed loop right after their plans
(:mod:`multipark.benchmark.closed_loop`), for Table I's closed-loop columns.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from multipark.benchmark.closed_loop import ClosedLoopStore, driven_folders
from multipark.benchmark.closed_loop_report import closed_loop_section
from multipark.benchmark.eval_sets import EvalSet, load_eval_sets
from multipark.benchmark.figure import draw_methods, figure_plans
from multipark.benchmark.layout import Layout
from multipark.benchmark.report import DataFacts, render
from multipark.benchmark.runner import Runner
from multipark.benchmark.runs import Run, check_run_folder, resolve_runs
from multipark.benchmark.spec import COMPARISON_TABLES, EXPERT, TABLE_IDS, BenchmarkSpec
from multipark.benchmark.store import Store, report
from multipark.benchmark.tables import MetricStore, Table, build_tables
from multipark.benchmark.timing import measure, timing_fresh
from multipark.dataset.splits import SUITE_DIFFICULTIES
from multipark.io.atomic import read_json, write_bytes_atomic
from multipark.io.errors import InputError


@dataclass(frozen=True)
class Options:
    """What one call does."""

    out: Path  # output folder
    command: str  # the command line, for results.md
    tables: tuple[str, ...] | None = None  # tables to make (None: every table of the spec)
    runs: tuple[str, ...] | None = None  # spec run names to work on (None: every run the tables need)
    train: bool = True  # train runs that are not done
    evaluate: bool = True  # plan, score, time and write the outputs (False: --train-only)
    threads: int | None = None  # torch threads for training and planning
    docs: Path | None = None  # also write results.md here (the figure beside it)
    progress: bool = True
    closed_loop: bool = True  # drive the spec's closed_loop runs (False: --no-closed-loop, as without the section)
    store_only: bool = False  # only store what OUT holds, unfinished runs' last checkpoints too (--store-only)


def check_options(spec: BenchmarkSpec, runs: dict[str, Run], options: Options) -> tuple[list[str], list[Run], bool]:
    """The tables, the runs (owners, spec order) and whether the expert is needed.

    Raises:
        InputError: an unknown table or run name.
    """
    tables = list(options.tables) if options.tables else list(spec.tables)
    for t in tables:
        if t not in TABLE_IDS:
            raise InputError(f"--tables: unknown table {t!r} (known: {', '.join(TABLE_IDS)})")
        if t not in spec.tables:
            raise InputError(f"table {t} is not in the spec (it has {', '.join(spec.tables)})", file=spec.path)
    wanted = [name for t in tables for name in spec.tables[t].rows.values()]
    if closed_loop_on(spec, options) and any(t in tables for t in COMPARISON_TABLES):  # Table I's (Ic's) columns
        wanted += list(spec.closed_loop.runs)
    if options.runs is not None:
        known = [EXPERT, *runs]
        for name in options.runs:
            if name not in known:
                raise InputError(f"--runs: unknown run {name!r} (known: {', '.join(known)})")
        wanted = [n for n in wanted if n in options.runs]
    owners = list(dict.fromkeys(runs[n] for n in wanted if n != EXPERT))
    return tables, owners, EXPERT in wanted


def closed_loop_on(spec: BenchmarkSpec, options: Options) -> bool:
    """Whether this call has a closed loop: the spec lists runs to drive and ``--no-closed-loop`` was not given."""
    return options.closed_loop and spec.closed_loop.enabled


def driven_runs(spec: BenchmarkSpec, runs: dict[str, Run], options: Options, tables: list[str]) -> set[str]:
    """The run folders (and ``expert``) this call drives: the spec's closed-loop runs when Table I is made, those
    of ``--runs`` only when it is given."""
    if not closed_loop_on(spec, options) or not any(t in tables for t in COMPARISON_TABLES):
        return set()
    names = [n for n in spec.closed_loop.runs if options.runs is None or n in options.runs]
    return {EXPERT if n == EXPERT else runs[n].name for n in names}


class Benchmark:
    """The state of one call: spec, resolved runs, output folder, test sets."""

    def __init__(self, spec: BenchmarkSpec, options: Options):
        self.spec = spec
        self.options = options
        self.runs = resolve_runs(spec)
        self.tables, self.todo, self.expert = check_options(spec, self.runs, options)
        self.closed_loop = closed_loop_on(spec, options)
        self.drive = driven_runs(spec, self.runs, options, self.tables)
        self.layout = Layout(Path(options.out))
        self.runner = Runner(spec, self.layout, threads=options.threads, progress=options.progress)
        self.sets: dict[str, EvalSet] = {}
        self.notes: list[str] = []
        self.facts = DataFacts()
        self.store = Store(spec.store, self.layout) if spec.store else None
        if self.store is not None:  # what earlier calls, on any machine, finished
            report(self.store.restore(self.all_runs()))
        for run in self.all_runs():  # before any work: no table may show a run trained from another config
            check_run_folder(run, self.layout.run_dir(run.name))

    def all_runs(self) -> list[Run]:
        """Every run the spec's tables name (owners, spec order), then those only driven, for the report."""
        names = [n for t in self.spec.tables.values() for n in t.rows.values()]
        if self.closed_loop:
            names += list(self.spec.closed_loop.runs)
        names = [n for n in names if n != EXPERT]
        i = 0
        while i < len(names):  # and the runs whose weights start them (init_from_run), trained first
            donor = self.spec.runs[names[i]].init_from_run
            if donor is not None and donor not in names:
                names.append(donor)
            i += 1
        return list(dict.fromkeys(self.runs[n] for n in names))

    def run(self) -> dict[str, Table]:
        """Do the call's work; returns every table of the spec as it stands (none with ``evaluate=False``)."""
        o = self.options
        self.keep_runs(unfinished=o.store_only)  # runs an earlier call finished (or killed before it stored them)
        if o.evaluate or o.store_only:
            self.sets, self.notes = load_eval_sets(self.spec)
            if self.store is not None:
                report(self.store.restore_outputs(self._current_sources))
        if o.store_only:
            self.keep_outputs()
            return {}
        if o.evaluate:
            if self.expert:
                self.runner.evaluate_expert(self.sets)
                if EXPERT in self.drive:
                    self.runner.drive(EXPERT, self.sets)
        tables: dict[str, Table] = {}
        for i, run in enumerate(self.todo, 1):
            also = f" (also {', '.join(run.names[1:])})" if len(run.names) > 1 else ""
            sys.stdout.write(f"benchmark: [{i}/{len(self.todo)}] {run.name}{also}: {run.method}, "
                             f"{run.config.stage1_steps} + {run.config.stage2_steps} steps\n")
            if o.train:
                self.runner.train(run, others=self.all_runs())
                self.keep_runs()
            if o.evaluate and self.layout.checkpoint(run.name).exists():
                self.runner.evaluate_run(run, self.sets)
                if run.name in self.drive:
                    self.runner.drive(run.name, self.sets)
                tables = self.write_outputs(figure=False)
                self.keep_outputs()
            elif o.evaluate:
                sys.stdout.write(f"benchmark: {run.name} is not trained yet; its cells stay pending\n")
        if o.evaluate:
            tables = self.write_outputs(figure=True)
            self.keep_outputs()
        return tables

    # ------------------------------------------------------------------ the store
    def keep_runs(self, unfinished: bool = False) -> None:
        """Store every finished run folder (with its ``stage1.pt`` where another run shares its stage 1), and with
        ``unfinished`` the last checkpoint of every run that is not."""
        if self.store is None:
            return
        from multipark.training.stage1_share import SOURCE_FILE, shares_stage1

        runs = self.all_runs()
        for run in runs:
            # its own stage 1 (not one taken from another run: stored once, with that run) that another run shares
            shared = (not (self.layout.run_dir(run.name) / SOURCE_FILE).exists()
                      and any(o is not run and shares_stage1(run.config, o.config) for o in runs))
            if self.store.keep_run(run, stage1=shared, unfinished=unfinished):
                done = "" if self.layout.checkpoint(run.name).exists() else " (unfinished: its last checkpoint)"
                sys.stdout.write(f"benchmark: {run.name} kept in {self.store.root}{done}\n")

    def _current_sources(self, rel: Path) -> dict | None:
        """The current sources' digests of a stored score file (``metrics/NAME/SET.json`` or
        ``metrics/NAME/drives-SET.json``, relative to the store); ``None`` for other files or unknown sets."""
        from multipark.benchmark.provenance import sources

        parts = rel.parts
        if len(parts) != 3 or parts[0] != "metrics":
            return None
        name = parts[2].removesuffix(".json").removeprefix("drives-")
        es = self.sets.get(name)
        return None if es is None else sources(self.layout, parts[1], es.file)

    def keep_outputs(self) -> None:
        """Store every up-to-date score, the closed-loop scores, the timing and the figure's plans."""
        if self.store is None or not self.sets:
            return
        from multipark.benchmark.closed_loop import drive_metrics_fresh
        from multipark.benchmark.runner import metrics_fresh
        from multipark.benchmark.timing import timing_fresh

        folders = [EXPERT, *(r.name for r in self.all_runs())]
        for folder in folders:
            for es in self.sets.values():
                if metrics_fresh(self.layout, self.spec, folder, es):
                    self.store.keep_output(self.layout.metrics(folder, es.name))
                if (self.closed_loop and es.name in SUITE_DIFFICULTIES
                        and drive_metrics_fresh(self.layout, self.spec, folder, es)):
                    self.store.keep_output(self.layout.drive_metrics(folder, es.name))
        if "II" in self.spec.tables and self.layout.timing().exists():
            if timing_fresh(self.layout.timing(), self.spec, *self._timing_inputs()):
                self.store.keep_output(self.layout.timing())
        plans = figure_plans(self.layout)
        if plans.exists():
            self.store.keep_output(plans)

    # ------------------------------------------------------------------ timing
    def _timing_inputs(self) -> tuple[dict[str, Path], list]:
        """Table II's checkpoints (run folder -> ``final.pt``) and scenes (the first ``timing.scenes`` of each
        fixed suite)."""
        rows = self.spec.tables["II"].rows
        ckpts = {self.runs[n].name: self.layout.checkpoint(self.runs[n].name) for n in rows.values()}
        n = self.spec.timing.scenes
        return ckpts, [s for d in SUITE_DIFFICULTIES for s in self.sets[d].scenes[:n]]

    def timing(self) -> tuple[dict | None, list[str]]:
        """Table II's record (measured now when stale, every model is trained and Table II is asked for), or
        ``None`` and what is missing."""
        if "II" not in self.spec.tables:
            return None, []
        ckpts, scenes = self._timing_inputs()
        missing = [f"{name} (not trained)" for name, p in ckpts.items() if not p.exists()]
        if missing:
            return None, missing
        path = self.layout.timing()
        if not timing_fresh(path, self.spec, ckpts, scenes):
            if "II" not in self.tables:
                return None, ["timing not measured for these checkpoints (run with --tables II)"]
            sys.stdout.write(f"benchmark: timing {len(ckpts)} models on {len(scenes)} scenes (Table II)\n")
            return measure(path, self.spec, ckpts, scenes, self.options.progress), []
        return read_json(path), []

    # ------------------------------------------------------------------ outputs
    def write_outputs(self, figure: bool) -> dict[str, Table]:
        """Every table of the spec (complete ones to files, stale files of pending ones removed), the figure (when
        Table I is asked for), results.md and the docs copy."""
        record, pending = self.timing()
        closed = (ClosedLoopStore(self.spec, self.layout, self.sets, driven_folders(self.spec, self.runs))
                  if self.closed_loop else None)
        tables = build_tables(self.spec, self.runs, self.layout, self.sets, list(self.spec.tables), record, pending,
                              closed)
        section = None if closed is None else closed_loop_section(
            self.spec, self.runs, self.sets, MetricStore(self.spec, self.layout, self.sets), closed)
        for t in tables.values():
            for ext, text in (("md", t.markdown), ("csv", t.csv)):
                path = self.layout.table(t.id, ext)
                if t.complete:
                    path.parent.mkdir(parents=True, exist_ok=True)
                    write_bytes_atomic(path, text().encode("utf-8"))
                else:
                    path.unlink(missing_ok=True)
        fig = self.layout.figure()
        if figure and "I" in self.tables:
            draw_methods(self.layout, self.spec, self.runs, self.sets)
        self._write_results(tables, self.layout.results(), "figures/methods.png" if fig.exists() else None, section)
        if self.options.docs is not None and figure:
            self._write_docs(tables, fig, section)
        return tables

    def _render(self, tables: dict[str, Table], figure: str | None, closed_loop: list[str] | None) -> str:
        return render(command=self.options.command, spec=self.spec, runs=self.all_runs(), layout=self.layout,
                      sets=self.sets, notes=self.notes, tables=tables, figure=figure, facts=self.facts,
                      threads=self.options.threads, closed_loop=closed_loop)

    def _write_results(self, tables: dict[str, Table], path: Path, figure: str | None,
                       closed_loop: list[str] | None) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(path, self._render(tables, figure, closed_loop).encode("utf-8"))

    def _write_docs(self, tables: dict[str, Table], fig: Path, closed_loop: list[str] | None) -> None:
        """``--docs PATH``: results.md there, the figure as ``PATH-without-suffix/methods.png``."""
        docs = self.options.docs
        link = None
        if fig.exists():
            target = docs.with_suffix("") / "methods.png"
            target.parent.mkdir(parents=True, exist_ok=True)
            write_bytes_atomic(target, fig.read_bytes())
            link = f"{target.parent.name}/{target.name}"
        self._write_results(tables, docs, link, closed_loop)
        sys.stdout.write(f"benchmark: wrote {docs}\n")


def run_benchmark(spec: BenchmarkSpec, options: Options) -> dict[str, Table]:
    """Run one benchmark call (see :class:`Options`); returns the tables built."""
    return Benchmark(spec, options).run()

