"""The garage's structure: pillars in the gaps between slot groups, curbs and walls behind rows.

Pillars are squares aligned with the row's cell axis, one per pillar gap, pushed toward the
gap's entrance (beside the slot mouths, where they bother a manoeuvre most) or toward its
back. Curbs and walls are bands along the aisle, parallel to a row's back line, spanning the
whole lot; the outermost wall's back face is the lot's bound.
"""

from __future__ import annotations

import numpy as np

from multipark.scenes.occupants import inside_convex, rectangles
from multipark.scenes.rows import SlotRow


def pillars(rng: np.random.Generator, row: SlotRow, side: float, front_probability: float,
            clearance: float) -> np.ndarray:
    """One square pillar of side ``side`` in every pillar gap of ``row``.

    Args:
        side: pillar side length [m]; the gaps must be at least ``side + 2·clearance`` wide.
        front_probability: chance that a pillar sits at the gap's entrance end.
        clearance: least gap from a pillar to the gap's lines [m].

    Returns:
        ``(G, 4, 2)`` pillar polygons (row frame), counter-clockwise.
    """
    g = len(row.gaps)
    if g == 0:
        return np.zeros((0, 4, 2))
    sin = abs(float(np.sin(row.axis)))
    reach = 0.5 * row.length - 0.5 * side * (1.0 + row.slant) - clearance / sin  # largest |shift| along the axis
    shift = np.maximum(reach, 0.0) * rng.uniform(0.6, 1.0, g)
    shift = np.where(rng.random(g) < front_probability, shift, -shift)
    a = np.array([np.cos(row.axis), np.sin(row.axis)])
    centres = row.gap_centres() + shift[:, None] * a
    yaws = np.full(g, row.axis)
    out = rectangles(centres, yaws, np.full(g, side), np.full(g, side))
    bad = ~inside_convex(out, row.gaps, 0.5 * clearance)
    if bad.any():  # a gap too short for the shift: centre the pillar
        out[bad] = rectangles(row.gap_centres()[bad], yaws[bad], np.full(bad.sum(), side), np.full(bad.sum(), side))
    return out


def band(x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    """Axis-aligned rectangle ``[x0, x1] × [y0, y1]`` as ``(4, 2)`` counter-clockwise corners."""
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)
