"""Bird's-eye-view rasters in the ego frame of a pose (DESIGN.md §1)."""

from multipark.bev.config import BEVConfig

__all__ = ["BEVConfig"]
