"""Draw a scene (obstacles, slots, target, start footprint) and optionally a plan on it.

Colours: obstacles grey by kind, slot markings thin white-grey lines, the target slot green,
the start footprint outlined in black; paths drawn forward segments blue, backward segments
red, the selected path thick and the candidates thin and translucent.
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon as MplPolygon

from multipark.io.atomic import check_writable, write_bytes_atomic
from multipark.plan import Path, Plan
from multipark.scenes.model import Scene

_KIND_COLOR = {"car": "#7f8c8d", "pillar": "#2c3e50", "wall": "#34495e", "curb": "#a0522d", "box": "#b9770e"}
_GEAR_COLOR = {1: "#1f77b4", -1: "#d62728"}


def _draw_path(ax, path: Path, *, lw: float, alpha: float, zorder: int) -> None:
    for seg in path.segments:
        p = np.asarray(seg.poses)
        ax.plot(p[:, 0], p[:, 1], color=_GEAR_COLOR.get(seg.gear, "k"), lw=lw, alpha=alpha, zorder=zorder,
                solid_capstyle="round")
    for seg in path.segments[1:]:  # gear shift points
        ax.plot(seg.poses[0][0], seg.poses[0][1], "o", ms=1.6 * lw, color="k", alpha=alpha, zorder=zorder + 1)


def draw_scene(ax, scene: Scene, plan: Plan | None = None, *, title: str | None = None,
               footprints_every: float | None = 2.0) -> None:
    """Draw ``scene`` (and ``plan``) on a matplotlib axes in world coordinates.

    Args:
        ax: matplotlib axes.
        scene: the scene.
        plan: optional plan; its ``path`` is drawn thick, its ``candidates`` thin.
        title: axes title (defaults to the scene id).
        footprints_every: draw the ego footprint every this many metres along the selected path
            (``None`` to skip).
    """
    v = scene.vehicle
    ax.set_facecolor("#f4f4f4")
    x0, y0, x1, y1 = scene.bounds
    ax.add_patch(MplPolygon([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], closed=True, fill=False, ls="--",
                            lw=0.6, ec="#999999"))
    for s in scene.slots:
        ax.add_patch(MplPolygon(s.corners, closed=True, fill=False, ec="#b0b0b0", lw=0.8, zorder=1))
    ax.add_patch(MplPolygon(scene.target.corners, closed=True, fc="#2ecc71", ec="#1e8449", alpha=0.45, lw=1.2,
                            zorder=2))
    for o in scene.obstacles:
        ax.add_patch(MplPolygon(o.polygon, closed=True, fc=_KIND_COLOR.get(o.kind, "#555555"), ec="none",
                                alpha=0.9, zorder=3))
    ax.add_patch(MplPolygon(v.footprint(scene.start), closed=True, fill=False, ec="k", lw=1.4, zorder=6))
    tp = scene.target.pose
    ax.add_patch(MplPolygon(v.footprint(tp), closed=True, fill=False, ec="#1e8449", lw=0.8, ls=":", zorder=4))
    for pose, col in ((scene.start, "k"), (tp, "#1e8449")):
        ax.arrow(pose[0], pose[1], 1.5 * np.cos(pose[2]), 1.5 * np.sin(pose[2]), width=0.08, head_width=0.45,
                 color=col, zorder=7, length_includes_head=True)
    if plan is not None:
        for c in plan.candidates:
            _draw_path(ax, c.path, lw=1.0, alpha=0.35, zorder=5)
        if plan.path is not None:
            _draw_path(ax, plan.path, lw=2.2, alpha=0.95, zorder=8)
            if footprints_every:
                poses = plan.path.poses()
                d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1))])
                marks = np.searchsorted(d, np.arange(0.0, d[-1], footprints_every))
                for i in list(marks) + [len(poses) - 1]:
                    ax.add_patch(MplPolygon(v.footprint(poses[i]), closed=True, fill=False, ec="#555555",
                                            lw=0.4, alpha=0.6, zorder=4))
    ax.set_xlim(x0 - 1, x1 + 1)
    ax.set_ylim(y0 - 1, y1 + 1)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=6)
    label = title if title is not None else scene.id
    if plan is not None and not plan.ok:
        label += f"\nno plan: {plan.error or 'failed'}"
    ax.set_title(label, fontsize=8)


def save_scene_png(path: str | os.PathLike, scene: Scene, plan: Plan | None = None, *, dpi: int = 130) -> None:
    """Write one scene (and plan) as a PNG (atomically)."""
    path = check_writable(path)
    x0, y0, x1, y1 = scene.bounds
    w = 7.0
    h = max(3.0, min(10.0, w * (y1 - y0 + 2) / (x1 - x0 + 2)))
    fig = _figure(w, h)
    draw_scene(fig.subplots(), scene, plan)
    _save(fig, path, dpi)


def save_scene_grid_png(path: str | os.PathLike, scenes: list[Scene], plans: list[Plan | None] | None = None, *,
                        cols: int = 3, titles: list[str] | None = None, dpi: int = 110) -> None:
    """Write several scenes (and plans) as one PNG grid."""
    path = check_writable(path)
    n = len(scenes)
    cols = max(1, min(cols, n))
    rows = (n + cols - 1) // cols
    fig = _figure(4.6 * cols, 3.6 * rows)
    axes = fig.subplots(rows, cols, squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k < n:
            draw_scene(ax, scenes[k], plans[k] if plans else None, title=titles[k] if titles else None)
        else:
            ax.axis("off")
    _save(fig, path, dpi)


def _figure(width: float, height: float) -> Figure:
    """A figure on its own Agg canvas: no pyplot, so matplotlib's backend stays whatever the caller chose."""
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path, dpi: int) -> None:
    """Render in memory, then write atomically (a full disk is an InputError naming the file, nothing half-written)."""
    import io

    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format="png")
    write_bytes_atomic(path, buf.getvalue())
