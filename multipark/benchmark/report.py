"""``results.md``: the command, the machine, the data, the seeds, the budget, the tables, the closed loop (when
the spec drives runs), the hand-written discussion against the paper (when the spec names one) and the figure."""

from __future__ import annotations

import csv
import os
import platform
from dataclasses import dataclass, field
from pathlib import Path

import torch

from multipark.benchmark.adopt import adopted_source
from multipark.benchmark.discussion import discussion_section
from multipark.benchmark.eval_sets import EvalSet
from multipark.benchmark.layout import Layout
from multipark.benchmark.runs import Run
from multipark.benchmark.spec import BenchmarkSpec
from multipark.benchmark.tables import Table
from multipark.dataset.splits import TEST_SEED, VAL_SEED
from multipark.io.errors import InputError
from multipark.training.stage1_share import shared_stage1_step, stage1_source


def shown_path(path: str | Path) -> str:
    """A path as the report shows it: a packaged file as ``multipark/...``, else relative to the working
    directory where it lies below it."""
    import multipark

    p = Path(path).resolve()
    for base, prefix in ((Path(multipark.__file__).resolve().parent, "multipark/"), (Path.cwd().resolve(), "")):
        try:
            return prefix + str(p.relative_to(base))
        except ValueError:
            continue
    return str(path)


def cpu_model() -> str:
    """The CPU model name from ``/proc/cpuinfo`` (else what ``platform`` knows)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_facts(train_threads: list[int], plan_threads: int) -> list[str]:
    """CPU, cores, software, and the torch threads of this call."""
    train = ", ".join(str(t) if t else "torch's default" for t in sorted(set(train_threads))) or "–"
    return [f"CPU: {cpu_model()}, {os.cpu_count()} logical cores",
            f"torch {torch.__version__}, Python {platform.python_version()}, {platform.platform()}",
            f"torch threads: training {train}, planning {plan_threads}, Table II timing 1"]


def training_seconds(run_dir: Path) -> float | None:
    """Seconds of optimizer steps logged in ``train.csv`` (each row's ``sec_per_step`` times its steps), the
    steps another run took for this one (a shared stage 1: :func:`shared_stage1_step`) left out."""
    path = run_dir / "train.csv"
    if not path.exists():
        return None
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    prev = shared_stage1_step(run_dir)
    total = 0.0
    for r in rows:
        step = int(float(r["step"]))
        if step > prev:
            total += float(r["sec_per_step"]) * (step - prev)
            prev = step
    return total


def last_logged_step(run_dir: Path) -> int:
    """The last step in ``train.csv`` (0 when none)."""
    path = run_dir / "train.csv"
    if not path.exists():
        return 0
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    return int(float(rows[-1]["step"])) if rows else 0


@dataclass
class DataFacts:
    """Dataset statistics, read once per call for every dataset that is complete."""

    _cache: dict[str, dict] = field(default_factory=dict)

    def stats(self, root: str) -> dict | None:
        from multipark.dataset.stats import dataset_stats

        if root in self._cache:
            return self._cache[root]
        try:
            s = dataset_stats(root)
        except InputError:
            return None
        s["seed"] = _dataset_seed(root)
        if s["shards"] == s["of_shards"]:
            self._cache[root] = s
        return s


def _dataset_seed(root: str) -> int | None:
    from multipark.dataset.shards import read_manifest

    try:
        return read_manifest(root).seed
    except InputError:
        return None


def _data_lines(runs: list[Run], facts: DataFacts) -> list[str]:
    lines = []
    train_roots = [folder for r in runs for folder, _ in r.config.data.train_sources]  # train_dir and extra_train
    for label, roots in (("training", train_roots), ("validation", [r.config.data.val_dir for r in runs])):
        for root in dict.fromkeys(roots):
            if label == "validation" and all(r.config.data.val_scenes == 0 for r in runs
                                             if r.config.data.val_dir == root):
                continue
            s = facts.stats(root)
            if s is None:
                lines.append(f"- {label} data `{root}`: not built yet")
                continue
            part = "" if s["shards"] == s["of_shards"] else f" ({s['shards']} of {s['of_shards']} shards so far)"
            lines.append(f"- {label} data `{root}`{part}: {s['scenes']} scenes (seed {s['seed']}), {s['solved']} "
                         f"solved by the expert, {s['dropped']} dropped; {s['samples']} samples (full "
                         f"{s['kinds']['full']}, gear-shift starts {s['kinds']['shift']}, along-path starts "
                         f"{s['kinds']['along']})")
    return lines


def _budget_lines(spec: BenchmarkSpec, runs: list[Run], layout: Layout) -> list[str]:
    b = spec.budget
    lines = [f"Every run trains {b.stage1_steps} teacher-forcing steps, then {b.stage2_steps} argmax-finetuning steps "
             f"if its method has a stage 2 ({', '.join(b.stage2_methods)})"
             + (f"; a run without a stage 2 trains {b.stage1_steps + b.stage2_steps} steps of stage 1, so every run "
                "takes the same number of optimizer steps" if b.equal_steps else "")
             + ". A run whose overrides set its step counts (the camera runs of Table Ic, at the camera "
             "checkpoint's budget) takes those"
             + ". Overrides in the spec come before the budget only where they set a step count. A run that "
             "differs from another in stage-2 settings only starts its stage 2 from that run's stage-1 state "
             "(the same steps; `multipark/training/stage1_share.py`); its `training (min)` counts its own steps. A run "
             "whose spec names `from_run` is that finished folder (or checkpoint: the shipped ones) where it was "
             "trained from the same effective config (`multipark/benchmark/adopt.py`); its minutes are that run's "
             "log's (a checkpoint has none: its model card gives them). `batch`: the global batch (data-"
             "parallel processes x batch per process).", "",
             "| run | also | method | base config | overrides | stage 1 | stage 2 | batch | status | training (min) |",
             "|---|---|---|---|---|---:|---:|---:|---|---:|"]
    for r in runs:
        c = r.config
        folder = layout.run_dir(r.name)
        if layout.checkpoint(r.name).exists():
            status = "done"
        else:
            step = last_logged_step(folder)
            status = f"step {step} of {c.total_steps}" if step else "not started"
        sec = training_seconds(folder)
        shared = stage1_source(folder)
        if shared is not None:
            status += f" (stage 1 from `{shared.get('run') or 'another run'}`)"
        if r.init_from_run:
            status += f" (started from `{r.init_from_run}`'s weights)"
        adopted = adopted_source(folder)
        if adopted is not None:
            status += f" (the finished run `{adopted}`, not trained again)"
        batch = f"{c.batch_size * c.processes} ({c.processes} x {c.batch_size})" if c.processes > 1 else str(c.batch_size)
        over = ", ".join(f"`{k}: {v}`" for k, v in r.overrides.items()) or "–"
        lines.append(f"| `{r.name}` | {', '.join(f'`{n}`' for n in r.names[1:]) or '–'} | {r.method} | `{r.base}` | "
                     f"{over} | {c.stage1_steps} | {c.stage2_steps} | {batch} | {status} | "
                     f"{'–' if sec is None else f'{sec / 60:.1f}'} |")
    return lines


def render(*, command: str, spec: BenchmarkSpec, runs: list[Run], layout: Layout, sets: dict[str, EvalSet],
           notes: list[str], tables: dict[str, Table], figure: str | None, facts: DataFacts,
           threads: int | None, closed_loop: list[str] | None = None) -> str:
    """The Markdown of ``results.md``; ``figure`` is the picture's link relative to the file (``None``: pending);
    ``closed_loop`` the lines of the closed-loop section (``None``: no closed loop, no section)."""
    lines = ["# Benchmark results: the paper's Tables I–V on our data", "",
             "Written by `multipark benchmark`; regenerate it, never edit it by hand.", "",
             "## Command", "", "```bash", command, "```", "",
             f"Spec: `{shown_path(spec.path)}`. Output folder: `{layout.root}`.", "",
             "## Machine", ""]
    lines += [f"- {x}" for x in machine_facts([threads or r.config.num_threads for r in runs], threads or 1)]
    lines += ["", "## Data", ""] + _data_lines(runs, facts)
    for es in sets.values():
        lines.append(f"- test set `{es.name}`: `{es.file}`, the first {len(es.scenes)} of {es.total} scenes")
    lines += [f"- {n}" for n in notes]
    lines += ["", "## Seeds", "",
              f"- training seed {spec.seed} for every run (model init, batch order, perception noise, dropout)",
              f"- training dataset: the seed of its recipe (above); validation scenes seed {VAL_SEED}; "
              f"fixed test suites seed {TEST_SEED} (never trained on)",
              "", "## Budget", ""] + _budget_lines(spec, runs, layout)
    p = spec.planner
    decoding = (f"the paper's rollout, top_k {p.top_k} (up to {2 * p.top_k} candidates per scene for the "
                "segment-query methods with a score head; OnlyReg and the token and GRU decoders one path, "
                "ParkingMLP its n_paths)" if p.decoding == "rollout"
                else f"{p.decoding} decoding, top_k {p.top_k} ({2 * p.top_k} first-segment branches per scene)")
    lines += ["", f"Planning: the learned planners with {decoding}, "
                  f"candidate selection {p.selection or 'as the planner defaults'}, each method on what it was "
                  "shown (the OCC raster it reads; without OCC input, its own OCC head); the expert with "
                  f"{spec.expert.max_expansions} search expansions per scene (a {spec.expert.time_limit:g} s cap)."]
    lines += ["", "## Tables", ""]
    for t in tables.values():
        if t.complete:
            lines += [t.markdown("###").rstrip(), ""]
        elif any(any(c != "–" for c in row[1:]) for b in t.blocks for row in b.rows):
            # partly done: the finished rows as they stand ("–" where a run is missing)
            lines += [t.markdown("###").rstrip(), "", f"Pending (\"–\" cells); missing: {', '.join(t.missing)}.", ""]
        else:
            lines += [f"### Table {t.id}: {t.title}", "", f"Pending; missing: {', '.join(t.missing)}.", ""]
    lines += closed_loop or []
    lines += discussion_section(spec.discussion, tables)
    lines += ["## Figure", ""]
    shown = [es.scenes[spec.figure.index].id for es in sets.values() if spec.figure.index < len(es.scenes)]
    if figure:
        lines += [f"Scene {spec.figure.index} of each test set ({', '.join(f'`{i}`' for i in shown)}) planned by "
                  "every method of Table I, a row per method: selected path thick, candidates thin; forward blue, "
                  "backward red; the start footprint black, the target slot green.", "", f"![methods]({figure})", ""]
    else:
        lines += ["Pending.", ""]
    return "\n".join(lines)
