"""The policy node's safety layer, as pure functions applied to every command before it leaves.

Order (:func:`safe_command`): a non-finite command or input -> zero and an error; any input
older than ``stale_after`` -> zero; clamp to the robot limits; an obstacle closer than
``safety_radius`` within the sector the robot is driving into -> stop translating.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from seeknet_core.config import ConfigError, help_field


@dataclass(frozen=True)
class SafetyConfig:
    """Limits and thresholds of the safety layer."""

    # Issue 5: stale inputs (over 0.5 s) -> zero; issue 6: the robot stops within 0.5 s of its
    # perception dying. 0.3 s leaves one 10 Hz watchdog period and a /clock step for the stop.
    stale_after: float = help_field(0.3, "inputs older than this stop the robot, seconds")
    safety_radius: float = help_field(
        0.35, "a LiDAR range below this ahead of the robot stops it, metres"
    )
    sector_half_width: float = help_field(
        0.25,
        "half width of the corridor checked ahead of the robot, metres (robot radius 0.2 m +"
        " 5 cm, so 1 m doorways stay passable)",
    )
    lookahead_time: float = help_field(
        0.0, "the checked sector extends v * lookahead_time beyond safety_radius, seconds"
    )
    v_limits: tuple[float, float] = help_field((0.0, 1.0), "linear velocity range, m/s (paper)")
    w_limits: tuple[float, float] = help_field(
        (-1.0, 1.0), "angular velocity range, rad/s (paper)"
    )

    def __post_init__(self) -> None:
        if self.stale_after <= 0.0:
            raise ConfigError(f"stale_after: must be > 0 seconds, got {self.stale_after}")
        if self.safety_radius < 0.0 or self.sector_half_width <= 0.0:
            raise ConfigError("safety_radius must be >= 0 and sector_half_width > 0 metres")
        for name in ("v_limits", "w_limits"):
            low, high = getattr(self, name)
            if not low <= high:
                raise ConfigError(f"{name}: expected low <= high, got {getattr(self, name)}")


@dataclass(frozen=True)
class SafetyVerdict:
    """The command that may be sent and why it differs from the requested one."""

    v: float
    w: float
    reason: str  # "ok", "non-finite", "controller error", "stale:<input>", "obstacle", "clamped"

    @property
    def is_error(self) -> bool:
        """A non-finite value reached the safety layer, or the controller failed (the node
        logs it as an error)."""
        return self.reason in ("non-finite", "controller error")


TOO_CLOSE = 1e-3  # metres: where a return closer than the sensor's minimum range is put


def stale_inputs(ages: dict[str, float], stale_after: float) -> list[str]:
    """Names of inputs whose age (seconds; ``inf`` = never received) exceeds ``stale_after``."""
    return sorted(name for name, age in ages.items() if not age <= stale_after)


def clamp(v: float, w: float, config: SafetyConfig) -> tuple[float, float]:
    """(v, w) clamped to the limits (m/s, rad/s)."""
    return (
        float(min(max(v, config.v_limits[0]), config.v_limits[1])),
        float(min(max(w, config.w_limits[0]), config.w_limits[1])),
    )


def obstacle_ahead(
    ranges: np.ndarray,
    angle_min: float,
    angle_increment: float,
    v: float,
    config: SafetyConfig,
) -> bool:
    """Whether a LiDAR return lies in the corridor the robot drives into.

    The corridor is ``sector_half_width`` to each side of the heading and extends
    ``safety_radius + |v| * lookahead_time`` ahead (behind when v < 0). ``+inf`` (no echo)
    and NaN are free space here (:func:`safe_command` stops on NaN first); ``-inf`` and
    negative ranges are an obstacle at the sensor.

    Args:
        ranges: ``(beams,)`` metres, beam i at ``angle_min + i * angle_increment`` radians
            (REP-103, counter-clockwise from the robot's x axis).
        v: linear velocity about to be commanded, m/s.
    """
    if v == 0.0:
        return False
    ranges = np.asarray(ranges, dtype=np.float64)
    # REP-117: -inf is an object closer than the sensor's minimum range; it and a (malformed)
    # negative range count as an obstacle at the sensor's face, not as free space.
    ranges = np.where(ranges < 0.0, TOO_CLOSE, ranges)
    angles = angle_min + angle_increment * np.arange(ranges.size)
    finite = np.isfinite(ranges)
    x = ranges[finite] * np.cos(angles[finite])
    y = ranges[finite] * np.sin(angles[finite])
    reach = config.safety_radius + abs(v) * config.lookahead_time
    forward = x * math.copysign(1.0, v)
    inside = (forward > 0.0) & (forward < reach) & (np.abs(y) < config.sector_half_width)
    return bool(np.any(inside))


def safe_command(
    v: float,
    w: float,
    ages: dict[str, float],
    ranges: np.ndarray | None,
    angle_min: float,
    angle_increment: float,
    config: SafetyConfig,
) -> SafetyVerdict:
    """The command to publish for a requested (v, w), given input ages and the latest scan.

    Args:
        v, w: requested velocities, m/s and rad/s.
        ages: seconds since each required input last arrived (``inf`` if never).
        ranges: latest scan ranges, metres (``None`` if none yet: then stale by ``ages``).
    """
    if not (math.isfinite(v) and math.isfinite(w)):
        return SafetyVerdict(0.0, 0.0, "non-finite")
    stale = stale_inputs(ages, config.stale_after)
    if stale:
        return SafetyVerdict(0.0, 0.0, "stale:" + ",".join(stale))
    if ranges is None:
        return SafetyVerdict(0.0, 0.0, "stale:scan")
    if np.any(np.isnan(np.asarray(ranges, dtype=np.float64))):
        return SafetyVerdict(0.0, 0.0, "non-finite")
    v_out, w_out = clamp(v, w, config)
    if obstacle_ahead(ranges, angle_min, angle_increment, v_out, config):
        return SafetyVerdict(0.0, w_out, "obstacle")
    reason = "clamped" if (v_out, w_out) != (v, w) else "ok"
    return SafetyVerdict(v_out, w_out, reason)
