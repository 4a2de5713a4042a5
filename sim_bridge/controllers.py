"""A simple reactive go-to-goal controller for headless runs, demos and benchmarks.

Each robot turns toward its goal (proportional heading control), slows down when the goal is
off to the side, and when its LiDAR sees something closer than ``safety_distance`` inside the
forward cone it stops and turns toward the freer side. It is a baseline, not a planner: it can
get stuck in a dead end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seeknet_core.config import help_field
from sim_bridge import lidar
from sim_bridge.world import World


@dataclass(frozen=True)
class GoToGoalConfig:
    """Gains and distances of the go-to-goal controller."""

    heading_gain: float = help_field(1.5, "rad/s of turn per radian of heading error")
    speed_gain: float = help_field(0.8, "m/s of speed per metre to the goal (then clamped)")
    goal_tolerance: float = help_field(0.25, "stop within this distance of the goal, metres")
    safety_distance: float = help_field(0.45, "free range needed ahead to drive, metres")
    cone: float = help_field(0.6, "half-angle of the forward cone checked, radians")


def go_to_goal_actions(
    world: World, scans: np.ndarray | None = None, config: GoToGoalConfig | None = None
) -> np.ndarray:
    """(N, 2) commands [v, w] for all robots of ``world``.

    Args:
        world: the world (robot poses and goals are read).
        scans: (N, beams) LiDAR ranges; default ``world.scan_all()``.
        config: controller gains.
    """
    config = config if config is not None else GoToGoalConfig()
    if not world.robots:
        return np.zeros((0, 2))
    scans = world.scan_all() if scans is None else scans
    poses = np.array([r.pose for r in world.robots], dtype=float)
    goals = np.array([r.goal for r in world.robots], dtype=float)
    to_goal = goals - poses[:, :2]
    distance = np.hypot(to_goal[:, 0], to_goal[:, 1])
    error = np.arctan2(to_goal[:, 1], to_goal[:, 0]) - poses[:, 2]
    error = np.arctan2(np.sin(error), np.cos(error))
    w = np.clip(config.heading_gain * error, -1.0, 1.0)
    v = np.clip(config.speed_gain * distance, 0.0, 1.0) * np.maximum(np.cos(error), 0.0) ** 2

    offsets = lidar.beam_offsets(world.config.lidar)
    ranges = np.where(np.isfinite(scans), scans, world.config.lidar.range_max)
    ahead = np.abs(offsets) < config.cone
    radii = np.array([r.radius for r in world.robots])
    blocked = ranges[:, ahead].min(axis=1) < radii + config.safety_distance
    left = ranges[:, (offsets > 0) & (offsets < 2 * config.cone)].mean(axis=1)
    right = ranges[:, (offsets < 0) & (offsets > -2 * config.cone)].mean(axis=1)
    v = np.where(blocked, 0.0, v)
    w = np.where(blocked, np.where(left >= right, 1.0, -1.0), w)
    arrived = distance < config.goal_tolerance
    return np.stack([np.where(arrived, 0.0, v), np.where(arrived, 0.0, w)], axis=1)
