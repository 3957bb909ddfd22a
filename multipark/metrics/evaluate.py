"""The whole evaluation of one plan file against a scene file (DESIGN.md §3)."""

from __future__ import annotations

import sys

from tqdm import tqdm

from multipark.io.errors import InputError
from multipark.metrics.aggregate import aggregate
from multipark.metrics.scene_metrics import score_plan
from multipark.plan import Plan, PlanFile
from multipark.scenes.model import DIFFICULTIES, SLOT_TYPES, Scene


def match_plans(scenes: list[Scene], plan_file: PlanFile) -> dict[str, Plan]:
    """Plans by scene id, checked against the scenes.

    Raises:
        InputError: a plan names a scene the scene file does not hold, or a scene twice
            (naming the plan's scene id and the field ``scene_id``; the caller adds the file).
    """
    known = {s.id for s in scenes}
    by_id: dict[str, Plan] = {}
    for plan in plan_file.plans:
        if plan.scene_id not in known:
            raise InputError("no scene with this id in the scene file", scene=plan.scene_id, field="scene_id")
        if plan.scene_id in by_id:
            raise InputError("duplicate plan for this scene", scene=plan.scene_id, field="scene_id")
        by_id[plan.scene_id] = plan
    return by_id


def _grouped(rows: list[dict], key: str, order: tuple[str, ...]) -> dict[str, dict]:
    """Metric sets of the rows grouped by ``key``, in ``order`` then any other value seen."""
    values = [v for v in order if any(r[key] == v for r in rows)]
    values += sorted({r[key] for r in rows} - set(values))
    return {v: aggregate([r for r in rows if r[key] == v]) for v in values}


def evaluate(scenes: list[Scene], plan_file: PlanFile, progress: bool = True) -> dict:
    """Score every scene and aggregate.

    A scene without a plan counts as not planned (and no success).

    Args:
        scenes: the scene file's scenes.
        plan_file: one planner's plans for (some of) them.
        progress: show a progress bar on a terminal.

    Returns:
        ``{"planner", "overall": M, "by_difficulty": {difficulty: M}, "by_slot_type":
        {slot type: M}, "scenes": [per-scene rows]}`` with only the groups present; JSON-ready
        (no NaN).

    Raises:
        InputError: as :func:`match_plans`.
    """
    plans = match_plans(scenes, plan_file)
    show = progress and sys.stderr.isatty()
    rows = [score_plan(scene, plans.get(scene.id))
            for scene in tqdm(scenes, desc=f"evaluate {plan_file.planner}", unit="scene", disable=not show)]
    return {
        "planner": plan_file.planner,
        "overall": aggregate(rows),
        "by_difficulty": _grouped(rows, "difficulty", DIFFICULTIES),
        "by_slot_type": _grouped(rows, "slot_type", SLOT_TYPES),
        "scenes": rows,
    }
