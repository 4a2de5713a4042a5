"""Reward terms of navigation and embodied recognition, each a pure function.

Paper, "Embodied Recognition", equations (overall reward, r_c, r_w, r_e) and their constants:
``r_arrival = 15, w_g = 2.5, r_collision = -15, w_w = -0.1, r_p = 2.5, r_n = -0.5``; the goal
term (arrival / progress) is CrowdMove's (Fan et al. 2018), which the paper builds on. The total
per step is ``r = r_g + r_c + r_w + r_h``. All functions accept scalars or numpy arrays (one
value per robot) and broadcast.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from seeknet_core.config import ConfigError, help_field


@dataclass(frozen=True)
class RewardConfig:
    """Reward constants (defaults: the paper's values)."""

    r_arrival: float = help_field(15.0, "reward on reaching the goal (paper)")
    w_g: float = help_field(2.5, "reward per metre of progress toward the goal (paper)")
    arrival_radius: float = help_field(
        0.5, "distance to the goal that counts as arrival, metres (CrowdMove uses 0.5 m)"
    )
    r_collision: float = help_field(-15.0, "reward on a collision (paper)")
    w_w: float = help_field(-0.1, "weight of |w| when |w| exceeds w_threshold (paper)")
    w_threshold: float = help_field(0.7, "angular speed above which turning is penalised, rad/s")
    r_p: float = help_field(2.5, "reward when the pursued person's confidence rose (paper)")
    r_n: float = help_field(-0.5, "reward when it did not rise, while pursuing (paper)")
    confidence_reference: Literal["previous", "best"] = help_field(
        "previous",
        "what the confidence must exceed for r_p: the previous step's (paper) or the best so far"
        " in this pursuit (a robot cannot farm r_p by wiggling the confidence up and down)",
    )

    min_rise: float = help_field(
        0.0,
        "how much the confidence must exceed the reference for r_p (paper: any rise, 0); a"
        " robot creeping toward a person raises the surrogate by ~0.001 a step and would earn"
        " r_p on every step",
    )

    def __post_init__(self) -> None:
        if self.min_rise < 0.0:
            raise ConfigError(f"min_rise: must be >= 0, got {self.min_rise}")
        if self.arrival_radius <= 0.0:
            raise ConfigError(f"arrival_radius: must be > 0 metres, got {self.arrival_radius}")
        if self.w_threshold < 0.0:
            raise ConfigError(f"w_threshold: must be >= 0 rad/s, got {self.w_threshold}")


def goal_reward(previous_distance, distance, config: RewardConfig, arrived=None):
    """CrowdMove goal term: ``r_arrival`` within ``arrival_radius``, else ``w_g * progress``.

    Args:
        previous_distance: distance to the goal before the step, metres (straight or along
            the known-map shortest path).
        distance: distance to the goal after the step, metres.
        arrived: whether the robot arrived, when the caller decides it by another distance
            (the straight one while progress is geodesic); None: ``distance < arrival_radius``.
    """
    previous_distance = np.asarray(previous_distance, dtype=np.float64)
    distance = np.asarray(distance, dtype=np.float64)
    progress = previous_distance - distance
    if arrived is None:
        arrived = distance < config.arrival_radius
    return np.where(np.asarray(arrived, dtype=bool), config.r_arrival, config.w_g * progress)


def collision_reward(collided, config: RewardConfig):
    """``r_c``: ``r_collision`` if the robot collided during the step, else 0."""
    return np.where(np.asarray(collided, dtype=bool), config.r_collision, 0.0)


def rotation_reward(w, config: RewardConfig):
    """``r_w``: ``w_w * |w|`` when ``|w| > w_threshold`` (rad/s), else 0."""
    speed = np.abs(np.asarray(w, dtype=np.float64))
    return np.where(speed > config.w_threshold, config.w_w * speed, 0.0)


def recognition_reward(previous_confidence, confidence, pursuing, config: RewardConfig):
    """``r_h``: ``r_p`` if the pursued person's confidence rose (by more than
    ``config.min_rise``), else ``r_n``; 0 if not pursuing.

    Args:
        previous_confidence: detection confidence of the targeted person at t-1, [0, 1] (or
            the best so far, see ``RewardConfig.confidence_reference``).
        confidence: its confidence at t (same person), [0, 1].
        pursuing: whether the robot had a target at t-1 and still has the same one at t.
    """
    reference = np.asarray(previous_confidence, np.float64) + config.min_rise
    rose = np.asarray(confidence, dtype=np.float64) > reference
    term = np.where(rose, config.r_p, config.r_n)
    return np.where(np.asarray(pursuing, dtype=bool), term, 0.0)


def total_reward(
    previous_distance,
    distance,
    collided,
    w,
    previous_confidence,
    confidence,
    pursuing,
    config: RewardConfig,
    arrived=None,
):
    """``r = r_g + r_c + r_w + r_h`` (one value per robot); ``arrived`` as in goal_reward."""
    return (
        goal_reward(previous_distance, distance, config, arrived)
        + collision_reward(collided, config)
        + rotation_reward(w, config)
        + recognition_reward(previous_confidence, confidence, pursuing, config)
    )
