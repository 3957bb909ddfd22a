"""A scene as a triangle mesh in the ego frame, with a colour and a kind per triangle.

What is built (world polygons moved into the ego frame of the render pose, z up from the floor):

- the floor: one square of ``2 · floor_half_m`` around the ego at z = 0;
- painted markings: every slot outline (and the target's, in a lot with marked slots) as flat
  strips of ``line_width`` metres, a few millimetres above the floor, like the PSD raster's
  outlines (``multipark.bev.raster.draw_outlines``);
- obstacles extruded from their polygons: cars as a body and a narrower glass cabin on top
  (total height drawn from ``car_height``), pillars, walls, curbs and boxes as prisms;
- the ego vehicle's own body (a car at the render pose), unless a camera would sit inside it.

Heights and colours are drawn per object by the caller's generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multipark.bev.raster import PSD_LINE_WIDTH
from multipark.camera.appearance import CAR_PAINTS, Appearance
from multipark.geometry.se2 import to_frame
from multipark.scenes.model import Scene
from multipark.vehicle import Vehicle

# kinds of triangles (``SceneMesh.kind``)
FLOOR, LINE, CAR, GLASS, PILLAR, WALL, CURB, BOX, EGO = range(9)
KIND_NAMES = ("floor", "line", "car", "glass", "pillar", "wall", "curb", "box", "ego")
_OBSTACLE_KIND = {"car": CAR, "pillar": PILLAR, "wall": WALL, "curb": CURB, "box": BOX}


@dataclass(frozen=True)
class GeometryRanges:
    """Sizes of what is built; ranges ``(low, high)`` are drawn per object."""

    car_height: tuple[float, float] = (1.40, 1.60)  # [m]
    car_body_share: float = 0.58  # the body's share of the car's height; the cabin is the rest
    cabin_scale: float = 0.74  # the cabin's outline: the body's, scaled about its centre
    pillar_height: tuple[float, float] = (2.5, 3.2)
    wall_height: tuple[float, float] = (2.2, 3.0)
    curb_height: tuple[float, float] = (0.10, 0.18)
    box_height: tuple[float, float] = (0.5, 1.2)
    line_width: tuple[float, float] = (PSD_LINE_WIDTH - 0.03, PSD_LINE_WIDTH)  # painted markings [m]
    line_lift: float = 0.003  # markings above the floor [m]
    floor_half_m: float = 150.0  # the floor reaches this far from the ego [m]
    ego_height: float = 1.50  # [m]


@dataclass(frozen=True)
class SceneMesh:
    """Triangles in the ego frame."""

    vertices: np.ndarray  # (V, 3) float64
    faces: np.ndarray  # (F, 3) int64
    rgb: np.ndarray  # (F, 3) float64 albedo, linear RGB in [0, 1]
    kind: np.ndarray  # (F,) int8, one of FLOOR … EGO

    @property
    def normals(self) -> np.ndarray:
        """Unit face normals ``(F, 3)`` (orientation arbitrary: shading turns them to the viewer)."""
        tri = self.vertices[self.faces]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def _ccw(ring: np.ndarray) -> np.ndarray:
    x, y = ring[:, 0], ring[:, 1]
    area2 = np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)
    return ring if area2 >= 0 else ring[::-1]


def triangulate(ring) -> np.ndarray:
    """Triangles ``(K - 2, 3)`` of vertex indices covering a simple polygon ``(K, 2)`` (any winding).

    A convex polygon is fanned from its first vertex; any other is ear-clipped.
    """
    ring = np.asarray(ring, dtype=float)
    k = len(ring)
    flip = False
    x, y = ring[:, 0], ring[:, 1]
    if np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) < 0:
        ring, flip = ring[::-1], True
    d = np.roll(ring, -1, axis=0) - ring
    turns = d[:, 0] * np.roll(d, -1, axis=0)[:, 1] - d[:, 1] * np.roll(d, -1, axis=0)[:, 0]
    if np.all(turns >= -1e-12):
        tris = np.stack([np.zeros(k - 2, dtype=np.int64), np.arange(1, k - 1), np.arange(2, k)], axis=1)
    else:
        tris = _ear_clip(ring)
    return (k - 1 - tris) if flip else tris


def _ear_clip(ring: np.ndarray) -> np.ndarray:
    """Ear clipping of a counter-clockwise simple polygon ``(K, 2)``: ``(K - 2, 3)`` indices."""
    idx = list(range(len(ring)))
    out = []

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    guard = 0
    while len(idx) > 3 and guard < 10 * len(ring) ** 2:
        guard += 1
        for n in range(len(idx)):
            i0, i1, i2 = idx[n - 1], idx[n], idx[(n + 1) % len(idx)]
            a, b, c = ring[i0], ring[i1], ring[i2]
            if cross(a, b, c) <= 1e-12:
                continue  # reflex or flat corner
            if any(cross(a, b, ring[j]) >= 0 and cross(b, c, ring[j]) >= 0 and cross(c, a, ring[j]) >= 0
                   for j in idx if j not in (i0, i1, i2)):
                continue  # another vertex inside
            out.append((i0, i1, i2))
            del idx[n]
            break
        else:  # no ear (a degenerate ring): fan the rest
            out.extend((idx[0], idx[m], idx[m + 1]) for m in range(1, len(idx) - 1))
            idx = idx[:3]
            break
    if len(idx) == 3:
        out.append(tuple(idx))
    return np.asarray(out, dtype=np.int64).reshape(-1, 3)


def prism(ring, z0: float, z1: float, *, top: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A vertical prism over a polygon ``(K, 2)`` between heights ``z0`` and ``z1``.

    Returns:
        ``(vertices (2K, 3), faces (F, 3), is_top (F,) bool)``; no bottom cap.
    """
    ring = _ccw(np.asarray(ring, dtype=float))
    k = len(ring)
    verts = np.concatenate([np.column_stack([ring, np.full(k, z0)]), np.column_stack([ring, np.full(k, z1)])])
    i = np.arange(k)
    j = (i + 1) % k
    sides = np.concatenate([np.stack([i, j, k + j], axis=1), np.stack([i, k + j, k + i], axis=1)])
    faces = [sides]
    if top:
        faces.append(k + triangulate(ring))
    faces = np.concatenate(faces)
    is_top = np.zeros(len(faces), dtype=bool)
    is_top[len(sides):] = True
    return verts, faces, is_top


def line_strips(rings: list[np.ndarray], width: float, z: float) -> tuple[np.ndarray, np.ndarray]:
    """Closed outlines of the rings as flat strips ``width`` wide at height ``z``, each edge grown by
    half the width at both ends (as the PSD raster draws them).

    Returns:
        ``(vertices (4E, 3), faces (2E, 3))`` for the ``E`` edges of all rings.
    """
    if not rings:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    a = np.concatenate([np.asarray(r, dtype=float) for r in rings])
    b = np.concatenate([np.roll(np.asarray(r, dtype=float), -1, axis=0) for r in rings])
    d = b - a
    length = np.linalg.norm(d, axis=1, keepdims=True)
    d = np.where(length > 1e-12, d / np.maximum(length, 1e-12), np.array([1.0, 0.0]))
    n = np.stack([-d[:, 1], d[:, 0]], axis=1)
    h = 0.5 * width
    a, b = a - h * d, b + h * d
    quads = np.stack([a + h * n, b + h * n, b - h * n, a - h * n], axis=1)  # (E, 4, 2)
    verts = np.concatenate([quads.reshape(-1, 2), np.full((4 * len(quads), 1), z)], axis=1)
    base = 4 * np.arange(len(quads))[:, None]
    faces = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]])
    return verts, faces


class _Builder:
    """Collects triangles with their colour and kind."""

    def __init__(self) -> None:
        self.verts: list[np.ndarray] = []
        self.faces: list[np.ndarray] = []
        self.rgb: list[np.ndarray] = []
        self.kind: list[np.ndarray] = []
        self.n = 0

    def add(self, verts: np.ndarray, faces: np.ndarray, rgb, kind) -> None:
        """``rgb``: ``(3,)`` or ``(F, 3)``; ``kind``: an int or ``(F,)``."""
        if len(faces) == 0:
            return
        self.verts.append(verts)
        self.faces.append(faces + self.n)
        self.rgb.append(np.broadcast_to(np.asarray(rgb, dtype=float), (len(faces), 3)))
        self.kind.append(np.broadcast_to(np.asarray(kind, dtype=np.int8), (len(faces),)))
        self.n += len(verts)

    def car(self, ring: np.ndarray, height: float, paint: np.ndarray, glass: np.ndarray, kind: int,
            g: GeometryRanges) -> None:
        body_h = g.car_body_share * height
        v, f, _ = prism(ring, 0.0, body_h)
        self.add(v, f, paint, kind)
        centre = ring.mean(axis=0)
        v, f, top = prism(centre + g.cabin_scale * (ring - centre), body_h, height)
        rgb = np.where(top[:, None], paint, glass)
        self.add(v, f, rgb, np.where(top, kind, GLASS))

    def mesh(self) -> SceneMesh:
        return SceneMesh(np.concatenate(self.verts), np.concatenate(self.faces).astype(np.int64),
                         np.concatenate(self.rgb), np.concatenate(self.kind))


def _jitter(rng: np.random.Generator, rgb, sigma: float) -> np.ndarray:
    return np.clip(np.asarray(rgb, dtype=float) + rng.normal(0.0, sigma, 3), 0.0, 1.0)


def _paint(rng: np.random.Generator, sigma: float) -> np.ndarray:
    return _jitter(rng, CAR_PAINTS[rng.integers(len(CAR_PAINTS))], sigma)


def _glass(rng: np.random.Generator) -> np.ndarray:
    return np.array([0.07, 0.08, 0.10]) * rng.uniform(0.7, 1.6)


def ego_drawable(vehicle: Vehicle, camera_positions, geometry: GeometryRanges = GeometryRanges()) -> bool:
    """Whether the ego body can be drawn: no camera position ``(C, 3)`` lies inside its bounding box."""
    body = vehicle.body_outline()
    lo, hi = body.min(axis=0), body.max(axis=0)
    p = np.asarray(camera_positions, dtype=float).reshape(-1, 3)
    inside = ((p[:, 0] >= lo[0]) & (p[:, 0] <= hi[0]) & (p[:, 1] >= lo[1]) & (p[:, 1] <= hi[1])
              & (p[:, 2] <= geometry.ego_height))
    return not bool(inside.any())


def build_scene_mesh(scene: Scene, pose, look: Appearance, rng: np.random.Generator,
                     geometry: GeometryRanges = GeometryRanges(), *, draw_ego: bool = True) -> SceneMesh:
    """The scene's triangles in the ego frame of ``pose``.

    Args:
        scene: the scene (world frame).
        pose: ``(3,)`` world rear-axle pose of the ego ``[x, y, yaw]``.
        look: the sample's floor and marking colours (:func:`sample_appearance`).
        rng: draws each object's height and colour (its state advances).
        geometry: sizes.
        draw_ego: also build the ego's body at the origin.
    """
    pose = np.asarray(pose, dtype=float).reshape(3)
    g = geometry
    b = _Builder()
    s = g.floor_half_m
    b.add(np.array([[-s, -s, 0.0], [s, -s, 0.0], [s, s, 0.0], [-s, s, 0.0]]), np.array([[0, 1, 2], [0, 2, 3]]),
          look.floor_rgb, FLOOR)
    rings = [to_frame(pose, sl.corners) for sl in scene.slots]
    if scene.slots:
        rings.append(to_frame(pose, scene.target.corners))
    v, f = line_strips(rings, float(rng.uniform(*g.line_width)), g.line_lift)
    b.add(v, f, look.line_rgb, LINE)
    for ob in scene.obstacles:
        ring = to_frame(pose, ob.polygon)
        kind = _OBSTACLE_KIND.get(ob.kind, BOX)
        if kind == CAR:
            b.car(ring, float(rng.uniform(*g.car_height)), _paint(rng, 0.04), _glass(rng), CAR, g)
            continue
        if kind == PILLAR:
            h, rgb = rng.uniform(*g.pillar_height), _jitter(rng, [0.62, 0.62, 0.60] if rng.random() < 0.7
                                                            else [0.80, 0.68, 0.20], 0.05)
        elif kind == WALL:
            h, rgb = rng.uniform(*g.wall_height), _jitter(rng, [0.58, 0.57, 0.54], 0.07)
        elif kind == CURB:
            h, rgb = rng.uniform(*g.curb_height), _jitter(rng, [0.66, 0.66, 0.64] if rng.random() < 0.7
                                                          else [0.85, 0.70, 0.15], 0.05)
        else:
            h, rgb = rng.uniform(*g.box_height), _jitter(rng, [0.62, 0.40, 0.20], 0.12)
        v, f, _ = prism(ring, 0.0, float(h))
        b.add(v, f, rgb, kind)
    if draw_ego:
        b.car(scene.vehicle.body_outline(), g.ego_height, _paint(rng, 0.04), _glass(rng), EGO, g)
    return b.mesh()
