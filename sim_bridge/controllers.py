"""A simple reactive go-to-goal controller for headless runs, demos and benchmarks.

Each robot steers (proportional heading control) toward the free LiDAR direction closest to its
goal, where a direction is free when it is clear for ``lookahead`` metres with obstacles grown
by the robot's half-width (a follow-the-gap heuristic), slows down when that direction is off
to the side, and never drives into an echo inside the corridor it is about to sweep. It is a
baseline, not a planner: it can dither in dead ends and in front of crowds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seeknet_core.config import help_field
from sim_bridge.world import World


@dataclass(frozen=True)
class GoToGoalConfig:
    """Gains and distances of the go-to-goal controller."""

    heading_gain: float = help_field(1.5, "rad/s of turn per radian of heading error")
    speed_gain: float = help_field(0.8, "m/s of speed per metre to the goal (then clamped)")
    goal_tolerance: float = help_field(0.25, "stop within this distance of the goal, metres")
    safety_distance: float = help_field(0.45, "free distance needed ahead to drive, metres")
    side_margin: float = help_field(0.1, "clearance kept beside the robot's path, metres")
    lookahead: float = help_field(1.2, "a direction is free if clear this far, metres")
    candidates: int = help_field(48, "headings tried across the LiDAR field of view")


class GoToGoal:
    """The controller; it remembers each robot's last turn direction so that, with no free
    direction in view, it keeps turning the same way instead of dithering.

    Call it once per step: ``actions = controller(world)`` gives (N, 2) commands [v, w].
    """

    def __init__(self, config: GoToGoalConfig | None = None) -> None:
        self.config = config if config is not None else GoToGoalConfig()
        self._turn = np.zeros(0)

    def __call__(self, world: World, scans: np.ndarray | None = None) -> np.ndarray:
        """(N, 2) commands for all robots of ``world``; ``scans`` default ``world.scan_all()``."""
        config = self.config
        n = len(world.robots)
        if n == 0:
            return np.zeros((0, 2))
        scans = world.scan_all() if scans is None else scans
        poses = np.array([r.pose for r in world.robots], dtype=float)
        goals = np.array([r.goal for r in world.robots], dtype=float)
        to_goal = goals - poses[:, :2]
        distance = np.hypot(to_goal[:, 0], to_goal[:, 1])
        goal_bearing = np.arctan2(to_goal[:, 1], to_goal[:, 0]) - poses[:, 2]
        goal_bearing = np.arctan2(np.sin(goal_bearing), np.cos(goal_bearing))
        if len(self._turn) != n:
            self._turn = np.where(goal_bearing >= 0.0, 1.0, -1.0)

        offsets = world.lidar_offsets
        ranges = np.where(np.isfinite(scans), scans, world.config.lidar.range_max)
        radii = np.array([r.radius for r in world.robots])
        half_width = (radii + config.side_margin)[:, None, None]
        # Free directions: candidate headings (every few beams) whose corridor, the robot's
        # width plus a margin, holds no echo for the next lookahead metres (or to the goal).
        needed = np.maximum(np.minimum(config.lookahead, distance), radii + config.safety_distance)
        candidates = offsets[:: max(1, len(offsets) // config.candidates)]
        echo_x = ranges * np.cos(offsets)  # (N, B) echoes in the robot frame
        echo_y = ranges * np.sin(offsets)
        cos_c, sin_c = np.cos(candidates)[None, :, None], np.sin(candidates)[None, :, None]
        along = echo_x[:, None, :] * cos_c + echo_y[:, None, :] * sin_c  # (N, K, B)
        lateral = echo_y[:, None, :] * cos_c - echo_x[:, None, :] * sin_c
        hit = (along > 0.0) & (along < needed[:, None, None]) & (np.abs(lateral) < half_width)
        mismatch = np.abs(
            np.arctan2(
                np.sin(candidates - goal_bearing[:, None]),
                np.cos(candidates - goal_bearing[:, None]),
            )
        )
        mismatch[hit.any(axis=2)] = np.inf
        best = mismatch.argmin(axis=1)
        any_free = np.isfinite(mismatch[np.arange(n), best])

        # Steer toward the free direction closest to the goal; with none, keep turning.
        heading = np.where(any_free, candidates[best], 0.0)
        w = np.clip(config.heading_gain * heading, -1.0, 1.0)
        v = np.clip(config.speed_gain * distance, 0.0, 1.0) * np.maximum(np.cos(heading), 0.0) ** 2
        # Never drive into an echo inside the corridor swept over the next safety_distance.
        ahead, side = echo_x, echo_y
        in_path = (ahead > 0.0) & (ahead < (radii + config.safety_distance)[:, None])
        in_path &= np.abs(side) < half_width[:, :, 0]
        stuck = ~any_free | (in_path.any(axis=1) & (np.abs(heading) < 1e-6))
        self._turn = np.where(any_free & (np.abs(heading) > 1e-6), np.sign(heading), self._turn)
        w = np.where(stuck, self._turn, w)
        v = np.where(stuck | in_path.any(axis=1), 0.0, v)
        arrived = distance < config.goal_tolerance
        return np.stack([np.where(arrived, 0.0, v), np.where(arrived, 0.0, w)], axis=1)
