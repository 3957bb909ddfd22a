"""Moving obstacles ("movers", scene v2, DESIGN §2): pedestrians and cars on timed trajectories.

A :class:`Mover` is a rectangle of ``size = [length, width]`` whose centre and heading follow
``trajectory`` rows ``[t, x, y, yaw]`` (s from the start of the drive, world frame), linearly
interpolated between rows (the heading along the shorter arc), and absent before its first and
after its last time.

:func:`add_movers` puts movers where they cross the ego's likely path, which :func:`likely_path`
stands in for by two segments: from the centre of the ego's start footprint to the middle of the
target slot's entrance, and the line the ego's centre takes in
front of the slot while it manoeuvres (along the aisle, ±6 m). Each mover passes a crossing point
``P`` on one of them at a time ``t_c`` drawn in ``arrival`` (5–15 s: the ego, at about 1 m/s, is near
there then), on a straight line at a constant speed:

- a pedestrian (1.0–1.6 m/s, about 5 km/h, 0.5 m × 0.5 m) walks across the first segment (±30° off
  its normal), along the aisle across the first segment (±10°), or across the aisle in front of the
  slot (±30°), one of the three at random;
- a car (1.5–4.0 m/s, at most 15 km/h, about 4.5 m × 1.8 m) drives along the aisle (±3°), across
  the first segment or down the lane of the second one. Where no car fits (half of the ``tries`` failed), the remaining draws are pedestrians.

The trajectory around ``P`` is cut where the mover's rectangle would touch a static obstacle, the
ego's start footprint grown by ``clearance`` or the scene's bounds: the mover appears from behind
an obstacle and disappears into one, and never overlaps any of these. A mover may walk away from
the ego's start (appear beside it), but a draw that would walk up to it, and so end its trajectory
next to where the ego manoeuvres, is redrawn. A draw whose clear run up to
``P`` is shorter than ``min_run`` is redrawn. A mover already on its way at the drive's start
(``t_c`` minus its run time < 0) begins at time 0 where it is then. Trajectories have three rows:
the first appearance, ``P`` at ``t_c``, and the last.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import shapely

from multipark.geometry.se2 import wrap_angle

if TYPE_CHECKING:
    from multipark.scenes.model import Scene

MOVER_KINDS = ("pedestrian", "car")
MIN_TIME_STEP = 1e-3  # [s] successive trajectory times differ by at least this (files round to 1e-5)

PEDESTRIAN_SPEED = (1.0, 1.6)  # [m/s] about 5 km/h
PEDESTRIAN_SIZE = (0.5, 0.5)  # [m] length, width
CAR_SPEED = (1.5, 4.0)  # [m/s] at most 15 km/h = 4.17 m/s
CAR_SIZE = (4.5, 1.8)  # [m] length, width (±5 % drawn)


@dataclass
class Mover:
    """A moving obstacle: a rectangle on a timed trajectory of its centre."""

    kind: str  # one of MOVER_KINDS
    size: np.ndarray  # (2,) [length, width] [m], both > 0
    trajectory: np.ndarray  # (T, 4) rows [t, x, y, yaw] of the centre, T >= 2, t strictly increasing [s, m, m, rad]

    def __post_init__(self):
        self.size = np.asarray(self.size, dtype=float).reshape(-1)
        self.trajectory = np.asarray(self.trajectory, dtype=float)
        if self.kind not in MOVER_KINDS:
            raise ValueError(f"unknown mover kind {self.kind!r}, expected one of {', '.join(MOVER_KINDS)}")
        if self.size.shape != (2,) or not np.all(np.isfinite(self.size)) or np.any(self.size <= 0):
            raise ValueError(f"a mover's size is [length, width], both positive, got {self.size.tolist()}")
        tr = self.trajectory
        if tr.ndim != 2 or tr.shape[1] != 4 or len(tr) < 2:
            raise ValueError(f"a mover's trajectory is (T >= 2, 4) rows [t, x, y, yaw], got shape {tr.shape}")
        if not np.all(np.isfinite(tr)):
            raise ValueError("a mover's trajectory holds a non-finite number")
        if np.any(np.diff(tr[:, 0]) < MIN_TIME_STEP):
            raise ValueError(f"a mover's times must increase by at least {MIN_TIME_STEP:g} s from row to row")
        self._t = tr[:, 0].copy()
        yaw = tr[:, 3]
        self._yaw = yaw[0] + np.concatenate([[0.0], np.cumsum(wrap_angle(np.diff(yaw)))])  # shorter arcs

    @property
    def start_time(self) -> float:
        """First time the mover is present [s]."""
        return float(self._t[0])

    @property
    def end_time(self) -> float:
        """Last time the mover is present [s]."""
        return float(self._t[-1])

    def poses_at(self, times) -> tuple[np.ndarray, np.ndarray]:
        """Centre poses at ``times`` ``(...)``: ``(..., 3)`` ``[x, y, yaw]`` (yaw wrapped) and a ``(...)``
        bool mask of presence; absent rows are NaN."""
        t = np.asarray(times, dtype=float)
        present = (t >= self._t[0]) & (t <= self._t[-1])
        tr = self.trajectory
        out = np.stack([np.interp(t, self._t, tr[:, 1]), np.interp(t, self._t, tr[:, 2]),
                        wrap_angle(np.interp(t, self._t, self._yaw))], axis=-1)
        out[~present] = np.nan
        return out, present

    def pose_at(self, t: float) -> np.ndarray | None:
        """The centre pose ``(3,)`` ``[x, y, yaw]`` at time ``t``, or None when absent."""
        pose, present = self.poses_at(float(t))
        return pose if bool(present) else None

    def polygons_at(self, times, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Rectangles at ``times`` ``(...)``, grown by ``margin`` on every side: ``(..., 4, 2)`` corners
        (counter-clockwise; NaN where absent) and the ``(...)`` presence mask."""
        pose, present = self.poses_at(times)
        return rectangles(pose, self.size[0] + 2.0 * margin, self.size[1] + 2.0 * margin), present

    def polygon_at(self, t: float) -> np.ndarray | None:
        """The ``(4, 2)`` rectangle corners (world frame, counter-clockwise) at time ``t``, or None when absent."""
        poly, present = self.polygons_at(float(t))
        return poly if bool(present) else None

    def speed_at(self, t: float) -> float | None:
        """Speed of the centre [m/s] at time ``t`` (that of the trajectory interval holding ``t``; at a row's
        time, the interval that starts there, the last one at the end), or None when absent."""
        t = float(t)
        if not self._t[0] <= t <= self._t[-1]:
            return None
        i = min(int(np.searchsorted(self._t, t, side="right")) - 1, len(self._t) - 2)
        d = self.trajectory[i + 1, 1:3] - self.trajectory[i, 1:3]
        return float(math.hypot(d[0], d[1]) / (self._t[i + 1] - self._t[i]))

    def to_dict(self) -> dict:
        """The scene-JSON v2 ``movers`` entry."""
        return {"kind": self.kind, "size": _r(self.size), "trajectory": _r(self.trajectory)}


def rectangles(centres: np.ndarray, length, width) -> np.ndarray:
    """Rectangles of ``length × width`` about centre poses ``(..., 3)``: ``(..., 4, 2)`` corners,
    counter-clockwise from rear-right (length along the yaw)."""
    c = np.asarray(centres, dtype=float)
    hl, hw = 0.5 * np.asarray(length, dtype=float), 0.5 * np.asarray(width, dtype=float)
    body = np.stack([np.stack([-hl, -hw], -1), np.stack([hl, -hw], -1), np.stack([hl, hw], -1),
                     np.stack([-hl, hw], -1)], -2)  # (..., 4, 2) or (4, 2)
    co, si = np.cos(c[..., 2])[..., None], np.sin(c[..., 2])[..., None]
    x = c[..., None, 0] + co * body[..., 0] - si * body[..., 1]
    y = c[..., None, 1] + si * body[..., 0] + co * body[..., 1]
    return np.stack([x, y], axis=-1)


def _r(a, nd: int = 5) -> list:
    return np.round(np.asarray(a, dtype=float), nd).tolist()


# ---------------------------------------------------------------------------------------- generator
def likely_path(scene: Scene, reach: float = 6.0) -> np.ndarray:
    """Two segments that stand for the ego's likely path.

    Segment 0 runs from the start footprint's centre ``a`` to the middle ``b`` of the target slot's
    entrance: the edge from corner 2 to corner 3 in a generated scene (the generator's convention),
    else the edge nearest to ``a``. Segment 1 is the line the ego's centre takes in front of
    the slot while it manoeuvres: parallel to the entrance (the aisle's direction), half the ego's
    width plus 0.5 m into the aisle from it, ``reach`` on either side of ``b``.

    Returns:
        ``(2, 2, 2)``: segment, end, ``[x, y]`` [m].
    """
    v = scene.vehicle
    x, y, yaw = (float(q) for q in scene.start)
    a = np.array([x + v.center_offset * math.cos(yaw), y + v.center_offset * math.sin(yaw)])
    corners = np.asarray(scene.target.corners, dtype=float)
    nxt = np.roll(corners, -1, axis=0)
    mids = 0.5 * (corners + nxt)
    if scene.difficulty != "real" and len(corners) == 4:
        k = 2  # generated slots: corners 2, 3 are the entrance edge (multipark.scenes.generator)
    else:
        k = int(np.argmin(np.hypot(*(mids - a).T)))
    b = mids[k]
    edge = nxt[k] - corners[k]
    aisle = edge / max(float(np.hypot(*edge)), 1e-9)
    into = np.array([-aisle[1], aisle[0]])
    centroid = corners.mean(axis=0)
    if np.dot(into, b - centroid) < 0:  # away from the slot
        into = -into
    c = b + into * (0.5 * v.width + 0.5)
    return np.array([[a, b], [c - reach * aisle, c + reach * aisle]])


def add_movers(scene: Scene, rng: np.random.Generator, count: int = 1, *, car_share: float = 0.25,
               arrival: tuple[float, float] = (5.0, 15.0), walk: tuple[float, float] = (6.0, 12.0),
               drive: tuple[float, float] = (15.0, 25.0), clearance: float = 1.0, min_run: float = 3.0,
               tries: int = 200) -> Scene:
    """A copy of ``scene`` with ``count`` more movers that cross the ego's likely path (module docstring).

    Args:
        scene: the scene (not modified).
        rng: the random generator; the same state gives the same movers.
        count: movers to add, >= 0.
        car_share: probability that a mover is a car (else a pedestrian).
        arrival: ``(earliest, latest)`` time at the crossing point [s].
        walk: ``(shortest, longest)`` pedestrian path on each side of the crossing point, before cutting [m].
        drive: the same for cars [m].
        clearance: growth of the ego's start footprint that movers keep off [m].
        min_run: shortest clear path before the crossing point [m] (else the draw is redrawn).
        tries: draws per mover before giving up.

    Returns:
        The scene with ``scene.movers`` followed by the new movers.

    Raises:
        ValueError: a negative count, or no valid mover in ``tries`` draws (a scene with no room to cross).
    """
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
        raise ValueError(f"count must be a non-negative integer, got {count!r}")
    lines = likely_path(scene)
    obstacles = shapely.union_all([shapely.make_valid(shapely.Polygon(o.polygon)) for o in scene.obstacles])
    ego = shapely.Polygon(scene.vehicle.footprint(scene.start)).buffer(clearance, join_style="mitre")
    blockers = (obstacles, ego)
    for b in blockers:
        shapely.prepare(b)
    bounds = np.asarray(scene.bounds, dtype=float)
    movers: list[Mover] = []
    for _ in range(int(count)):
        for attempt in range(tries):
            share = car_share if attempt < tries // 2 else 0.0
            m = _draw(rng, lines, blockers, bounds, share, arrival, walk, drive, min_run)
            if m is not None:
                movers.append(m)
                break
        else:
            raise ValueError(f"scene {scene.id!r}: no room for a mover crossing its likely path in {tries} draws")
    return dataclasses.replace(scene, movers=list(scene.movers) + movers)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.hypot(*v)), 1e-9)


def _draw(rng: np.random.Generator, lines: np.ndarray, blockers: tuple, bounds: np.ndarray, car_share: float,
          arrival: tuple[float, float], walk: tuple[float, float], drive: tuple[float, float],
          min_run: float) -> Mover | None:
    """One candidate mover, or None when its crossing point or its run up to it is not clear."""
    car = bool(rng.random() < car_share)
    (a, b), (c0, c1) = lines
    aisle = _unit(c1 - c0)
    sign = 1.0 if rng.random() < 0.5 else -1.0
    if car:  # along the aisle, across segment 0 or down the lane in front of the slot (segment 1)
        size = np.array(CAR_SIZE) * rng.uniform(0.95, 1.05, 2)
        speed = rng.uniform(*CAR_SPEED)
        p = a + rng.uniform(0.3, 1.0) * (b - a) if rng.random() < 0.5 else c0 + rng.uniform(0.0, 1.0) * (c1 - c0)
        heading, dev = sign * aisle, rng.uniform(-0.05, 0.05)
        before, after = rng.uniform(*drive, 2)
    else:
        size = np.array(PEDESTRIAN_SIZE, dtype=float)
        speed = rng.uniform(*PEDESTRIAN_SPEED)
        way = int(rng.integers(0, 3))
        if way == 0:  # across segment 0
            p = a + rng.uniform(0.3, 1.0) * (b - a)
            d0 = _unit(b - a)
            heading, dev = sign * np.array([-d0[1], d0[0]]), rng.uniform(-np.pi / 6, np.pi / 6)
        elif way == 1:  # along the aisle, across segment 0
            p = a + rng.uniform(0.3, 1.0) * (b - a)
            heading, dev = sign * aisle, rng.uniform(-np.pi / 18, np.pi / 18)
        else:  # across the aisle, in front of the slot (segment 1)
            p = c0 + rng.uniform(0.0, 1.0) * (c1 - c0)
            heading, dev = sign * np.array([-aisle[1], aisle[0]]), rng.uniform(-np.pi / 6, np.pi / 6)
        before, after = rng.uniform(*walk, 2)
    yaw = math.atan2(heading[1], heading[0]) + dev
    d = np.array([math.cos(yaw), math.sin(yaw)])
    t_c = rng.uniform(*arrival)
    back, _ = _clear_run(p, -d, yaw, size, before, blockers, bounds)
    ahead, at_ego = _clear_run(p, d, yaw, size, after, blockers, bounds)
    if back is None or ahead is None or back < min_run or ahead < 0.5 * size[0] or at_ego:
        return None  # not clear, too short, or it would walk up to the ego's start and wait there
    t_a = t_c - back / speed
    if t_a < 0.0:  # already on its way when the drive starts: begin there
        back, t_a = t_c * speed, 0.0
    rows = [[t_a, *(p - back * d), yaw], [t_c, p[0], p[1], yaw], [t_c + ahead / speed, *(p + ahead * d), yaw]]
    return Mover(kind="car" if car else "pedestrian", size=size, trajectory=np.array(rows))


def _clear_run(p: np.ndarray, d: np.ndarray, yaw: float, size: np.ndarray, longest: float, blockers: tuple,
               bounds: np.ndarray, step: float = 0.25) -> tuple[float | None, bool]:
    """How far from ``p`` along ``d`` the rectangle stays off the ``(obstacles, ego start)`` blockers and
    inside ``bounds`` (at most ``longest``, in multiples of ``step``; None when it is not clear at ``p``
    itself), and whether the ego's start is what cuts it."""
    s = np.arange(0.0, longest + 1e-9, step)
    centres = np.concatenate([p[None] + s[:, None] * d[None], np.full((len(s), 1), yaw)], axis=1)
    corners = rectangles(centres, size[0], size[1])  # (n, 4, 2)
    rect = shapely.polygons(corners)
    ok = np.all((corners >= bounds[:2]) & (corners <= bounds[2:]), axis=(1, 2))
    ok &= ~shapely.intersects(rect, blockers[0])
    ego = shapely.intersects(rect, blockers[1])
    bad = np.flatnonzero(~ok | ego)
    if len(bad) and bad[0] == 0:
        return None, bool(ego[0])
    if not len(bad):
        return float(s[-1]), False
    return float(s[bad[0] - 1]), bool(ego[bad[0]])
