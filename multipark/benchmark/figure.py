"""The figure of Table I: the same scenes (one per test set) planned by each of its methods."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from multipark.benchmark.eval_sets import EvalSet
from multipark.benchmark.layout import Layout
from multipark.benchmark.provenance import sources
from multipark.benchmark.runner import plan_settings, plans_fresh
from multipark.benchmark.runs import Run
from multipark.benchmark.spec import EXPERT, BenchmarkSpec
from multipark.io.atomic import read_json, read_json_record, write_json_atomic
from multipark.io.plan_io import plan_from_dict
from multipark.plan import Plan


def figure_plans(layout: Layout) -> Path:
    """The figure's plans, kept with their sources, so it can be redrawn where the plan files are gone."""
    return layout.figure().with_name("plans.json")


def _entry(layout: Layout, spec: BenchmarkSpec, run: str, es: EvalSet, plan: Plan) -> dict:
    shown = replace(plan, candidates=[], extra={})  # the selected path: what the figure shows
    return {"scene_id": plan.scene_id, "sources": sources(layout, run, es.file), "settings": plan_settings(spec, run),
            "plan": shown.to_dict()}


def keep_figure_plan(layout: Layout, spec: BenchmarkSpec, run: str, es: EvalSet, plans: list[Plan]) -> None:
    """Keep the plan of the figure's scene of ``es`` among ``plans`` (just made from the current sources) in
    :func:`figure_plans`, so the figure can show it once the plan file is gone."""
    index = spec.figure.index
    if index >= len(es.scenes):
        return
    plan = next((p for p in plans if p.scene_id == es.scenes[index].id), None)
    if plan is None:
        return
    path = figure_plans(layout)
    kept = (read_json_record(path) or {}) if path.exists() else {}
    entry = _entry(layout, spec, run, es, plan)
    if kept.get(f"{run}/{es.name}") != entry:
        kept[f"{run}/{es.name}"] = entry
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(path, kept)


def _plan_of(layout: Layout, spec: BenchmarkSpec, run: str, es: EvalSet, scene_id: str, kept: dict) -> Plan | None:
    """The up-to-date plan of ``run`` for one scene of ``es`` (``None`` when there is none yet), its selected path
    only: from the plan file when it is up to date (and then also kept in ``kept``), else from ``kept`` when that
    entry was made from the current sources with the spec's settings."""
    key = f"{run}/{es.name}"
    if plans_fresh(layout, spec, run, es):
        for p in read_json(layout.plans(run, es.name))["plans"]:
            if p["scene_id"] == scene_id:
                entry = _entry(layout, spec, run, es, plan_from_dict(p))
                kept[key] = entry
                return plan_from_dict(entry["plan"])
        return None
    entry = kept.get(key)
    if (isinstance(entry, dict) and entry.get("scene_id") == scene_id and entry.get("settings") == plan_settings(spec, run)
            and entry.get("sources") is not None and entry.get("sources") == sources(layout, run, es.file)):
        return plan_from_dict(entry["plan"])
    return None


def _outcome(layout: Layout, run: str, es: EvalSet, scene_id: str) -> str:
    """``success`` / ``failure`` from the scene's metrics row, or ``""`` when not scored."""
    path = layout.metrics(run, es.name)
    if not path.exists():
        return ""
    for row in read_json(path)["scenes"]:
        if row["scene_id"] == scene_id:
            return "success" if row["success"] else "failure"
    return ""


def draw_methods(layout: Layout, spec: BenchmarkSpec, runs: dict[str, Run], sets: dict[str, EvalSet]) -> Path | None:
    """Write ``OUT/figures/methods.png``: a row per method (Table I's rows), a column per test set.

    The scene drawn is ``spec.figure.index`` of each set, with each method's selected path (its
    candidates are left out, so the kept plans stay small). A method without an up-to-date plan is
    drawn as the bare scene, titled "pending". The picture is redrawn only when what it shows
    changed (its cells are kept beside it in ``methods.json``), and the plans it draws are kept in
    ``plans.json`` (:func:`figure_plans`), so that it can be drawn again from the results kept in
    the repository, without the plan files. Returns the path, or ``None`` when no test set holds
    that scene.
    """
    index, rows = spec.figure.index, spec.tables["I"].rows
    columns = [(es, es.scenes[index]) for es in sets.values() if index < len(es.scenes)]
    if not columns:
        return None
    scenes, plans, titles, cells = [], [], [], []
    kept_path = figure_plans(layout)
    kept = (read_json_record(kept_path) or {}) if kept_path.exists() else {}
    before = json.dumps(kept, sort_keys=True)
    for label, name in rows.items():
        folder = name if name == EXPERT else runs[name].name
        for es, scene in columns:
            plan = _plan_of(layout, spec, folder, es, scene.id, kept)
            state = "pending" if plan is None else _outcome(layout, folder, es, scene.id)
            scenes.append(scene)
            plans.append(plan)
            titles.append(f"{label} · {es.name}" + (f" · {state}" if state else ""))
            stamp = sources(layout, folder, es.file) if plan is not None else None
            cells.append([label, folder, es.name, scene.id, stamp, state])
    if json.dumps(kept, sort_keys=True) != before:
        kept_path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(kept_path, kept)
    path = layout.figure()
    record = path.with_suffix(".json")
    if path.exists() and record.exists() and read_json(record) == {"cells": cells}:
        return path
    from multipark.viz.scene_plot import save_scene_grid_png  # matplotlib: imported only to draw

    path.parent.mkdir(parents=True, exist_ok=True)
    save_scene_grid_png(path, scenes, plans, cols=len(columns), titles=titles, dpi=80)
    write_json_atomic(record, {"cells": cells})
    return path
