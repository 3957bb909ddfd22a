"""An animation of one closed-loop drive: GIF (Pillow), or MP4 where ffmpeg is installed.

Top panel: the scene as :func:`multipark.viz.scene_plot.draw_scene` draws it, the car's footprint
at the frame's time (red while it touches an obstacle or a mover), the executed trace so far,
the plan the car was driving (the latest replan at or before the frame's time: the selected path
thick, its candidates thin, coloured by gear as in scene pictures) and the movers at their poses
(with their whole routes faint). Bottom panel: speed and front-wheel angle over the drive with
replans as dotted lines and a cursor at the frame's time.

Frames are taken every ``1 / fps`` seconds of simulated time (at most ``max_frames`` of them, the
step widened for long drives) and played ``speed`` times faster than the car drove; the figure
lives on its own Agg canvas (no pyplot), like the scene pictures.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path as FilePath

import numpy as np
from matplotlib import animation
from matplotlib.patches import Polygon as MplPolygon
from PIL import Image

from multipark.io.atomic import check_writable, write_bytes_atomic
from multipark.io.drive_io import Drive
from multipark.io.errors import InputError
from multipark.metrics.closed_loop import contacts
from multipark.scenes.model import Scene
from multipark.viz.scene_plot import _draw_path, _figure, draw_scene

FORMATS = (".gif", ".mp4")
MAX_PLAYBACK_FPS = 50.0  # GIF frame times are whole hundredths of a second, and players slow anything faster
_MOVER_COLOR = {"pedestrian": "#e67e22", "car": "#8e44ad"}
_CAR_COLOR, _HIT_COLOR = "#3498db", "#e74c3c"


def check_animation_path(path: str | os.PathLike) -> FilePath:
    """Fail early, before any work, when ``path`` cannot take an animation.

    Raises:
        InputError: not writable (:func:`check_writable`), an extension other than .gif or .mp4,
            or .mp4 without ffmpeg.
    """
    path = check_writable(path)
    ext = path.suffix.lower()
    if ext not in FORMATS:
        raise InputError(f"an animation is written as .gif or .mp4, not {ext or 'a name without extension'!r}",
                         file=str(path))
    if ext == ".mp4" and not animation.writers.is_available("ffmpeg"):
        raise InputError("writing .mp4 needs ffmpeg, which is not installed here; write a .gif instead", file=str(path))
    return path


def frame_times(drive: Drive, fps: float = 4.0, max_frames: int = 480) -> np.ndarray:
    """The simulated times of the frames: every ``1 / fps`` s from the first row, the last row's time last.

    Args:
        drive: the drive (at least one trajectory row).
        fps: frames per second of simulated time.
        max_frames: the most frames; a long drive gets a wider step.

    Returns:
        ``(F,)`` increasing times [s], ``1 <= F <= max_frames``.
    """
    t = drive.times
    t0, t1 = float(t[0]), float(t[-1])
    if t1 <= t0:
        return np.array([t0])
    step = max(1.0 / fps, (t1 - t0) / max(max_frames - 1, 1))
    times = t0 + step * np.arange(int(np.floor((t1 - t0) / step + 1e-9)) + 1)
    if times[-1] < t1 - 1e-9:
        times = np.append(times[: max_frames - 1], t1)
    return times


class _CanvasGifWriter(animation.PillowWriter):
    """A PillowWriter that takes each frame from the canvas as drawn (blitted), not by redrawing the figure.

    Frames are kept as palette images (a third of RGB's memory), ready for the GIF.
    """

    def grab_frame(self, **savefig_kwargs):
        rgb = np.asarray(self.fig.canvas.buffer_rgba())[..., :3]
        self._frames.append(Image.fromarray(rgb).quantize(colors=255, method=Image.Quantize.FASTOCTREE))


class _CanvasFFMpegWriter(animation.FFMpegWriter):
    """An FFMpegWriter that pipes each frame from the canvas as drawn (blitted), not by redrawing the figure."""

    def grab_frame(self, **savefig_kwargs):
        self._proc.stdin.write(bytes(self.fig.canvas.buffer_rgba()))


def save_drive_animation(path: str | os.PathLike, scene: Scene, drive: Drive, *, fps: float = 4.0,
                         speed: float = 2.0, dpi: int = 80, max_frames: int = 480) -> int:
    """Write the animation of ``drive`` on ``scene`` (GIF or MP4 by the extension), atomically.

    Args:
        path: output file, ``.gif`` or ``.mp4``.
        scene: the drive's scene (its movers, if any, are drawn).
        drive: the drive; needs at least one trajectory row.
        fps: frames per second of simulated time (4: a frame every 0.25 s).
        speed: playback speed relative to simulated time (played at most at 50 frames per second).
        dpi: resolution of the frames.
        max_frames: the most frames (:func:`frame_times`).

    Returns:
        The number of frames written.

    Raises:
        InputError: as :func:`check_animation_path`, or the drive has no trajectory.
    """
    path = check_animation_path(path)
    if len(drive.times) == 0:
        raise InputError("the drive has no trajectory to animate", scene=drive.scene_id, field="trajectory")
    times = frame_times(drive, fps, max_frames)
    picture = _DrivePicture(scene, drive, dpi)
    gif = path.suffix.lower() == ".gif"
    playback = min(fps * speed, MAX_PLAYBACK_FPS)
    writer = _CanvasGifWriter(fps=playback) if gif else _CanvasFFMpegWriter(
        fps=playback, codec="h264", extra_args=["-pix_fmt", "yuv420p"])
    with tempfile.TemporaryDirectory(prefix="multipark-anim-") as tmp:
        out = FilePath(tmp) / f"drive{path.suffix.lower()}"
        with writer.saving(picture.fig, str(out), dpi):
            picture.draw_background()  # after the writer's setup, which may round the figure's size
            for t in times:
                picture.draw(float(t))
                writer.grab_frame()
        write_bytes_atomic(path, out.read_bytes())
    return len(times)


class _DrivePicture:
    """The figure of a drive: a static background drawn once, and the artists that move drawn per frame."""

    def __init__(self, scene: Scene, drive: Drive, dpi: int):
        self.scene, self.drive = scene, drive
        self.rows = rows = np.asarray(drive.trajectory, dtype=float).reshape(-1, 7)
        x0, y0, x1, y1 = scene.bounds
        w = 7.0
        h = max(3.0, min(8.0, w * (y1 - y0 + 2) / (x1 - x0 + 2)))
        self.fig = fig = _figure(w, h + 1.9)
        fig.set_dpi(dpi)
        grid = fig.add_gridspec(2, 1, height_ratios=[h, 1.5])
        self.ax = ax = fig.add_subplot(grid[0])
        draw_scene(ax, scene, None, title=f"{scene.id}: {drive.reason}", footprints_every=None)
        t = rows[:, 0]
        self.touching = contacts(scene, rows[:, 1:4], t).touching  # (T,) the car touches something at each row

        self.movers = list(getattr(scene, "movers", None) or [])
        self.mover_patches = []
        for m in self.movers:
            color = _MOVER_COLOR.get(getattr(m, "kind", ""), "#555555")
            route = getattr(m, "trajectory", None)
            if route is not None and len(route):
                route = np.asarray(route, dtype=float)
                ax.plot(route[:, 1], route[:, 2], color=color, lw=0.6, ls=":", alpha=0.6, zorder=4)
            patch = MplPolygon(np.zeros((4, 2)), closed=True, fc=color, ec="k", lw=0.5, alpha=0.9, zorder=9,
                               animated=True)
            ax.add_patch(patch)
            self.mover_patches.append(patch)
        (self.trace,) = ax.plot([], [], color="#111111", lw=1.3, zorder=9, animated=True)
        self.car = MplPolygon(scene.vehicle.footprint(rows[0, 1:4]), closed=True, fc=_CAR_COLOR, ec="k", lw=1.0,
                              alpha=0.55, zorder=10, animated=True)
        ax.add_patch(self.car)
        self.status = ax.text(0.01, 0.99, "", transform=ax.transAxes, ha="left", va="top", fontsize=7, zorder=11,
                              animated=True, bbox={"fc": "white", "ec": "none", "alpha": 0.8, "pad": 1.5})

        axs = fig.add_subplot(grid[1])
        axs.plot(t, rows[:, 4], color="#1f77b4", lw=1.0)
        axs.set_ylabel("speed [m/s]", fontsize=7, color="#1f77b4")
        axs.set_xlabel("t [s]", fontsize=7)
        axs.axhline(0.0, color="#bbbbbb", lw=0.5)
        steer = axs.twinx()
        steer.plot(t, np.degrees(rows[:, 5]), color="#e67e22", lw=1.0)
        steer.set_ylabel("steer [deg]", fontsize=7, color="#e67e22")
        for r in drive.replans:
            axs.axvline(float(r["t"]), color="#7f8c8d", lw=0.6, ls=":")
        for a in (axs, steer):
            a.tick_params(labelsize=6)
        if t[-1] > t[0]:
            axs.set_xlim(t[0], t[-1])
        self.cursor = axs.axvline(t[0], color="k", lw=0.9, animated=True)
        fig.tight_layout()

        self.plan_times = np.array([float(p["t"]) for p in drive.plans])
        self.plan_index: int | None = None
        self.plan_lines: list = []
        self.background = None

    def draw_background(self) -> None:
        """Draw everything that does not move (the artists marked animated are left out) and keep it."""
        canvas = self.fig.canvas
        canvas.draw()
        self.background = canvas.copy_from_bbox(self.fig.bbox)

    def _show_plan(self, t: float) -> None:
        """The lines of the plan the car drove at ``t`` (redrawn only when it changes)."""
        times = self.plan_times
        k = int(np.searchsorted(times, t + 1e-9, side="right")) - 1 if len(times) else -1
        if k == self.plan_index:
            return
        for line in self.plan_lines:
            line.remove()
        before = set(self.ax.lines)
        plan = self.drive.plan_at(float(times[k])) if k >= 0 else None
        if plan is not None:
            for c in plan.candidates:
                _draw_path(self.ax, c.path, lw=0.9, alpha=0.35, zorder=5)
            if plan.path is not None:
                _draw_path(self.ax, plan.path, lw=1.8, alpha=0.75, zorder=8)
        self.plan_index = k
        self.plan_lines = [line for line in self.ax.lines if line not in before]
        for line in self.plan_lines:
            line.set_animated(True)

    def draw(self, t: float) -> None:
        """The frame at simulated time ``t`` on the canvas: the background, then the moving artists."""
        rows = self.rows
        i = max(int(np.searchsorted(rows[:, 0], t + 1e-9, side="right")) - 1, 0)
        self.car.set_xy(self.scene.vehicle.footprint(rows[i, 1:4]))
        self.car.set_facecolor(_HIT_COLOR if self.touching[i] else _CAR_COLOR)
        self.trace.set_data(rows[: i + 1, 1], rows[: i + 1, 2])
        self._show_plan(t)
        shown = []
        for m, patch in zip(self.movers, self.mover_patches):
            poly = m.polygon_at(t)
            if poly is not None:
                patch.set_xy(np.asarray(poly, dtype=float))
                shown.append(patch)
        self.cursor.set_xdata([t, t])
        gear = "D" if rows[i, 6] > 0 else "R"
        self.status.set_text(f"t {t:5.1f} s   v {rows[i, 4]:+.2f} m/s   steer {np.degrees(rows[i, 5]):+5.1f} deg   "
                             f"gear {gear}")
        canvas = self.fig.canvas
        canvas.restore_region(self.background)
        moving = self.plan_lines + shown + [self.trace, self.car, self.status]
        for a in sorted(moving, key=lambda a: a.get_zorder()):
            self.ax.draw_artist(a)
        self.cursor.axes.draw_artist(self.cursor)
