"""Simulator settings: one frozen dataclass per component, each field with help and units."""

from __future__ import annotations

import math
from dataclasses import dataclass

from seeknet_core.config import help_field


@dataclass(frozen=True)
class LidarConfig:
    """A planar 2D LiDAR mounted at the robot centre (defaults after CrowdMove)."""

    beams: int = help_field(512, "number of beams, evenly spread over the field of view")
    fov: float = help_field(math.pi, "field of view, radians, centred on the robot heading")
    range_min: float = help_field(0.05, "minimum range, metres")
    range_max: float = help_field(6.0, "maximum range, metres; misses report range_max")
    noise_std: float = help_field(0.0, "Gaussian range noise, metres (standard deviation)")
    dropout: float = help_field(0.0, "probability a beam returns no echo (reported as inf)")
    mount_height: float = help_field(0.3, "height of the scan plane above the floor, metres")

    def __post_init__(self) -> None:
        if self.beams < 1:
            raise ValueError(f"beams must be >= 1, got {self.beams}")
        if not 0.0 < self.fov <= 2.0 * math.pi:
            raise ValueError(f"fov must be in (0, 2*pi], got {self.fov}")
        if not 0.0 <= self.range_min < self.range_max:
            raise ValueError("range_min must be >= 0 and below range_max")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")


@dataclass(frozen=True)
class CameraConfig:
    """A forward-looking pinhole RGB camera rendered 2.5D (extruded world, like Stage)."""

    enabled: bool = help_field(True, "render camera frames")
    width: int = help_field(320, "image width, pixels")
    height: int = help_field(240, "image height, pixels")
    hfov: float = help_field(math.radians(70.0), "horizontal field of view, radians")
    mount_height: float = help_field(1.1, "optical centre above the floor, metres")
    pitch: float = help_field(0.0, "downward tilt of the optical axis, radians (positive = down)")
    range_max: float = help_field(12.0, "far clipping distance, metres")
    noise_std: float = help_field(0.0, "Gaussian pixel noise, 0-255 intensity units")
    lighting: float = help_field(1.0, "global brightness factor (1 = nominal)")

    def __post_init__(self) -> None:
        if self.width < 8 or self.height < 8:
            raise ValueError("width and height must be at least 8 pixels")
        if not 0.0 < self.hfov < math.pi:
            raise ValueError(f"hfov must be in (0, pi), got {self.hfov}")

    @property
    def focal_px(self) -> float:
        """Focal length in pixels (square pixels)."""
        return 0.5 * self.width / math.tan(0.5 * self.hfov)
