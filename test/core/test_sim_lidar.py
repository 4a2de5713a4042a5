"""LiDAR ranges against analytic geometry, and the beam-interval caster against brute force."""

import math

import numpy as np
import pytest

from sim_bridge import lidar
from sim_bridge.config import LidarConfig, SimConfig
from sim_bridge.entities import Obstacle, Person, Robot, Wall, WorldSpec
from sim_bridge.world import World


def _world(walls=(), obstacles=(), people=(), robots=None, **lidar_kwargs) -> World:
    robots = robots or [Robot(0, np.array([0.0, 0.0, 0.0]))]
    spec = WorldSpec("test", list(walls), list(obstacles), list(people), robots, (-6, -6, 6, 6))
    return World.from_spec(spec, SimConfig(lidar=LidarConfig(**lidar_kwargs)), seed=0)


def test_wall_at_known_distance_matches_d_over_cos():
    world = _world(
        walls=[Wall((3.0, -5.0), (3.0, 5.0))], beams=360, fov=2 * math.pi, range_max=8.0
    )
    ranges = world.scan(0)
    angles = lidar.beam_offsets(world.config.lidar)
    on_wall = np.abs(angles) < math.atan2(5.0, 3.0) - 1e-3
    expected = 3.0 / np.cos(angles[on_wall])
    np.testing.assert_allclose(ranges[on_wall], expected, rtol=1e-5)
    assert angles[180] == 0.0  # beam B/2 of a full circle points along the heading
    assert ranges[180] == pytest.approx(3.0, abs=1e-6)
    # Beams away from the wall see nothing within 8 m and report range_max exactly.
    behind = np.abs(angles) > math.pi / 2
    assert np.all(ranges[behind] == np.float32(8.0))


def test_round_obstacle_entry_distance():
    obstacle = Obstacle("round", (4.0, 0.0), (2.0, 2.0), 1.0)
    world = _world(obstacles=[obstacle], beams=720, fov=2 * math.pi, range_max=10.0)
    ranges = world.scan(0)
    angles = lidar.beam_offsets(world.config.lidar)
    hit = np.abs(np.sin(angles)) * 4.0 < 1.0 - 1e-6
    hit &= np.cos(angles) > 0
    expected = 4.0 * np.cos(angles[hit]) - np.sqrt(1.0 - (4.0 * np.sin(angles[hit])) ** 2)
    np.testing.assert_allclose(ranges[hit], expected, rtol=1e-5, atol=1e-5)
    assert ranges[360] == pytest.approx(3.0, abs=1e-6)
    assert np.all(ranges[~hit] == np.float32(10.0))


def test_heading_rotates_the_scan():
    wall = Wall((3.0, -5.0), (3.0, 5.0))
    robot = Robot(0, np.array([0.0, 0.0, math.pi / 2]))  # facing +y: the wall is on the right
    world = _world(walls=[wall], robots=[robot], beams=4, fov=2 * math.pi, range_max=8.0)
    # Beams at -pi, -pi/2, 0, pi/2 from the heading; -pi/2 (the robot's right) points at +x.
    np.testing.assert_allclose(world.scan(0), [8.0, 3.0, 8.0, 8.0], atol=1e-6)


def test_people_and_other_robots_are_seen_but_not_the_robot_itself():
    person = Person(0, np.array([2.0, 0.0]), 0.0, radius=0.25)
    robots = [Robot(0, np.array([0.0, 0.0, 0.0])), Robot(1, np.array([0.0, 3.0, 0.0]))]
    world = _world(people=[person], robots=robots, beams=4, fov=2 * math.pi, range_max=8.0)
    scan = world.scan(0)  # beams at -pi, -pi/2, 0, +pi/2
    assert scan[2] == pytest.approx(1.75, abs=1e-6)  # person surface
    assert scan[3] == pytest.approx(2.8, abs=1e-6)  # robot 1 (radius 0.2) straight up
    assert scan[0] == np.float32(8.0)  # nothing behind: its own disc is not seen
    # Robot 1 looks down (beam -pi/2 from heading 0 points at -y) and sees robot 0.
    assert world.scan(1)[1] == pytest.approx(2.8, abs=1e-6)


def test_scan_angles_follow_laserscan_conventions():
    half = LidarConfig(beams=512, fov=math.pi)
    angle_min, angle_max, increment = lidar.scan_angles(half)
    assert angle_min == pytest.approx(-math.pi / 2) and angle_max == pytest.approx(math.pi / 2)
    assert increment == pytest.approx(math.pi / 511)
    full = LidarConfig(beams=360, fov=2 * math.pi)
    angle_min, angle_max, increment = lidar.scan_angles(full)
    assert increment == pytest.approx(math.radians(1.0))
    assert angle_max == pytest.approx(math.pi - math.radians(1.0))


def test_noise_and_dropout_are_seeded_and_shaped():
    walls = [Wall((3.0, -50.0), (3.0, 50.0))]
    kwargs = dict(beams=2000, fov=0.5, range_max=8.0, noise_std=0.05, dropout=0.1)
    scans = [_world(walls=walls, **kwargs).scan(0) for _ in range(2)]
    np.testing.assert_array_equal(scans[0], scans[1])
    dropped = np.isinf(scans[0])
    assert 0.07 < dropped.mean() < 0.13
    truth = 3.0 / np.cos(lidar.beam_offsets(LidarConfig(**kwargs)))
    error = scans[0][~dropped] - truth[~dropped]
    assert abs(error.mean()) < 0.01 and 0.04 < error.std() < 0.06
    assert scans[0].dtype == np.float32


def test_hits_closer_than_range_min_read_range_min():
    world = _world(walls=[Wall((0.03, -1.0), (0.03, 1.0))], beams=1, fov=0.1, range_min=0.1)
    assert world.scan(0)[0] == pytest.approx(0.1)


def _brute_force(origin, heading, offsets, seg_start, seg_end, centers, radii, range_max):
    """Every beam against every segment and circle (ray-line and ray-circle formulas)."""
    out = np.empty(len(offsets))
    edge = seg_end - seg_start
    for b, offset in enumerate(offsets):
        dx, dy = math.cos(heading + offset), math.sin(heading + offset)
        wx, wy = seg_start[:, 0] - origin[0], seg_start[:, 1] - origin[1]
        with np.errstate(divide="ignore", invalid="ignore"):
            denom = dx * edge[:, 1] - dy * edge[:, 0]
            t = (wx * edge[:, 1] - wy * edge[:, 0]) / denom
            u = (wx * dy - wy * dx) / denom
        t_seg = np.where((u >= 0) & (u <= 1) & (t > 0), t, np.inf)
        cx, cy = centers[:, 0] - origin[0], centers[:, 1] - origin[1]
        along = cx * dx + cy * dy
        disc = radii**2 - (cx**2 + cy**2 - along**2)
        with np.errstate(invalid="ignore"):
            t_circ = along - np.sqrt(disc)
        t_circ = np.where((disc >= 0) & (t_circ >= 0), t_circ, np.inf)
        out[b] = min(t_seg.min(initial=np.inf), t_circ.min(initial=np.inf), range_max)
    return out


@pytest.mark.parametrize("fov", [2 * math.pi, math.radians(270), math.pi, 0.7])
def test_interval_caster_equals_brute_force(fov):
    rng = np.random.default_rng(7)
    config = LidarConfig(beams=181, fov=fov, range_max=7.0)
    offsets = lidar.beam_offsets(config)
    for _ in range(5):
        origins = rng.uniform(-2, 2, (2, 2))
        headings = rng.uniform(-4, 4, 2)
        seg_start = rng.uniform(-6, 6, (25, 2))
        seg_end = seg_start + rng.uniform(-3, 3, (25, 2))
        centers = rng.uniform(-5, 5, (8, 2))
        radii = rng.uniform(0.1, 0.8, 8)
        caster = lidar.LidarCaster(config, seg_start, seg_end)
        fast = caster.cast(origins, headings, centers, radii)
        for r in range(2):
            slow = _brute_force(
                origins[r], headings[r], offsets, seg_start, seg_end, centers, radii, 7.0
            )
            np.testing.assert_allclose(fast[r], slow, rtol=1e-9, atol=1e-9)


def test_many_segments_are_culled_by_range_without_changing_ranges():
    rng = np.random.default_rng(3)
    config = LidarConfig(beams=90, fov=2 * math.pi, range_max=4.0)
    seg_start = rng.uniform(-20, 20, (400, 2))
    seg_end = seg_start + rng.uniform(-1, 1, (400, 2))
    origins, headings = np.array([[0.0, 0.0], [5.0, 5.0]]), np.array([0.3, -2.0])
    fast = lidar.LidarCaster(config, seg_start, seg_end).cast(
        origins, headings, np.zeros((0, 2)), np.zeros(0)
    )
    for r in range(2):
        slow = _brute_force(
            origins[r], headings[r], lidar.beam_offsets(config), seg_start, seg_end,
            np.zeros((0, 2)), np.zeros(0), 4.0,
        )  # fmt: skip
        np.testing.assert_allclose(fast[r], slow, rtol=1e-9, atol=1e-9)
