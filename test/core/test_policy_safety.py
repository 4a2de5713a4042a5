"""The policy node's safety layer: stale inputs, obstacle ahead, NaN, clamping."""

import math

import numpy as np
import pytest

from seeknet_core.config import ConfigError
from seeknet_core.policy.safety import SafetyConfig, obstacle_ahead, safe_command, stale_inputs

CONFIG = SafetyConfig(safety_radius=0.4, sector_half_width=0.3)
ANGLE_MIN, INCREMENT = -math.pi / 2, math.pi / 180  # 181 beams over the front half
FRESH = {"scan": 0.05, "odom": 0.1, "tracks": 0.2}


def scan_with(range_ahead: float, beams: int = 181) -> np.ndarray:
    ranges = np.full(beams, 5.0)
    ranges[85:96] = range_ahead  # about +-5 degrees around the heading
    return ranges


def command(v, w, ages=FRESH, ranges=None):
    ranges = scan_with(5.0) if ranges is None else ranges
    return safe_command(v, w, ages, ranges, ANGLE_MIN, INCREMENT, CONFIG)


def test_free_way_passes_the_command_through():
    verdict = command(0.5, 0.2)
    assert (verdict.v, verdict.w, verdict.reason) == (0.5, 0.2, "ok")


def test_stale_input_gives_zero():
    verdict = command(0.5, 0.2, ages={**FRESH, "odom": 0.51})
    assert (verdict.v, verdict.w) == (0.0, 0.0)
    assert verdict.reason == "stale:odom"
    assert stale_inputs({"scan": math.inf, "odom": 0.1}, 0.5) == ["scan"]


def test_missing_scan_gives_zero():
    verdict = safe_command(0.5, 0.0, FRESH, None, ANGLE_MIN, INCREMENT, CONFIG)
    assert (verdict.v, verdict.w, verdict.reason) == (0.0, 0.0, "stale:scan")


def test_obstacle_ahead_stops_translation_but_not_turning_away():
    verdict = command(0.5, 0.3, ranges=scan_with(0.3))
    assert (verdict.v, verdict.w, verdict.reason) == (0.0, 0.3, "obstacle")
    # The same return does not block a robot that is only turning.
    assert command(0.0, 0.3, ranges=scan_with(0.3)).reason == "ok"


def test_obstacle_beside_the_corridor_does_not_stop():
    ranges = np.full(181, 5.0)
    ranges[0] = 0.35  # straight to the right, outside the 0.3 m half width corridor ahead
    ranges[30] = 0.36  # 60 degrees right: 0.18 m ahead, 0.31 m to the side
    assert not obstacle_ahead(ranges, ANGLE_MIN, INCREMENT, 0.5, CONFIG)
    assert command(0.5, 0.0, ranges=ranges).reason == "ok"


def test_no_echo_is_free_space():
    assert command(0.5, 0.0, ranges=scan_with(math.inf)).reason == "ok"


@pytest.mark.parametrize("too_close", [-math.inf, -1.0])
def test_a_return_closer_than_the_minimum_range_ahead_stops(too_close):
    # REP-117: -inf is an object closer than range_min, not free space; nor is a negative range
    verdict = command(0.5, 0.2, ranges=scan_with(too_close))
    assert (verdict.v, verdict.w, verdict.reason) == (0.0, 0.2, "obstacle")
    behind = np.full(361, 5.0)
    behind[0] = -math.inf  # straight behind a robot driving forward
    assert not obstacle_ahead(behind, -math.pi, INCREMENT, 0.5, CONFIG)


@pytest.mark.parametrize(("v", "w"), [(math.nan, 0.0), (0.5, math.inf)])
def test_non_finite_command_gives_zero_and_error(v, w):
    verdict = command(v, w)
    assert (verdict.v, verdict.w) == (0.0, 0.0)
    assert verdict.is_error


def test_nan_in_scan_gives_zero_and_error():
    verdict = command(0.5, 0.0, ranges=scan_with(math.nan))
    assert (verdict.v, verdict.w) == (0.0, 0.0)
    assert verdict.is_error


def test_clamped_to_limits():
    verdict = command(3.0, -2.0)
    assert (verdict.v, verdict.w, verdict.reason) == (1.0, -1.0, "clamped")
    assert command(-0.5, 0.0).v == 0.0


def test_the_node_runtime_stands_at_its_goal_and_drives_to_a_new_one():
    """A robot that arrived holds still (it used to drive on past the goal)."""
    from seeknet_core.policy.runtime import PolicyNodeConfig, PolicyRuntime

    runtime = PolicyRuntime(PolicyNodeConfig(controller="shortest_path"))
    runtime.on_goal(np.array([0.3, 0.2]), 0.0)  # 0.36 m away: inside the 0.5 m radius
    runtime.on_odom(np.zeros(3), np.zeros(2), 0.0)
    runtime.on_scan(np.full(181, 6.0), -math.pi / 2, math.pi / 180, 0.0)
    verdict = runtime.step(0.0)
    assert (verdict.v, verdict.w, verdict.reason) == (0.0, 0.0, "arrived")
    runtime.on_goal(np.array([3.0, 0.0]), 0.0)  # straight ahead through free space
    verdict = runtime.step(0.0)
    assert verdict.reason != "arrived" and verdict.v > 0.0
    with pytest.raises(ConfigError, match="arrival_radius"):
        PolicyNodeConfig(arrival_radius=-1.0)


def test_a_wider_scan_is_cut_to_the_field_the_policy_was_trained_on():
    from seeknet_core.policy.observation import crop_to_field_of_view, downsample_scan

    increment = math.radians(0.25)
    wide = np.full(1081, 10.0, np.float32)  # 270 degrees, a common LiDAR
    angles = -0.75 * math.pi + increment * np.arange(1081)
    wide[np.abs(angles - math.radians(120.0)) < 0.02] = 1.0  # behind the trained field
    wide[np.abs(angles - math.radians(45.0)) < 0.02] = 2.0  # inside it
    field = crop_to_field_of_view(wide, -0.75 * math.pi, increment, math.pi)
    assert field.size == 721  # -90 .. +90 degrees
    bins = downsample_scan(field, 128, 10.0)
    sim = np.full(512, 10.0, np.float32)  # the simulator's 180-degree LiDAR, same obstacle
    sim_angles = np.linspace(-math.pi / 2, math.pi / 2, 512)
    sim[np.abs(sim_angles - math.radians(45.0)) < 0.02] = 2.0
    expected = downsample_scan(sim, 128, 10.0)
    assert bins.min() == pytest.approx(0.2) and np.argmin(bins) == np.argmin(expected)
    narrow = np.full(181, 5.0, np.float32)
    assert crop_to_field_of_view(narrow, -math.pi / 2, math.pi / 180, math.pi) is narrow
