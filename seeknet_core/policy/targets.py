"""Which people each robot pursues: weakly detected people, assigned without duplicates.

Paper, "Embodied Recognition": people whose detection confidence is below ``lambda`` are
candidate goals. With several robots, candidates are assigned by the Hungarian method
(``scipy.optimize.linear_sum_assignment``) on the travel cost to a viewpoint at a socially
acceptable distance from the person, so no two robots chase the same person.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from seeknet_core.config import ConfigError, help_field

# Cost of a forbidden pairing; finite so that linear_sum_assignment always has a solution.
INFEASIBLE = 1.0e6


@dataclass(frozen=True)
class TargetConfig:
    """Target selection settings."""

    confidence_threshold: float = help_field(
        0.5, "lambda: people detected with confidence below this are pursued, [0, 1]"
    )
    social_distance: float = help_field(
        1.2,
        "closest a robot should come to a person's centre, metres (Hall's personal space ends"
        " at 1.2 m)",
    )
    max_range: float = help_field(8.0, "people farther than this from a robot are not pursued, m")
    pursuit_timeout: float = help_field(
        5.0,
        "seconds a robot pursues one person (in view or not) before giving up on them for the"
        " episode",
    )

    def __post_init__(self) -> None:
        if not 0.0 <= self.confidence_threshold <= 1.0:
            raise ConfigError(
                f"confidence_threshold: must be in [0, 1], got {self.confidence_threshold}"
            )
        if self.social_distance < 0.0 or self.max_range <= 0.0:
            raise ConfigError("social_distance must be >= 0 and max_range > 0 metres")
        if self.pursuit_timeout <= 0.0:
            raise ConfigError(f"pursuit_timeout: must be > 0 seconds, got {self.pursuit_timeout}")


def candidate_targets(confidence: np.ndarray, threshold: float) -> np.ndarray:
    """Indices of people whose confidence is below ``threshold`` (lambda).

    Args:
        confidence: ``(P,)`` detection confidences in [0, 1]; NaN (never seen) counts as 0.
    """
    confidence = np.nan_to_num(np.asarray(confidence, dtype=np.float64), nan=0.0)
    return np.flatnonzero(confidence < threshold)


def viewpoint_distance(
    robot_xy: np.ndarray, person_xy: np.ndarray, social_distance: float
) -> np.ndarray:
    """Straight-line travel to the nearest point ``social_distance`` from each person.

    Args:
        robot_xy: ``(R, 2)`` metres.
        person_xy: ``(P, 2)`` metres.

    Returns:
        ``(R, P)`` metres (0 when already at or beyond the social distance ring's near side).
    """
    robot_xy = np.asarray(robot_xy, dtype=np.float64).reshape(-1, 2)
    person_xy = np.asarray(person_xy, dtype=np.float64).reshape(-1, 2)
    gap = np.linalg.norm(robot_xy[:, None, :] - person_xy[None, :, :], axis=-1)
    return np.abs(gap - social_distance)


def assign_targets(
    robot_xy: np.ndarray,
    person_xy: np.ndarray,
    confidence: np.ndarray,
    config: TargetConfig,
    targets_per_robot: int = 1,
    eligible: np.ndarray | None = None,
) -> np.ndarray:
    """Assign weakly detected people to robots, each person to at most one robot.

    Minimises the summed travel cost (:func:`viewpoint_distance`) with the Hungarian method.
    People beyond ``max_range`` of a robot cannot be assigned to it.

    Args:
        robot_xy: ``(R, 2)`` robot positions, metres.
        person_xy: ``(P, 2)`` person positions, metres.
        confidence: ``(P,)`` detection confidences in [0, 1], or ``(R, P)`` as each robot's
            own perception sees them.
        targets_per_robot: target slots per robot.
        eligible: optional ``(R, P)`` bool further restricting who each robot may pursue
            (e.g. in its field of view, not already pursued by another robot).

    Returns:
        ``(R, targets_per_robot)`` person indices, ``-1`` for an empty slot; slots of one robot
        are ordered by increasing cost.
    """
    robot_xy = np.asarray(robot_xy, dtype=np.float64).reshape(-1, 2)
    person_xy = np.asarray(person_xy, dtype=np.float64).reshape(-1, 2)
    n_robots, n_people = robot_xy.shape[0], person_xy.shape[0]
    result = np.full((n_robots, targets_per_robot), -1, dtype=np.int64)
    if n_robots == 0 or n_people == 0:
        return result
    confidence = np.nan_to_num(np.asarray(confidence, dtype=np.float64), nan=0.0)
    allowed = np.broadcast_to(confidence < config.confidence_threshold, (n_robots, n_people))
    gap = np.linalg.norm(robot_xy[:, None] - person_xy[None], axis=-1)
    allowed = allowed & (gap <= config.max_range)
    if eligible is not None:
        allowed = allowed & np.asarray(eligible, dtype=bool).reshape(n_robots, n_people)
    if not allowed.any():
        return result
    cost = np.where(
        allowed, viewpoint_distance(robot_xy, person_xy, config.social_distance), INFEASIBLE
    )
    rows, cols = linear_sum_assignment(np.repeat(cost, targets_per_robot, axis=0))
    picks: list[list[tuple[float, int]]] = [[] for _ in range(n_robots)]
    for row, col in zip(rows, cols, strict=True):
        robot = row // targets_per_robot
        if allowed[robot, col]:
            picks[robot].append((cost[robot, col], int(col)))
    for robot, chosen in enumerate(picks):
        for slot, (_, person) in enumerate(sorted(chosen)):
            result[robot, slot] = person
    return result


def social_distance_violations(
    robot_xy: np.ndarray, person_xy: np.ndarray, social_distance: float
) -> np.ndarray:
    """``(R,)`` bool: robots closer than ``social_distance`` to any person's centre."""
    robot_xy = np.asarray(robot_xy, dtype=np.float64).reshape(-1, 2)
    person_xy = np.asarray(person_xy, dtype=np.float64).reshape(-1, 2)
    if person_xy.shape[0] == 0:
        return np.zeros(robot_xy.shape[0], dtype=bool)
    gap = np.linalg.norm(robot_xy[:, None, :] - person_xy[None, :, :], axis=-1)
    return np.any(gap < social_distance, axis=1)
