"""Surround-view cameras (DESIGN.md §2, camera rig): rig files, camera models, a ray-casting renderer
and inverse perspective mapping onto the BEV grid."""

from multipark.camera.ipm import IPMGrid, build_ipm, stitch
from multipark.camera.projection import project, rays, rays_seen
from multipark.camera.renderer import RenderConfig, Renderer
from multipark.camera.rig import CAMERA_MODELS, Camera, Rig, load_rig, rig_from_dict

__all__ = ["CAMERA_MODELS", "Camera", "IPMGrid", "RenderConfig", "Renderer", "Rig", "build_ipm", "load_rig",
           "project", "rays", "rays_seen", "rig_from_dict", "stitch"]
