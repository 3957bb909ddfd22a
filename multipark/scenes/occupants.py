"""What stands in a slot: parked cars of varied size, slightly off-centre, and boxes.

Everything placed here lies strictly inside its slot, at least ``clearance`` from every slot
line, so a neighbour never touches the target slot. Placement is vectorised over slots: the
noisy pose is drawn for all slots at once, the ones that do not fit are redrawn with less
noise, and the last try is the centred, aligned pose, which fits by construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multipark.scenes.rows import SlotRow


@dataclass(frozen=True)
class OccupantStyle:
    """Sizes and pose noise of parked cars and boxes."""

    car_length: tuple[float, float] = (4.0, 5.1)  # bumper to bumper, before fitting the slot [m]
    car_width: tuple[float, float] = (1.70, 2.00)  # before fitting the slot [m]
    clearance: float = 0.04  # least gap from a car or box to its slot lines [m]
    lateral_noise: float = 0.8  # share of the lateral slack a car may be off-centre
    longitudinal_noise: float = 0.8  # share of the longitudinal slack a car may be off-centre
    yaw_noise: float = np.deg2rad(3.0)  # largest yaw error of a parked car [rad]
    box_size: tuple[float, float] = (0.4, 1.3)  # box side lengths [m]
    noise_scales: tuple[float, ...] = (1.0, 0.5, 0.25, 0.0)  # retries with shrinking noise


def inside_convex(points: np.ndarray, polygons: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Whether all points lie inside their convex counter-clockwise polygon, ``margin`` from its edges.

    Args:
        points: ``(M, P, 2)`` points, ``P`` per polygon.
        polygons: ``(M, K, 2)`` convex counter-clockwise polygons.
        margin: least distance to every edge line [m].

    Returns:
        ``(M,)`` bool.
    """
    edge = np.roll(polygons, -1, axis=1) - polygons  # (M, K, 2)
    norm = np.linalg.norm(edge, axis=-1)  # (M, K)
    rel = points[:, :, None, :] - polygons[:, None, :, :]  # (M, P, K, 2)
    cross = edge[:, None, :, 0] * rel[..., 1] - edge[:, None, :, 1] * rel[..., 0]  # (M, P, K)
    return np.all(cross >= margin * norm[:, None, :], axis=(1, 2))


def rectangles(centres: np.ndarray, yaws: np.ndarray, lengths: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """Rectangles from centre, yaw (of the length axis) and size.

    Args:
        centres: ``(M, 2)``; yaws, lengths, widths: ``(M,)``.

    Returns:
        ``(M, 4, 2)`` counter-clockwise corners.
    """
    c, s = np.cos(yaws), np.sin(yaws)
    u = np.stack([c, s], axis=-1) * (0.5 * lengths)[:, None]
    v = np.stack([-s, c], axis=-1) * (0.5 * widths)[:, None]
    return np.stack([centres - u - v, centres + u - v, centres + u + v, centres - u + v], axis=1)


def _fit(slots: np.ndarray, draw, margin: float, scales: tuple[float, ...]) -> np.ndarray:
    """Draw with each noise scale in turn, keeping the first fit per slot; ``draw(scale) -> (M, 4, 2)``."""
    out = draw(scales[0])
    ok = inside_convex(out, slots, margin)
    for scale in scales[1:]:
        if ok.all():
            break
        again = draw(scale)
        fits = ~ok & inside_convex(again, slots, margin)
        out[fits] = again[fits]
        ok |= fits
    if not ok.all():
        raise RuntimeError("an occupant does not fit its slot even centred; slot sizes and styles disagree")
    return out


def park_cars(rng: np.random.Generator, row: SlotRow, which: np.ndarray, style: OccupantStyle) -> np.ndarray:
    """Parked cars in the slots ``which`` of ``row``, nose in or out at random.

    Args:
        which: ``(M,)`` slot indices into ``row.slots``.

    Returns:
        ``(M, 4, 2)`` car footprints (row frame), counter-clockwise.
    """
    slots = row.slots[which]
    m = len(slots)
    if m == 0:
        return np.zeros((0, 4, 2))
    clr = style.clearance
    widths = np.minimum(rng.uniform(*style.car_width, m), row.max_car_width(clr) - 0.02)
    lengths = np.minimum(rng.uniform(*style.car_length, m), row.max_car_length(widths, clr) - 0.02)
    slack_u = 0.5 * (row.max_car_length(widths, clr) - lengths)
    slack_v = 0.5 * (row.max_car_width(clr) - widths)
    base_yaw = row.car_axis + np.pi * rng.integers(0, 2, m)
    centres = slots.mean(axis=1)
    a = np.array([np.cos(row.car_axis), np.sin(row.car_axis)])
    n = np.array([-a[1], a[0]])
    unit = rng.uniform(-1.0, 1.0, (3, m))

    def draw(scale: float) -> np.ndarray:
        du = scale * style.longitudinal_noise * slack_u * unit[0]
        dv = scale * style.lateral_noise * slack_v * unit[1]
        yaw = base_yaw + scale * style.yaw_noise * unit[2]
        return rectangles(centres + du[:, None] * a + dv[:, None] * n, yaw, lengths, widths)

    return _fit(slots, draw, clr, style.noise_scales)


def place_boxes(rng: np.random.Generator, slots: np.ndarray, style: OccupantStyle) -> np.ndarray:
    """One box per slot, of random size and yaw, near the slot centre.

    Args:
        slots: ``(M, 4, 2)`` convex counter-clockwise slot polygons.

    Returns:
        ``(M, 4, 2)`` box polygons, counter-clockwise.
    """
    m = len(slots)
    if m == 0:
        return np.zeros((0, 4, 2))
    sides = rng.uniform(*style.box_size, (2, m))
    yaw = rng.uniform(0.0, np.pi, m)
    shift = rng.uniform(-1.0, 1.0, (m, 2))
    centres = slots.mean(axis=1)

    def draw(scale: float) -> np.ndarray:
        shrink = 0.5 + 0.5 * scale  # the last try is a half-size box at the centre
        return rectangles(centres + scale * 0.5 * shift, yaw, shrink * sides[0], shrink * sides[1])

    return _fit(slots, draw, style.clearance, style.noise_scales)
