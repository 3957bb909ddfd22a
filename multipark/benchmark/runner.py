"""Train, plan and score each benchmark run, skipping whatever is already done.

- Training goes through the training API with ``resume=True`` into ``OUT/runs/NAME``: a killed
  benchmark continues from the run's last checkpoint. A run whose ``final.pt`` exists is done. A run
  of several data-parallel processes (``processes`` > 1, as ``multipark_cpu``'s 2 x 8) is trained by
  them as ``multipark train`` starts them, from its effective config written to
  ``OUT/runs/NAME/benchmark_config.yaml``. A run whose spec names ``from_run`` takes that finished
  folder when it was trained from the same effective config (:mod:`multipark.benchmark.adopt`). A
  run whose spec names ``init_from_run`` starts from that run's ``final.pt`` (``init_from``), which
  is trained first where it is not yet.
  A run that differs from an earlier one in stage-2 fields only (the ablations of Tables III and IV)
  starts its stage 2 from that run's ``stage1.pt`` instead of training the same stage 1 again
  (:mod:`multipark.training.stage1_share`; its folder records the source in ``stage1_source.json``).
- Plans (``OUT/plans/NAME/SET.json``) and scores (``OUT/metrics/NAME/SET.json``) are redone only
  when missing, made from another checkpoint or scene file (the digests each file records:
  :mod:`multipark.benchmark.provenance`), for other scenes or with other planner settings; a set
  whose scores are up to date is not planned again even where its plan file is gone. Every file
  is written atomically.
- Closed loop (:mod:`multipark.benchmark.closed_loop`): the runs of ``closed_loop.runs`` drive
  with the very planner their plans are made with (:meth:`Runner.planner`).
"""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import torch

from multipark.benchmark.eval_sets import EvalSet
from multipark.benchmark.layout import Layout
from multipark.benchmark.provenance import recorded_sources, sources
from multipark.benchmark.runs import Run, check_run_folder, run_folder_record
from multipark.benchmark.spec import EXPERT, BenchmarkSpec
from multipark.io.atomic import check_folder_writable, read_json_record, write_json_atomic
from multipark.io.errors import InputError
from multipark.planner.run import plan_scenes


def plan_settings(spec: BenchmarkSpec, run: str) -> dict:
    """The planner settings a plan file of ``run`` must have been made with (kept in the file)."""
    if run == EXPERT:
        return {"time_limit": spec.expert.time_limit, "max_expansions": spec.expert.max_expansions}
    settings = {"top_k": spec.planner.top_k, "selection": spec.planner.selection}
    if spec.planner.decoding != "rollout":  # plan files of the rollout predate this setting
        settings["decoding"] = spec.planner.decoding
    if run in spec.runs:
        from multipark.benchmark.runs import effective_config
        from multipark.planner.camera_planner import CAMERA_OCC_THRESHOLD
        from multipark.planner.selection import OCC_THRESHOLD

        # a camera planner's OCC threshold; plan files made at the first default (0.5) predate this setting
        if CAMERA_OCC_THRESHOLD != OCC_THRESHOLD and effective_config(spec, run, spec.runs[run]).model.camera_mode:
            settings["occ_threshold"] = CAMERA_OCC_THRESHOLD
    return settings


def _ids(rows) -> list | None:
    try:
        return [r["scene_id"] for r in rows]
    except (TypeError, KeyError):
        return None


def plans_fresh(layout: Layout, spec: BenchmarkSpec, run: str, es: EvalSet) -> bool:
    """The plan file of ``run`` on ``es`` is up to date: made from the current checkpoint and scene file (their
    digests, :mod:`multipark.benchmark.provenance`), for the same scenes, with the spec's planner settings."""
    current = sources(layout, run, es.file)
    obj = read_json_record(layout.plans(run, es.name)) if current is not None else None
    return (obj is not None and recorded_sources(obj) == current and _ids(obj.get("plans")) == [s.id for s in es.scenes]
            and (obj.get("benchmark") or {}).get("settings") == plan_settings(spec, run))


def metrics_fresh(layout: Layout, spec: BenchmarkSpec, run: str, es: EvalSet) -> bool:
    """The metrics file of ``run`` on ``es`` is up to date: it scores plans made from the current checkpoint and
    scene file with the spec's planner settings (its record), for the same scenes. The plan file itself need not
    be there any more (the results kept in the repository hold the scores, not the plans)."""
    current = sources(layout, run, es.file)
    obj = read_json_record(layout.metrics(run, es.name)) if current is not None else None
    return (obj is not None and recorded_sources(obj) == current and _ids(obj.get("scenes")) == [s.id for s in es.scenes]
            and (obj.get("benchmark") or {}).get("settings") == plan_settings(spec, run))


def make_planner(spec: BenchmarkSpec, checkpoint: Path, **changes):
    """The learned planner of a checkpoint with the spec's settings (``selection`` only when the spec names one);
    ``changes`` replace settings (:func:`~multipark.planner.factory.learned_planner` options)."""
    from multipark.planner.factory import learned_planner

    p = spec.planner
    opts = dict(top_k=p.top_k, decoding=p.decoding, **({} if p.selection is None else {"selection": p.selection}))
    return learned_planner(checkpoint, **{**opts, **changes})


class Runner:
    """Does the work of one benchmark call.

    Args:
        spec: the benchmark spec.
        layout: the output folder.
        threads: torch threads for training and planning (``None``: the run config's for training, 1 for planning).
        progress: show progress bars.
    """

    def __init__(self, spec: BenchmarkSpec, layout: Layout, threads: int | None = None, progress: bool = True):
        self.spec = spec
        self.layout = layout
        self.threads = threads
        self.progress = progress
        self._data: dict[str, tuple] = {}  # opened datasets of this call, by their data section and shapes
        self._planner: tuple[str, object] | None = None  # the last planner built: (run, planner)

    # ------------------------------------------------------------------ training
    def train(self, run: Run, others: list[Run] | tuple[Run, ...] = ()) -> Path | None:
        """Train ``run`` to its end (resuming), unless it is done; returns ``final.pt`` (``None`` if unfinished).

        A run not started yet whose stage 1 one of ``others`` shares (and has finished) starts at its stage 2
        from that run's ``stage1.pt`` (:meth:`stage1_donor`)."""
        from multipark.training.resume import check_resume
        from multipark.training.stage1_share import SOURCE_FILE, start_from_stage1
        from multipark.training.train_loop import train

        folder = self.layout.run_dir(run.name)
        check_run_folder(run, folder)
        final = self.layout.checkpoint(run.name)
        if final.exists():
            return final
        config = copy.deepcopy(run.config)
        if run.init_from_run is not None:  # warm-started from another run's weights: that run first
            donor = next((r for r in others if run.init_from_run in r.names), None)
            if donor is None:
                raise InputError(f"run {run.name!r} starts from run {run.init_from_run!r}, which this call does not "
                                 "know", file=self.spec.path, field=f"runs.{run.name}.init_from_run")
            weights = self.layout.checkpoint(donor.name).resolve()  # one spelling of OUT for every resume
            if not weights.exists() and not (folder / "last.pt").exists():  # a resume reads last.pt, not these
                sys.stdout.write(f"benchmark: {run.name} starts from {donor.name}'s weights: training {donor.name} "
                                 "first\n")
                if self.train(donor, others) is None:
                    return None  # the donor paused before its end (stop_at_step): so does this run
            config.init_from = str(weights)
        config.progress = self.progress
        if self.threads:
            config.num_threads = self.threads  # speed only
        check_folder_writable(folder)
        folder.mkdir(parents=True, exist_ok=True)
        write_json_atomic(folder / "benchmark.json", run_folder_record(run), indent=1)
        if run.from_run and not (folder / "last.pt").exists():
            from multipark.benchmark.adopt import adopt_run

            problem = adopt_run(run, run.from_run, folder)
            if problem is None:
                sys.stdout.write(f"benchmark: {run.name} is the finished run {run.from_run} (same effective config)\n")
                return final
            sys.stdout.write(f"benchmark: {run.name} trains itself ({run.config.total_steps} steps), as the finished "
                             f"run it names cannot stand for it: {problem}\n")
        if not (folder / "last.pt").exists():
            (folder / SOURCE_FILE).unlink(missing_ok=True)  # left by a start killed before its last.pt
            source = self.stage1_donor(run, others)
            if source is None:  # a run sharing this stage 1 that a finished folder stands for: taken first
                source = self.adoptable_donor(run, others)
            if source is not None:
                try:
                    step = start_from_stage1(self.layout.run_dir(source.name), config, folder, name=source.name)
                    sys.stdout.write(f"benchmark: {run.name} takes its stage 1 ({step} steps) from {source.name}\n")
                except InputError as e:  # raised before anything is written
                    sys.stdout.write(f"benchmark: {run.name} trains its own stage 1 ({e})\n")
        check_resume(config, folder)
        train_set, val_set = self._datasets(config)
        if len(train_set) < config.batch_size * max(config.processes, 1):
            raise InputError(f"{len(train_set)} training items are fewer than one global batch (batch_size "
                             f"{config.batch_size} x {max(config.processes, 1)} process(es))", file=config.data.train_dir)
        if config.processes > 1:
            self._train_in_processes(config, folder)
        else:
            train(config, train_set, val_set, folder, resume=True)
        return final if final.exists() else None

    def _train_in_processes(self, config, folder: Path) -> None:
        """Train ``config`` into ``folder`` (resuming) in its ``processes`` data-parallel processes, as
        ``multipark train`` does; the datasets exist already (the processes open them)."""
        import yaml

        from multipark.io.atomic import write_bytes_atomic
        from multipark.training.launch import train_processes

        path = folder / "benchmark_config.yaml"
        write_bytes_atomic(path, yaml.safe_dump(config.to_dict(), sort_keys=False).encode())
        train_processes(config.processes, path, folder, resume=True, extend=False, threads=self.threads,
                         config_threads=config.num_threads or 1)

    def stage1_donor(self, run: Run, others) -> Run | None:
        """The first of ``others`` that shares ``run``'s stage 1 and has its ``stage1.pt`` (``None``: none)."""
        from multipark.training.stage1_share import shares_stage1

        for other in others:
            if (other is not run and shares_stage1(other.config, run.config)
                    and (self.layout.run_dir(other.name) / "stage1.pt").exists()):
                return other
        return None

    def adoptable_donor(self, run: Run, others) -> Run | None:
        """The first of ``others`` that shares ``run``'s stage 1 and names a finished folder (``from_run``), taken
        (or, where the folder cannot stand for it, trained) now so that ``run`` starts from its ``stage1.pt``;
        ``None`` when there is none or it did not finish."""
        from multipark.training.stage1_share import shares_stage1

        for other in others:
            if other is not run and other.from_run and shares_stage1(other.config, run.config):
                sys.stdout.write(f"benchmark: {run.name} shares its stage 1 with {other.name}: {other.name} first\n")
                if self.train(other, others) is not None and (self.layout.run_dir(other.name) / "stage1.pt").exists():
                    return other
        return None

    def _datasets(self, config):
        """The run's datasets, built when missing, opened once per call for runs that share them."""
        from multipark.training.datasets import prepare_data

        m = config.model
        key = repr((config.data.to_dict(), m.bev_height, m.bev_width, m.bev_resolution, m.bev_x_max, m.bev_y_max,
                    m.n_segments, m.n_pieces, m.input_mode, m.camera_rig if m.camera_mode else None))
        if key not in self._data:
            self._data[key] = prepare_data(config)
        return self._data[key]

    # ------------------------------------------------------------------ planning and scoring
    def _set_plan_threads(self) -> None:
        torch.set_num_threads(self.threads or 1)

    def planner(self, run: str):
        """The planner of ``run`` (a run folder, or ``expert``) with the spec's settings, as its plans and drives
        are made: the expert with the spec's budget, a learned run's ``final.pt`` via :func:`make_planner`. The
        last one built is kept, so the plans and the drives of a run in one call use the same object."""
        if self._planner is not None and self._planner[0] == run:
            return self._planner[1]
        if run == EXPERT:
            from multipark.expert.planner import ExpertPlanner

            e = self.spec.expert
            planner = ExpertPlanner(time_limit=e.time_limit, max_expansions=e.max_expansions)
        else:
            self._set_plan_threads()
            planner = make_planner(self.spec, self.layout.checkpoint(run))
        self._planner = (run, planner)
        return planner

    def planner_name(self, run: str, planner) -> str:
        """The planner name the plan (and drive) files of ``run`` carry."""
        return EXPERT if run == EXPERT else planner.name

    def evaluate_run(self, run: Run, sets: dict[str, EvalSet]) -> None:
        """Plan (when stale) and score (when stale) ``run``'s checkpoint on every test set."""
        ckpt = self.layout.checkpoint(run.name)
        for es in sets.values():
            if metrics_fresh(self.layout, self.spec, run.name, es):
                continue
            if not plans_fresh(self.layout, self.spec, run.name, es):
                planner = self.planner(run.name)
                plans = plan_scenes(planner, es.scenes, progress=self.progress, desc=f"plan {run.name}/{es.name}")
                self._write_plans(run.name, es, self.planner_name(run.name, planner), plans,
                                  {"checkpoint": str(ckpt)})
            self._score(run.name, es)

    def evaluate_expert(self, sets: dict[str, EvalSet]) -> None:
        """Plan (when stale) and score (when stale) the expert on every test set."""
        for es in sets.values():
            if metrics_fresh(self.layout, self.spec, EXPERT, es):
                continue
            if not plans_fresh(self.layout, self.spec, EXPERT, es):
                sys.stdout.write(f"benchmark: expert on {es.name} ({len(es.scenes)} scenes)\n")
                plans = plan_scenes(self.planner(EXPERT), es.scenes, workers=self.spec.expert.workers,
                                    progress=self.progress, desc=f"expert/{es.name}")
                self._write_plans(EXPERT, es, EXPERT, plans, {})
            self._score(EXPERT, es)

    def drive(self, run: str, sets: dict[str, EvalSet]) -> None:
        """Drive (when stale) and score (when stale) ``run`` (a run folder or ``expert``) in closed loop on the
        fixed suites, with the planner of :meth:`planner`."""
        from multipark.benchmark.closed_loop import drive_and_score

        def build():
            planner = self.planner(run)
            return planner, self.planner_name(run, planner)

        drive_and_score(self.layout, self.spec, run, sets, build, progress=self.progress)

    def _write_plans(self, run: str, es: EvalSet, planner: str, plans: list, extra: dict) -> None:
        from multipark.benchmark.figure import keep_figure_plan
        from multipark.io.plan_io import write_plans
        from multipark.plan import PlanFile

        path = self.layout.plans(run, es.name)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_plans(path, PlanFile(planner=planner, plans=plans,
                                   extra={"benchmark": {"run": run, "set": es.name, "scene_file": str(es.file),
                                                        "settings": plan_settings(self.spec, run),
                                                        "sources": sources(self.layout, run, es.file), **extra}}))
        keep_figure_plan(self.layout, self.spec, run, es, plans)  # the figure needs it once the plans are gone

    def _score(self, run: str, es: EvalSet) -> None:
        from multipark.io.plan_io import read_plans
        from multipark.metrics.evaluate import evaluate

        if metrics_fresh(self.layout, self.spec, run, es):
            return
        plans = self.layout.plans(run, es.name)
        try:
            result = evaluate(es.scenes, read_plans(plans), progress=self.progress)
        except InputError as e:
            raise e.located(file=str(plans)) from None
        result["benchmark"] = {"run": run, "set": es.name, "settings": plan_settings(self.spec, run),
                               "sources": sources(self.layout, run, es.file)}  # those of the plans (fresh)
        path = self.layout.metrics(run, es.name)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(path, result, indent=1)
