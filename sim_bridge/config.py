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


@dataclass(frozen=True)
class CrowdConfig:
    """People motion: a social-force model (Helbing & Molnar 1995), vectorised over all people.

    Walking people are pulled toward their next waypoint at their preferred speed and pushed
    away from other people, robots, walls and obstacles by exponential repulsions. Every pair
    pushes both ways (reciprocal). Constants are tuned here for 0.1 s steps and indoor speeds.
    """

    relaxation_time: float = help_field(
        0.5, "seconds to reach the preferred velocity (Helbing & Molnar 1995 use 0.5 s)"
    )
    agent_strength: float = help_field(
        2.0, "repulsion of another person or robot at contact, m/s^2"
    )
    agent_range: float = help_field(0.4, "decay length of the person/robot repulsion, metres")
    obstacle_strength: float = help_field(4.0, "repulsion of a wall or obstacle at contact, m/s^2")
    obstacle_range: float = help_field(0.2, "decay length of the wall/obstacle repulsion, metres")
    anisotropy: float = help_field(
        0.35, "weight of repulsions from behind (1 = isotropic; Helbing et al. 2000 use < 1)"
    )
    max_speed_factor: float = help_field(
        1.3, "cap on a person's speed as a multiple of the preferred speed"
    )
    waypoint_tolerance: float = help_field(
        0.4, "distance at which a walker turns to its next waypoint, metres"
    )
    stuck_timeout: float = help_field(
        6.0, "seconds without getting 0.1 m closer before a walker skips to its next waypoint"
    )
    prediction_horizon: float = help_field(
        3.0, "how far ahead people anticipate a closest approach, seconds"
    )
    interaction_cutoff: float = help_field(
        3.0, "people, robots and walls farther than this exert no force, metres"
    )

    def __post_init__(self) -> None:
        if self.relaxation_time <= 0.0:
            raise ValueError(f"relaxation_time must be > 0, got {self.relaxation_time}")
        if self.agent_range <= 0.0 or self.obstacle_range <= 0.0:
            raise ValueError("agent_range and obstacle_range must be > 0")
        if not 0.0 <= self.anisotropy <= 1.0:
            raise ValueError(f"anisotropy must be in [0, 1], got {self.anisotropy}")
        if self.max_speed_factor < 1.0:
            raise ValueError(f"max_speed_factor must be >= 1, got {self.max_speed_factor}")
        if self.stuck_timeout <= 0.0:
            raise ValueError(f"stuck_timeout must be > 0 seconds, got {self.stuck_timeout}")


@dataclass(frozen=True)
class SimConfig:
    """The whole simulated world: time step, sensors, people motion and collision handling."""

    dt: float = help_field(0.1, "simulation step, seconds (Stage's default interval is 0.1 s)")
    lidar: LidarConfig = help_field(LidarConfig(), "the 2D LiDAR of every robot")
    camera: CameraConfig = help_field(CameraConfig(), "the RGB camera of every robot")
    crowd: CrowdConfig = help_field(CrowdConfig(), "people motion")
    stop_on_collision: bool = help_field(
        True, "a robot that would collide stays at its previous pose with zero velocity"
    )
    watchdog_timeout: float = help_field(
        0.5, "sim seconds without a cmd_vel before a robot is stopped (ROS node)"
    )

    def __post_init__(self) -> None:
        if not 0.0 < self.dt <= 1.0:
            raise ValueError(f"dt must be in (0, 1] seconds, got {self.dt}")
        if self.watchdog_timeout <= 0.0:
            raise ValueError(f"watchdog_timeout must be > 0, got {self.watchdog_timeout}")
