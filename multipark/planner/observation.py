"""What a car with surround-view cameras knows when it plans: a :class:`CameraObservation`.

The camera planner (:mod:`multipark.planner.camera_planner`) is handed observations only, never
a :class:`~multipark.scenes.model.Scene`: its images, the rig they come from, where the car
stands and the slot the user picked (its pose and corners, as a tap on the screen gives them).
The scene's obstacles, markings and true rasters are not in it, so nothing downstream of the
images (the beam search, the safety selection) can read them; they reach only the sensor that
renders the images (:mod:`multipark.planner.camera_sensor`) and the scoring.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multipark.vehicle import Vehicle

OBSERVATION_FIELDS = ("scene_id", "images", "camera_names", "start", "target_pose", "target_corners", "vehicle")


@dataclass(frozen=True)
class CameraObservation:
    """One planning request in camera mode (module docstring); every pose is in the world frame."""

    scene_id: str  # the plan file's key
    images: np.ndarray  # (C, 3, H, W) uint8, the rig's cameras in rig order
    camera_names: tuple[str, ...]  # the rig's camera names, in the images' order
    start: np.ndarray  # (3,) rear-axle pose [x, y, yaw] the car plans from
    target_pose: np.ndarray  # (3,) rear-axle pose in the picked slot
    target_corners: np.ndarray  # (4, 2) corners of the picked slot
    vehicle: Vehicle  # the car (its size and steering limit)

    def __post_init__(self) -> None:
        img = np.asarray(self.images)
        if img.ndim != 4 or img.shape[1] != 3 or img.dtype != np.uint8:
            raise ValueError(f"scene {self.scene_id}: images must be (C, 3, H, W) uint8, got {img.shape} {img.dtype}")
        if len(self.camera_names) != img.shape[0]:
            raise ValueError(f"scene {self.scene_id}: {img.shape[0]} images for {len(self.camera_names)} camera names")
        for name, shape in (("start", (3,)), ("target_pose", (3,)), ("target_corners", (4, 2))):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise ValueError(f"scene {self.scene_id}: {name} must be finite with shape {shape}, got {a.shape}")
