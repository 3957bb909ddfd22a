"""Pictures of scenes and plans (matplotlib, headless)."""

from multipark.viz.scene_plot import draw_scene, save_scene_grid_png, save_scene_png

__all__ = ["draw_scene", "save_scene_png", "save_scene_grid_png"]
