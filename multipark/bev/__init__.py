"""Bird's-eye-view rasters in the ego frame of a pose (DESIGN.md §1)."""

from multipark.bev.config import BEVConfig
from multipark.bev.grid import Grid
from multipark.bev.raster import (
    PSD_LINE_WIDTH,
    BEVExtentWarning,
    bilinear,
    bilinear_pixels,
    draw_outlines,
    fill_polygons,
    render_bev,
    signed_distance,
    touch_polygons,
)

__all__ = [
    "BEVConfig",
    "Grid",
    "PSD_LINE_WIDTH",
    "BEVExtentWarning",
    "bilinear",
    "bilinear_pixels",
    "draw_outlines",
    "fill_polygons",
    "render_bev",
    "signed_distance",
    "touch_polygons",
]
