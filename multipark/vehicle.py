"""Vehicle parameters and footprint (DESIGN.md §5).

Poses are of the rear-axle centre, ``[x, y, yaw]``, x forward, y left.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Vehicle:
    """Rigid vehicle geometry with a kinematic-bicycle turning limit."""

    wheelbase: float = 2.80  # rear axle to front axle [m]
    front_overhang: float = 0.96  # front axle to front bumper [m]
    rear_overhang: float = 0.93  # rear axle to rear bumper [m]
    width: float = 1.94  # body width [m]
    min_turning_radius: float = 4.0  # at the rear axle [m]

    @property
    def length(self) -> float:
        """Bumper-to-bumper length [m]."""
        return self.rear_overhang + self.wheelbase + self.front_overhang

    @property
    def max_curvature(self) -> float:
        """Largest path curvature the vehicle can drive [1/m]."""
        return 1.0 / self.min_turning_radius

    @property
    def max_steer(self) -> float:
        """Steering angle that gives :attr:`max_curvature` [rad]."""
        return float(np.arctan(self.wheelbase * self.max_curvature))

    @property
    def center_offset(self) -> float:
        """Distance from the rear axle forward to the footprint centre [m]."""
        return 0.5 * (self.wheelbase + self.front_overhang - self.rear_overhang)

    def body_outline(self) -> np.ndarray:
        """Footprint rectangle in the body (rear-axle) frame, counter-clockwise.

        Returns:
            ``(4, 2)`` corners: rear-right, front-right, front-left, rear-left.
        """
        r = -self.rear_overhang
        f = self.wheelbase + self.front_overhang
        h = 0.5 * self.width
        return np.array([[r, -h], [f, -h], [f, h], [r, h]], dtype=float)

    def footprint(self, pose) -> np.ndarray:
        """Footprint corners at ``pose`` in the pose's parent frame.

        Args:
            pose: ``(3,)`` or ``(..., 3)`` rear-axle poses.

        Returns:
            ``(4, 2)`` or ``(..., 4, 2)`` corners, counter-clockwise.
        """
        pose = np.asarray(pose, dtype=float)
        c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
        body = self.body_outline()
        x = pose[..., None, 0] + c[..., None] * body[:, 0] - s[..., None] * body[:, 1]
        y = pose[..., None, 1] + s[..., None] * body[:, 0] + c[..., None] * body[:, 1]
        return np.stack([x, y], axis=-1)

    def to_dict(self) -> dict:
        """The scene-JSON ``vehicle`` object."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Vehicle:
        """Build from a scene-JSON ``vehicle`` object (missing keys take defaults)."""
        return cls(**{k: float(v) for k, v in d.items() if k in cls.__dataclass_fields__})


DEFAULT_VEHICLE = Vehicle()
