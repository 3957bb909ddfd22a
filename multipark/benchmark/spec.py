"""The benchmark spec (``multipark/configs/benchmark_cpu.yaml``): budget, test data, runs and tables.

A run is a name, a packaged (or any) training config as its base, and field overrides with
dotted keys (``model.use_occ: false``); ``from_run`` may name a finished run folder of the same
effective config, taken instead of training it again (:mod:`multipark.benchmark.adopt`), and
``init_from_run`` another run whose trained weights start this one (trained first). A table lists its rows as ``label: run name``; the
reserved run name ``expert`` is the privileged expert planner (Table I's reference row).
The optional ``closed_loop`` section names the runs whose planners also drive the simulated car
(Table I's closed-loop columns); absent or with no runs, nothing is driven.
Every field is checked when the file is read: a bad one is refused with an
:class:`~multipark.io.errors.InputError` naming the file and the field.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, fields
from pathlib import Path

import yaml

from multipark.io.config_check import check_types, yaml_error_text
from multipark.io.errors import InputError

TABLE_IDS = ("I", "Ic", "II", "III", "IV", "V")  # Ic: Table I with camera input (runs in camera mode)
COMPARISON_TABLES = ("I", "Ic")  # Table I's layout: the expert row allowed, closed-loop columns
EXPERT = "expert"  # reserved run name: the expert planner, never trained
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass
class Budget:
    """The common training budget: every run takes the same number of optimizer steps."""

    stage1_steps: int = 1000  # teacher-forcing steps of every run
    stage2_steps: int = 100  # argmax-finetuning steps of the runs whose method has a stage 2
    stage2_methods: tuple[str, ...] = ("multipark", "goalstatus", "onlyreg", "parkingmlp")  # methods with a stage 2
    equal_steps: bool = True  # a run without a stage 2 trains stage1_steps + stage2_steps steps of stage 1

    def __post_init__(self) -> None:
        self.stage2_methods = tuple(self.stage2_methods)
        if self.stage1_steps < 0 or self.stage2_steps < 0 or self.stage1_steps + self.stage2_steps == 0:
            raise ValueError("stage1_steps and stage2_steps must be >= 0 and not both 0")


@dataclass
class SuiteSpec:
    """The fixed test suites (``multipark suites``), generated into ``dir`` when missing."""

    dir: str = "runs/suites"  # folder of test-{normal,complex,extreme}.json
    count: int = 200  # scenes per difficulty written when the suites are missing
    scenes: int | None = None  # use the first this many scenes per difficulty (null: all)

    def __post_init__(self) -> None:
        if self.count < 1 or (self.scenes is not None and self.scenes < 1):
            raise ValueError("count and scenes must be >= 1")


@dataclass
class DLPSpec:
    """The real Dragon Lake Parking scenes; skipped, with a note, when the file is absent."""

    file: str = "../shared/data/dlp_dev.json"  # scene file (relative to the working directory)
    scenes: int | None = None  # first this many scenes (null: all)

    def __post_init__(self) -> None:
        if self.scenes is not None and self.scenes < 1:
            raise ValueError("scenes must be >= 1 (or null)")


@dataclass
class PlannerSpec:
    """How the learned planners plan the test scenes (as ``multipark plan``)."""

    top_k: int = 15  # first-segment branches per gear (2·top_k candidates per scene): the rollout's default
    selection: str | None = None  # LearnedPlanner's candidate selection (null: the planner's default)
    # the candidates: "rollout" (the paper's; every method has it) or "beam" / "auto" (multipark.planner.beam)
    decoding: str = "rollout"

    def __post_init__(self) -> None:
        from multipark.planner.learned import DECODINGS

        if self.top_k < 1:
            raise ValueError("top_k must be >= 1")
        if self.decoding not in DECODINGS:
            raise ValueError(f"decoding must be one of {DECODINGS}")


@dataclass
class ExpertSpec:
    """The expert planner's settings (as ``multipark expert``)."""

    max_expansions: int = 6000  # search budget per scene (node expansions): reproducible plans
    time_limit: float = 30.0  # safety cap in seconds per scene (reported in a plan when it fires)
    workers: int = 2  # processes

    def __post_init__(self) -> None:
        if not self.time_limit > 0 or self.workers < 1 or not self.max_expansions > 0:
            raise ValueError("time_limit and max_expansions must be positive and workers >= 1")


@dataclass
class TimingSpec:
    """Table II: inference time, batch 1, one thread."""

    scenes: int = 20  # timed scenes per difficulty (the first ones of each suite)
    warmup: int = 3  # untimed plans per model before timing

    def __post_init__(self) -> None:
        if self.scenes < 1 or self.warmup < 0:
            raise ValueError("scenes must be >= 1 and warmup >= 0")


@dataclass
class FigureSpec:
    """The figure of Table I's methods on the same scenes."""

    index: int = 0  # which scene of each test set is drawn

    def __post_init__(self) -> None:
        if self.index < 0:
            raise ValueError("index must be >= 0")


@dataclass
class ClosedLoopSpec:
    """Table I's closed-loop columns: runs whose planners drive the simulated car on the fixed suites.

    Each listed run's planner, built as for its plans, drives with
    :class:`~multipark.sim.closed_loop.ClosedLoopDriver` (as ``multipark drive``); see
    :mod:`multipark.benchmark.closed_loop`. No runs (or no section): no driving, no columns.
    """

    runs: tuple[str, ...] = ()  # spec run names to drive ("expert": the expert planner); empty: off
    scenes: int | None = 100  # the first this many scenes of each fixed suite (null: all the open loop uses)
    workers: int = 2  # scenes driven in parallel (processes, one torch thread each)
    replan: bool = True  # replan at gear shifts, after drifting, after stopping short (false: the first plan only)

    def __post_init__(self) -> None:
        self.runs = tuple(self.runs)
        if self.scenes is not None and self.scenes < 1:
            raise ValueError("scenes must be >= 1 (or null)")
        if self.workers < 1:
            raise ValueError("workers must be >= 1")

    @property
    def enabled(self) -> bool:
        """Whether any run is driven."""
        return bool(self.runs)


@dataclass
class RunSpec:
    """One training run: a base config and the fields it overrides."""

    base: str  # training YAML or packaged config name (multipark_cpu)
    overrides: dict = field(default_factory=dict)  # dotted keys -> values, applied after the budget
    # a finished run folder, or a checkpoint, trained from this very effective config (the shipped checkpoint,
    # multipark/assets/multipark_default.pt, is the final weights of `multipark train --config multipark_cpu`;
    # relative to the working directory, as every path of the spec): taken instead of training it again
    from_run: str | None = None
    # another run of this spec whose trained weights start this one (a warm start: the training config's
    # init_from set to that run's final.pt; a camera-mode run from its method's raster run); trained first
    init_from_run: str | None = None

    def __post_init__(self) -> None:
        if self.from_run is not None and not str(self.from_run).strip():
            raise ValueError("from_run: expected a run folder, got an empty string")
        if self.from_run is not None and self.init_from_run is not None:
            raise ValueError("from_run and init_from_run together: a finished folder taken as it is was not started "
                             "from this spec's run; name one of them")


@dataclass
class TableSpec:
    """One table: rows as ``label -> run name``."""

    rows: dict[str, str]
    reference: str | None = None  # Table II: the row label the ratios are relative to
    # Tables I and Ic: row label -> the paper's success rate (its Table I), so that the report sets our
    # ordering of the methods beside the paper's
    paper_succ: dict = field(default_factory=dict)


@dataclass
class BenchmarkSpec:
    """The whole benchmark."""

    path: str  # the file it was read from
    budget: Budget
    seed: int  # training seed of every run (model init, batch order, noise)
    common: dict  # overrides applied to every run before its own
    suites: SuiteSpec
    dlp: DLPSpec
    planner: PlannerSpec
    expert: ExpertSpec
    timing: TimingSpec
    figure: FigureSpec
    runs: dict[str, RunSpec]
    tables: dict[str, TableSpec]
    closed_loop: ClosedLoopSpec = field(default_factory=ClosedLoopSpec)
    # a hand-written Markdown file on where and why the tables differ from the paper's, included in results.md
    # (relative to the working directory; multipark/benchmark/discussion.py); None: no such section
    discussion: str | None = None
    # a folder, kept in the repository, holding what each finished run and score was (the weights, the logs, the
    # per-scene scores, the timing), restored into OUT by the next call on any machine
    # (multipark/benchmark/store.py); None: none
    store: str | None = None


_SECTIONS = {"budget": Budget, "suites": SuiteSpec, "dlp": DLPSpec, "planner": PlannerSpec, "expert": ExpertSpec,
             "timing": TimingSpec, "figure": FigureSpec}
_TOP = set(_SECTIONS) | {"seed", "common", "runs", "tables", "closed_loop", "discussion", "store"}


def _build(cls, values, where: str):
    """``cls(**values)`` with every refusal naming the field ``where[.key]``."""
    if not isinstance(values, dict):
        raise InputError(f"expected a mapping, got {type(values).__name__}", field=where)
    known = {f.name for f in fields(cls)}
    for key in values:
        if key not in known:
            raise InputError(f"unknown field (known: {', '.join(sorted(known))})", field=f"{where}.{key}")
    check_types(cls, values, where)
    try:
        return cls(**values)
    except TypeError as e:  # a required field is missing
        raise InputError(" ".join(str(e).split()), field=where) from None
    except ValueError as e:
        raise InputError(" ".join(str(e).split()), field=where) from None


def _check_name(name, where: str) -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        raise InputError(f"expected a run name of letters, digits, '_', '.' and '-', got {name!r}", field=where)
    return name


def _runs(values) -> dict[str, RunSpec]:
    if not isinstance(values, dict) or not values:
        raise InputError("expected a mapping of run names to {base, overrides}", field="runs")
    out = {}
    for name, run in values.items():
        _check_name(name, "runs")
        if name == EXPERT:
            raise InputError(f"{EXPERT!r} is reserved for the expert planner", field=f"runs.{name}")
        spec = _build(RunSpec, run, f"runs.{name}")
        for key in spec.overrides:
            if not isinstance(key, str) or not key:
                raise InputError(f"expected a dotted field name, got {key!r}", field=f"runs.{name}.overrides")
        out[name] = spec
    for name, spec in out.items():
        seen, at = [name], spec.init_from_run
        while at is not None:
            where = f"runs.{name}.init_from_run"
            if at not in out:
                raise InputError(f"unknown run {at!r}", field=where)
            if at in seen:
                raise InputError(f"runs that start from each other: {' -> '.join([*seen, at])}", field=where)
            seen.append(at)
            at = out[at].init_from_run
    return out


def _tables(values, runs: dict[str, RunSpec]) -> dict[str, TableSpec]:
    if not isinstance(values, dict) or not values:
        raise InputError("expected a mapping of table ids (I ... V) to {rows}", field="tables")
    out = {}
    for tid, table in values.items():
        tid = str(tid)
        if tid not in TABLE_IDS:
            raise InputError(f"unknown table (known: {', '.join(TABLE_IDS)})", field=f"tables.{tid}")
        spec = _build(TableSpec, table, f"tables.{tid}")
        if not spec.rows:
            raise InputError("a table needs at least one row", field=f"tables.{tid}.rows")
        for label, run in spec.rows.items():
            _check_name(run, f"tables.{tid}.rows.{label}")
            if run not in runs and not (run == EXPERT and tid in COMPARISON_TABLES):
                raise InputError(f"unknown run {run!r}" + (" (the expert is a row of Tables I and Ic only)"
                                                          if run == EXPERT else ""),
                                 field=f"tables.{tid}.rows.{label}")
        for label, value in spec.paper_succ.items():
            where = f"tables.{tid}.paper_succ.{label}"
            if tid not in COMPARISON_TABLES:
                raise InputError("the paper's success rates are compared in Tables I and Ic only", field=where)
            if label not in spec.rows:
                raise InputError(f"{label!r} is not a row label of this table", field=where)
            if spec.rows[label] == EXPERT:
                raise InputError("the expert is the reference row, not a method of the paper", field=where)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
                raise InputError(f"expected a success rate in [0, 1], got {value!r}", field=where)
        if spec.reference is not None and spec.reference not in spec.rows:
            raise InputError(f"{spec.reference!r} is not a row label of this table", field=f"tables.{tid}.reference")
        out[tid] = spec
    return out


def _closed_loop(values, runs: dict[str, RunSpec], tables: dict[str, TableSpec]) -> ClosedLoopSpec:
    """The ``closed_loop`` section, its runs checked against the spec's (``expert`` allowed)."""
    where = "closed_loop"
    for key in ("scenes", "workers"):  # ranges named by their field (the dataclass would name the section)
        v = values.get(key) if isinstance(values, dict) else None
        if isinstance(v, int) and not isinstance(v, bool) and v < 1:
            raise InputError(f"must be >= 1, got {v}", field=f"{where}.{key}")
    spec = _build(ClosedLoopSpec, values, where)
    seen: set[str] = set()
    for i, name in enumerate(spec.runs):
        field_name = f"{where}.runs[{i}]"
        _check_name(name, field_name)
        if name != EXPERT and name not in runs:
            raise InputError(f"unknown run {name!r} (known: {', '.join([EXPERT, *runs])})", field=field_name)
        if name in seen:
            raise InputError(f"run {name!r} is listed twice", field=field_name)
        seen.add(name)
    if spec.runs and not any(t in tables for t in COMPARISON_TABLES):
        raise InputError("the closed-loop columns are Table I's (and Ic's): the spec needs a Table I or Ic",
                         field=f"{where}.runs")
    return spec


def load_spec(path: str | Path) -> BenchmarkSpec:
    """Read and check a benchmark YAML.

    Raises:
        InputError: missing or malformed file, or a bad field (the message names the file and the field).
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("no such benchmark spec", file=str(path)) from None
    except IsADirectoryError:
        raise InputError("is a directory, expected a YAML file", file=str(path)) from None
    except yaml.YAMLError as e:
        raise InputError(yaml_error_text(e), file=str(path)) from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read: {e}", file=str(path)) from None
    if not isinstance(data, dict):
        raise InputError("expected a mapping at the top level", file=str(path))
    try:
        for key in data:
            if key not in _TOP:
                raise InputError(f"unknown field (known: {', '.join(sorted(_TOP))})", field=str(key))
        seed = data.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise InputError(f"expected a whole number >= 0, got {seed!r}", field="seed")
        common = data.get("common") or {}
        if not isinstance(common, dict):
            raise InputError("expected a mapping of dotted fields to values", field="common")
        sections = {name: _build(cls, data.get(name) or {}, name) for name, cls in _SECTIONS.items()}
        runs = _runs(data.get("runs"))
        tables = _tables(data.get("tables"), runs)
        closed_loop = _closed_loop(data.get("closed_loop") or {}, runs, tables)
        discussion = data.get("discussion")
        if discussion is not None and (not isinstance(discussion, str) or not discussion.strip()):
            raise InputError(f"expected the path of a Markdown file, got {discussion!r}", field="discussion")
        store = data.get("store")
        if store is not None and (not isinstance(store, str) or not store.strip()):
            raise InputError(f"expected the path of a folder, got {store!r}", field="store")
    except InputError as e:
        raise e.located(file=str(path)) from None
    return BenchmarkSpec(path=str(path), seed=seed, common=common, runs=runs, tables=tables, closed_loop=closed_loop,
                         discussion=discussion, store=store, **sections)
