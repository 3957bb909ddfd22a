"""A picture of a scene beside what the cameras see from its start: ``multipark show --cameras``."""

from __future__ import annotations

import io
import math
import os

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from multipark.bev.config import BEVConfig
from multipark.camera.ipm import build_ipm, stitch
from multipark.camera.renderer import Renderer
from multipark.camera.rig import Rig
from multipark.io.atomic import check_writable, write_bytes_atomic
from multipark.plan import Plan
from multipark.scenes.model import Scene
from multipark.viz.scene_plot import draw_scene


def save_scene_cameras_png(path: str | os.PathLike, scene: Scene, rig: Rig, rng: np.random.Generator,
                           plan: Plan | None = None, *, bev: BEVConfig = BEVConfig(), dpi: int = 120) -> None:
    """Write the scene (and plan) with every camera's image from the scene's start and their IPM
    bird's-eye image (forward up, left left) as one PNG, atomically.

    Args:
        rng: draws the images' look (:meth:`Renderer.render`).
    """
    path = check_writable(path)
    images = Renderer(rig).render(scene, rng)
    top = stitch(images, build_ipm(rig, bev))
    rows = max(2, math.ceil(len(images) / 2))
    fig = Figure(figsize=(13.0, 2.4 * rows + 0.8))
    FigureCanvasAgg(fig)
    gs = fig.add_gridspec(rows, 4, width_ratios=[1.3, 1.6, 1.6, 1.1])
    draw_scene(fig.add_subplot(gs[:, 0]), scene, plan)
    for k, (name, img) in enumerate(images.items()):
        ax = fig.add_subplot(gs[k // 2, 1 + k % 2])
        ax.imshow(img, interpolation="nearest")
        ax.set_title(name, fontsize=8)
        ax.axis("off")
    ax = fig.add_subplot(gs[:, 3])
    ax.imshow(top, interpolation="nearest", extent=(bev.y_max, bev.y_min, bev.x_min, bev.x_max))
    ax.set_title("IPM (ego frame, forward up)", fontsize=8)
    ax.set_xlabel("y [m]", fontsize=7)
    ax.set_ylabel("x [m]", fontsize=7)
    ax.tick_params(labelsize=6)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format="png")
    write_bytes_atomic(path, buf.getvalue())
