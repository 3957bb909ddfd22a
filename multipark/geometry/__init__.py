"""SE(2) pose algebra and path integration, in numpy and torch."""

from multipark.geometry.integrate import (
    bicycle_step,
    exact_arc,
    integrate_chunk,
    integrate_chunk_torch,
)
from multipark.geometry.se2 import compose, inverse, relative, transform_points, wrap_angle

__all__ = [
    "compose",
    "inverse",
    "relative",
    "transform_points",
    "wrap_angle",
    "bicycle_step",
    "integrate_chunk",
    "integrate_chunk_torch",
    "exact_arc",
]
