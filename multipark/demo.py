"""The embedded default, end to end: generated scenes planned by the expert and the shipped checkpoint, scored, drawn."""

from __future__ import annotations

import os
import sys
from pathlib import Path

DIFFICULTIES = ("normal", "complex", "extreme")
SLOT_TYPES = ("perpendicular", "parallel", "angled")
PERCEPTION_SCENE = 0  # the scene of camera-perception.png (normal, perpendicular)


def run_demo(out: str | os.PathLike, seed: int = 0, progress: bool = True) -> list[Path]:
    """Nine scenes (three difficulties × three slot types) from ``seed``, planned by the expert and by the
    shipped MultiPark checkpoint; writes ``scenes.json``, ``plans-NAME.json`` and ``plans-NAME.png`` into
    ``out``, prints each planner's metrics table and returns the pictures.

    Where the shipped camera-mode checkpoint (:data:`multipark.planner.factory.CAMERA_CHECKPOINT`)
    is installed, the scenes are also planned from camera images alone (rendered with a look from ``seed``)
    (``plans-multipark-camera.*``), and ``camera-perception.png`` shows one scene's images, IPM,
    predicted vs true OCC and PSD and its plan; without it, one line says so.

    Raises:
        InputError: ``out`` cannot be created, or the shipped checkpoint is missing.
    """
    from multipark.expert.planner import ExpertPlanner
    from multipark.io.errors import InputError
    from multipark.io.plan_io import write_plans
    from multipark.io.scene_io import write_scenes
    from multipark.metrics.evaluate import evaluate
    from multipark.metrics.report import format_table
    from multipark.plan import PlanFile
    from multipark.planner.factory import CAMERA_CHECKPOINT, learned_planner
    from multipark.planner.learned import DEFAULT_CHECKPOINT, LearnedPlanner
    from multipark.planner.run import plan_scenes
    from multipark.scenes.generator import generate_scenes
    from multipark.viz.scene_plot import save_scene_grid_png

    if not DEFAULT_CHECKPOINT.exists():
        raise InputError("the shipped checkpoint is missing: reinstall multipark", file=str(DEFAULT_CHECKPOINT))
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create the output folder: {e.strerror}", file=str(out)) from None
    scenes = [generate_scenes(d, t, 1, seed)[0] for d in DIFFICULTIES for t in SLOT_TYPES]
    write_scenes(out / "scenes.json", scenes)
    pictures = []
    planners = [ExpertPlanner(), LearnedPlanner(DEFAULT_CHECKPOINT)]
    if CAMERA_CHECKPOINT.exists():
        planners.append(learned_planner(CAMERA_CHECKPOINT, camera_seed=seed))  # sensor + camera planner
    else:
        sys.stdout.write(f"camera mode skipped: no shipped camera checkpoint ({CAMERA_CHECKPOINT})\n")
    for planner in planners:
        plans = plan_scenes(planner, scenes, progress=progress)
        pf = PlanFile(planner=planner.name, plans=plans)
        write_plans(out / f"plans-{planner.name}.json", pf)
        sys.stdout.write(format_table(evaluate(scenes, pf, progress=False)) + "\n")
        png = out / f"plans-{planner.name}.png"
        save_scene_grid_png(png, scenes, plans, titles=[f"{planner.name}: {s.id}" for s in scenes])
        sys.stdout.write(f"wrote {png}\n")
        pictures.append(png)
        if hasattr(planner, "sensor"):  # camera mode: one scene's perception beside its plan
            from multipark.camera.perception_figure import save_camera_perception_png

            png = out / "camera-perception.png"
            save_camera_perception_png(png, scenes[PERCEPTION_SCENE], planner, plans[PERCEPTION_SCENE])
            sys.stdout.write(f"wrote {png} ({scenes[PERCEPTION_SCENE].id}: camera images, IPM, predicted vs true "
                             "OCC and PSD, plan)\n")
            pictures.append(png)
    return pictures
