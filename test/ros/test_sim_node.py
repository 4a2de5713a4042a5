"""The simulator node in-process: commands in, odometry/scans/camera/ground truth out, /clock.

Each test starts ``SimNode`` and a probe node in the session's rclpy context and spins both on
one executor until the expected messages arrive (``spin`` fixture, no sleeps). Lock-step mode
makes the step count exact; real-time tests run at a few times real time.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, LaserScan, PointCloud2
from std_srvs.srv import Trigger

from seeknet_core.config import ConfigError
from seeknet_core.errors import UserError
from seeknet_core.records import COLLISION_DTYPE, COLLISION_KINDS, GT_PERSON_DTYPE
from seeknet_ros import conversions
from sim_bridge.entities import CollisionEvent
from sim_bridge.sim_node import (
    CommandBuffer,
    SimNode,
    SimNodeConfig,
    collision_records,
    relative_pose,
    unknown_robot_topics,
)

REPO = Path(__file__).resolve().parents[2]


def _parameters(**values) -> list[Parameter]:
    return [Parameter(name.replace("__", "."), value=value) for name, value in values.items()]


class Probe:
    """A test node that records every robot's outputs and publishes their commands."""

    def __init__(self, context, robots: int = 1) -> None:
        self.node = rclpy.create_node(
            "sim_test_probe",
            context=context,
            parameter_overrides=[Parameter("use_sim_time", value=True)],
        )
        self.clock: list[float] = []
        self.odom: list[list[Odometry]] = [[] for _ in range(robots)]
        self.gt_odom: list[list[Odometry]] = [[] for _ in range(robots)]
        self.scans: list[list[LaserScan]] = [[] for _ in range(robots)]
        self.collisions: list[list[PointCloud2]] = [[] for _ in range(robots)]
        self.cmd = []
        # Deep queues so that a loaded machine delays messages but never drops them.
        reliable = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL)
        best_effort = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.node.create_subscription(
            Clock,
            "/clock",
            lambda m: self.clock.append(conversions.stamp_to_seconds(m.clock)),
            reliable,
        )
        for i in range(robots):
            ns = f"robot_{i}"
            self.node.create_subscription(Odometry, f"{ns}/odom", self.odom[i].append, reliable)
            self.node.create_subscription(
                Odometry, f"{ns}/ground_truth/odom", self.gt_odom[i].append, reliable
            )
            self.node.create_subscription(
                LaserScan, f"{ns}/scan", self.scans[i].append, best_effort
            )
            self.node.create_subscription(
                PointCloud2, f"{ns}/collisions", self.collisions[i].append, reliable
            )
            self.cmd.append(self.node.create_publisher(Twist, f"{ns}/cmd_vel", 10))

    def send(self, robot: int, v: float, w: float = 0.0) -> None:
        self.cmd[robot].publish(conversions.action_to_twist([v, w]))


@pytest.fixture
def start(ros_context, executor, spin):
    """start(robots=..., **parameters) -> (sim node, probe), connected and spinning."""

    def _start(robots: int = 1, **parameters):
        values = {"robots": robots, "sim__camera__enabled": False, **parameters}
        sim = SimNode(context=ros_context, parameter_overrides=_parameters(**values))
        probe = Probe(ros_context, robots)
        executor.add_node(sim)
        executor.add_node(probe.node)
        connected = spin(
            executor,
            lambda: (
                all(p.get_subscription_count() > 0 for p in probe.cmd)
                and sim._clock_pub.get_subscription_count() > 0
                and all(io.odom.get_subscription_count() > 0 for io in sim._robots)
            ),
            timeout=10.0,
        )
        assert connected, "probe and simulator did not discover each other"
        return sim, probe

    return _start


def _pose(msg: Odometry) -> np.ndarray:
    return conversions.odometry_to_pose_velocity(msg)[0]


def _stamp(msg) -> float:
    return conversions.stamp_to_seconds(msg.header.stamp)


# ---- pure helpers -------------------------------------------------------------------------


def test_relative_pose_is_the_inverse_of_the_start_pose():
    origin = np.array([2.0, 1.0, math.pi / 2])
    np.testing.assert_allclose(relative_pose(origin, origin), [0.0, 0.0, 0.0], atol=1e-12)
    # 1 m ahead of a robot facing +y is (2, 2) in the map and (1, 0) in its odometry frame.
    np.testing.assert_allclose(
        relative_pose(origin, np.array([2.0, 2.0, math.pi])), [1.0, 0.0, math.pi / 2], atol=1e-12
    )


def test_command_buffer_watchdog_and_arrivals():
    buffer = CommandBuffer(2, timeout=0.5)
    np.testing.assert_array_equal(buffer.actions(0.0), np.zeros((2, 2)))  # nothing received
    buffer.put(0, np.array([0.5, 0.1]), now=1.0)
    assert not buffer.all_arrived()
    np.testing.assert_array_equal(buffer.actions(1.5), [[0.5, 0.1], [0.0, 0.0]])
    np.testing.assert_array_equal(buffer.actions(1.51), np.zeros((2, 2)))
    buffer.put(1, np.array([0.2, 0.0]), now=1.2)
    assert buffer.all_arrived()
    buffer.clear()
    assert not buffer.all_arrived()


def test_collision_records_and_unknown_robots():
    events = [
        CollisionEvent(3, "person", 7, (1.5, -2.0), 4.0),
        CollisionEvent(3, "wall", 0, (1, 2), 4.0),
    ]
    records = collision_records(events)
    assert records.dtype == COLLISION_DTYPE
    assert [COLLISION_KINDS[k] for k in records["kind"]] == ["person", "wall"]
    assert records[0]["other_id"] == 7 and records[0]["x"] == pytest.approx(1.5)
    names = ["/robot_0/cmd_vel", "/robot_2/cmd_vel", "/robot_10/cmd_vel", "/robot_2/odom"]
    assert unknown_robot_topics(names, "/", 2) == ["/robot_10/cmd_vel", "/robot_2/cmd_vel"]
    assert unknown_robot_topics(["/sim/robot_1/cmd_vel"], "/sim", 1) == ["/sim/robot_1/cmd_vel"]


def test_sensor_rates_must_divide_the_physics_rate():
    config = SimNodeConfig(scan_rate=5.0, camera_rate=10.0)
    assert (config.steps_per(config.scan_rate), config.steps_per(config.camera_rate)) == (2, 1)
    with pytest.raises(ValueError, match=r"scan_rate = 7\.0 Hz must be the physics rate"):
        SimNodeConfig(scan_rate=7.0)
    with pytest.raises(ValueError, match="camera_rate"):
        SimNodeConfig(camera_rate=20.0)  # faster than the 10 Hz physics


# ---- the node -----------------------------------------------------------------------------


def test_cmd_vel_moves_odometry_in_lockstep(start, executor, spin):
    sim, probe = start(mode="lockstep")
    start_pose = sim.world.robots[0].pose.copy()
    assert sim.world.scan(0)[256] > 1.0, "the scenario should leave room ahead of the robot"
    for _ in range(6):
        probe.send(0, 0.5)
    assert spin(executor, lambda: len(probe.odom[0]) >= 6 and len(probe.gt_odom[0]) >= 6)
    last = probe.odom[0][-1]
    assert (last.header.frame_id, last.child_frame_id) == ("robot_0/odom", "robot_0/base_link")
    # 6 steps of 0.1 s at 0.5 m/s straight ahead: 0.3 m along the odometry frame's x axis.
    np.testing.assert_allclose(_pose(last), [0.3, 0.0, 0.0], atol=1e-9)
    assert last.twist.twist.linear.x == pytest.approx(0.5)
    assert _stamp(last) == pytest.approx(0.6)
    ground_truth = probe.gt_odom[0][-1]
    assert ground_truth.header.frame_id == "map"
    heading = start_pose[2]
    expected = start_pose + np.array([0.3 * math.cos(heading), 0.3 * math.sin(heading), 0.0])
    np.testing.assert_allclose(_pose(ground_truth), expected, atol=1e-9)
    assert spin(executor, lambda: probe.clock and probe.clock[-1] == pytest.approx(0.6))


def test_scan_rate_under_clock(start, executor, spin):
    # 20 Hz physics, 10 Hz scans, 4x real time: 2 s of sim time take 0.5 s of wall time.
    sim, probe = start(real_time_factor=4.0, sim__dt=0.05, scan_rate=10.0)
    assert spin(executor, lambda: len(probe.clock) > 0)
    t0 = probe.clock[-1]
    # Run past the window so that its last messages have arrived too.
    assert spin(executor, lambda: probe.clock[-1] >= t0 + 2.5, timeout=15.0)
    stamps = np.array([_stamp(m) for m in probe.scans[0]])
    window = stamps[(stamps > t0 + 1e-6) & (stamps <= t0 + 2.0 + 1e-6)]
    assert len(window) == 20  # 10 Hz of sim time, whatever the wall-clock pace
    np.testing.assert_allclose(np.diff(window), 0.1, atol=1e-6)
    clock = np.array(probe.clock)
    assert np.all(np.min(np.abs(window[:, None] - clock[None, :]), axis=1) < 1e-9)
    odom_stamps = np.array([_stamp(m) for m in probe.odom[0]])
    assert np.sum((odom_stamps > t0 + 1e-6) & (odom_stamps <= t0 + 2.0 + 1e-6)) == 40  # 20 Hz
    # The probe runs on /clock (use_sim_time), so its time is the simulator's.
    now = probe.node.get_clock().now().nanoseconds * 1e-9
    assert t0 + 2.5 - 1e-6 <= now <= sim.sim_time + 1e-6
    scan = probe.scans[0][-1]
    assert scan.header.frame_id == "robot_0/laser"
    ranges = conversions.scan_to_array(scan)
    assert ranges.shape == (512,) and np.all(ranges[np.isfinite(ranges)] <= 6.0)


def test_non_finite_command_is_dropped_and_the_node_keeps_going(start, executor, spin):
    sim, probe = start(mode="lockstep")
    bad = Twist()
    bad.linear.x = float("nan")
    probe.cmd[0].publish(bad)
    bad.linear.x, bad.angular.z = 0.2, float("inf")
    probe.cmd[0].publish(bad)
    assert spin(executor, lambda: sim.dropped_commands == 2)
    assert sim.world.step_count == 0  # a dropped command does not count as this step's command
    probe.send(0, 0.2)
    assert spin(executor, lambda: len(probe.odom[0]) >= 1)
    pose, velocity = conversions.odometry_to_pose_velocity(probe.odom[0][-1])
    assert np.all(np.isfinite(pose)) and velocity[0] == pytest.approx(0.2)
    assert sim.world.step_count == 1


def test_watchdog_stops_the_robot(start, executor, spin):
    _, probe = start(real_time_factor=5.0, sim__dt=0.05)
    assert spin(executor, lambda: len(probe.odom[0]) > 0)
    probe.send(0, 0.4)  # one command, never repeated
    assert spin(executor, lambda: any(m.twist.twist.linear.x > 0 for m in probe.odom[0]))
    moving_since = next(_stamp(m) for m in probe.odom[0] if m.twist.twist.linear.x > 0)
    assert spin(executor, lambda: _stamp(probe.odom[0][-1]) > moving_since + 1.5, timeout=15.0)
    after = [m for m in probe.odom[0] if _stamp(m) > moving_since + 0.5 + 0.05 + 1e-6]
    assert after and all(m.twist.twist.linear.x == 0.0 for m in after)
    # It drove for the 0.5 s of the watchdog (within one 0.05 s step), then stood still.
    # The command is applied by 10 or 11 steps, depending on where it fell between two steps.
    travelled = _pose(probe.odom[0][-1])[0]
    assert 0.4 * 0.5 - 1e-9 <= travelled <= 0.4 * 0.55 + 1e-9
    assert _pose(after[0])[0] == pytest.approx(travelled, abs=1e-12)


def test_lockstep_waits_for_every_robot(start, executor, spin):
    sim, probe = start(robots=2, mode="lockstep")
    probe.send(0, 0.3)
    assert not spin(executor, lambda: sim.world.step_count > 0, timeout=0.5)
    probe.send(1, 0.3)
    assert spin(executor, lambda: len(probe.odom[0]) >= 1 and len(probe.odom[1]) >= 1)
    assert sim.world.step_count == 1 and sim.sim_time == pytest.approx(0.1)
    assert probe.odom[1][-1].header.frame_id == "robot_1/odom"


def test_reset_service_restores_the_start_pose(start, executor, spin):
    sim, probe = start(mode="lockstep", seed=3)
    start_pose = sim.world.robots[0].pose.copy()
    for _ in range(5):
        probe.send(0, 0.5, 0.4)
    assert spin(executor, lambda: len(probe.gt_odom[0]) >= 5)
    assert np.linalg.norm(_pose(probe.gt_odom[0][-1])[:2] - start_pose[:2]) > 0.2
    client = probe.node.create_client(Trigger, "/seeknet_sim/reset")
    assert spin(executor, client.service_is_ready)
    count = len(probe.gt_odom[0])
    future = client.call_async(Trigger.Request())
    assert spin(executor, lambda: future.done() and len(probe.gt_odom[0]) > count)
    assert future.result().success, future.result().message
    assert "seed 3" in future.result().message
    np.testing.assert_allclose(_pose(probe.gt_odom[0][-1]), start_pose, atol=1e-9)
    np.testing.assert_allclose(_pose(probe.odom[0][-1]), [0.0, 0.0, 0.0], atol=1e-9)
    assert probe.odom[0][-1].twist.twist.linear.x == 0.0
    # /clock does not go back: the new episode continues the simulated time line.
    assert _stamp(probe.odom[0][-1]) == pytest.approx(0.5)


def test_runtime_parameters_and_scenario_switch(start, executor, spin):
    sim, _ = start(mode="lockstep")
    rejected = sim.set_parameters([Parameter("robots", value=3)])[0]
    assert not rejected.successful and "fixed at start" in rejected.reason
    assert not sim.set_parameters([Parameter("scenario", value=9)])[0].successful
    assert sim.set_parameters([Parameter("scenario", value=2), Parameter("seed", value=5)])[0]
    assert "scenario 2, seed 5" in sim.reset()
    assert sim.world.spec.family == 2 and sim.world.spec.seed == 5


def test_collisions_are_published(start, executor, spin):
    # 0.2 m steps (1 m/s, 5 Hz physics) reach a wall of the 10 m room within 60 steps.
    sim, probe = start(mode="lockstep", sim__dt=0.2, scan_rate=5.0, camera_rate=5.0)
    for step in range(60):
        probe.send(0, 1.0)
        assert spin(executor, lambda s=step: sim.world.step_count > s)
        if probe.collisions[0]:
            break
    assert spin(executor, lambda: len(probe.collisions[0]) > 0)
    records = conversions.table_to_records(probe.collisions[0][0], COLLISION_DTYPE)
    robot = sim.world.robots[0]
    assert len(records) >= 1 and np.all(records["robot_id"] == robot.id)
    assert np.all(records["kind"] < len(COLLISION_KINDS))
    assert probe.collisions[0][0].header.frame_id == "map"
    # The robot stays where it was and stops; the contact is where it tried to go, one step on.
    contact = np.array([records[0]["x"], records[0]["y"]], dtype=float)
    assert np.hypot(*(contact - robot.pose[:2])) == pytest.approx(0.2, abs=1e-5)
    assert np.all(robot.velocity == 0.0)


def test_camera_and_ground_truth_share_the_image_stamp(start, executor, spin, ros_context):
    sim, probe = start(
        mode="lockstep",
        scenario=4,
        sim__camera__enabled=True,
        sim__camera__width=64,
        sim__camera__height=48,
    )
    received: dict[str, list] = {
        "image": [],
        "info": [],
        "instances": [],
        "people": [],
        "amodal": [],
    }
    node = probe.node
    node.create_subscription(
        Image, "robot_0/camera/image_raw", received["image"].append, qos_profile_sensor_data
    )
    node.create_subscription(CameraInfo, "robot_0/camera/camera_info", received["info"].append, 10)
    for key, topic, kind in (
        ("instances", "ground_truth/instances", Image),
        ("people", "ground_truth/people", PointCloud2),
        ("amodal", "ground_truth/amodal_masks", Image),
    ):
        node.create_subscription(kind, f"robot_0/{topic}", received[key].append, 10)
    io = sim._robots[0]
    assert spin(
        executor,
        lambda: io.image.get_subscription_count() and io.gt_amodal.get_subscription_count(),
    )
    probe.send(0, 0.0, 0.5)
    assert spin(executor, lambda: all(received.values()))
    stamps = {key: _stamp(msgs[-1]) for key, msgs in received.items()}
    assert all(stamp == pytest.approx(0.1) for stamp in stamps.values()), stamps
    rgb = conversions.image_to_array(received["image"][-1])
    assert (
        rgb.shape == (48, 64, 3)
        and received["image"][-1].header.frame_id == "robot_0/camera_optical"
    )
    K = conversions.camera_info_to_K(received["info"][-1])
    assert K[0, 2] == pytest.approx(31.5) and K[1, 2] == pytest.approx(23.5)
    labels = conversions.image_to_labels(received["instances"][-1])
    people = conversions.table_to_records(received["people"][-1], GT_PERSON_DTYPE)
    assert len(people) == len(sim.world.people)
    masks = conversions.image_to_masks(received["amodal"][-1], 48)
    assert masks.shape == (len(people), 48, 64)
    # Every visible pixel of a person lies inside that person's amodal mask.
    for row, person_id in enumerate(people["person_id"]):
        assert np.all(masks[row][labels == person_id + 1])


def test_invalid_start_parameters_fail_clearly(ros_context):
    with pytest.raises(ConfigError, match="scan_rate"):
        SimNode(context=ros_context, parameter_overrides=_parameters(scan_rate=7.0))
    with pytest.raises(UserError, match="unknown scenario family 9"):
        SimNode(context=ros_context, parameter_overrides=_parameters(scenario=9))


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["-p", "scenario:=9"], "unknown scenario family 9"),
        (["-p", "mode:=fast"], "mode: expected one of ['realtime', 'lockstep']"),
        (["--params-file", "{bad_yaml}"], "Couldn't parse params file"),
    ],
)
def test_executable_exits_non_zero_on_bad_input(tmp_path, arguments, message):
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("seeknet_sim:\n  ros__parameters:\n    scenario: [1\n")
    arguments = [a.format(bad_yaml=bad_yaml) for a in arguments]
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    result = subprocess.run(
        [sys.executable, "-m", "sim_bridge.sim_node", "--ros-args", *arguments],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert message in result.stderr


def test_parameter_file_is_complete_and_loads(ros_context):
    path = REPO / "config" / "sim.yaml"
    listed = yaml.safe_load(path.read_text())["seeknet_sim"]["ros__parameters"]

    def flatten(tree, prefix=""):
        for key, value in tree.items():
            if isinstance(value, dict):
                yield from flatten(value, f"{prefix}{key}.")
            else:
                yield f"{prefix}{key}", value

    sim = SimNode(context=ros_context, cli_args=["--ros-args", "--params-file", str(path)])
    try:
        for name, value in flatten(listed):
            assert sim.has_parameter(name), f"config/sim.yaml sets {name}, which is not declared"
            assert sim.get_parameter(name).value == value
        assert sim.config.sim.dt == 0.05 and sim.config.physics_rate == pytest.approx(20.0)
    finally:
        sim.destroy_node()


def test_world_file_sets_the_scene(ros_context, tmp_path):
    world_file = str(REPO / "config" / "worlds" / "bench_irsim.yaml")
    sim = SimNode(
        context=ros_context,
        parameter_overrides=_parameters(world_file=world_file, robots=2, mode="lockstep"),
    )
    try:
        assert sim.world.spec.name == "bench_irsim" and len(sim.world.people) == 8
        np.testing.assert_allclose(sim.world.robots[1].pose, [1.0, 11.0, 0.0])
        assert "world file" in sim.reset()
    finally:
        sim.destroy_node()
    with pytest.raises(ConfigError, match="set robots:=2"):
        SimNode(context=ros_context, parameter_overrides=_parameters(world_file=world_file))
    bad = tmp_path / "bad_world.yaml"
    bad.write_text("obstacles:\n  - {shape: triangle, center: [1, 1], size: [1, 1], height: 1}\n")
    with pytest.raises(ConfigError, match=r"bad_world\.yaml: obstacles\[0\]\.shape"):
        SimNode(context=ros_context, parameter_overrides=_parameters(world_file=str(bad)))


def test_commands_for_unknown_robots_are_reported(start, executor, spin):
    sim, probe = start()
    stray = probe.node.create_publisher(Twist, "robot_5/cmd_vel", 10)
    stray.publish(conversions.action_to_twist([0.5, 0.0]))
    # The graph is checked every 2 s of wall time.
    assert spin(executor, lambda: "/robot_5/cmd_vel" in sim.ignored_command_topics, timeout=6.0)
    assert len(sim.world.robots) == 1


FAST_TWO_ROBOTS = ("-p", "real_time_factor:=0.0", "-p", "robots:=2")


@pytest.mark.parametrize("signal_number", [signal.SIGINT, signal.SIGTERM])
def test_executable_stops_cleanly_on_a_signal(signal_number):
    # As fast as possible, so the signal most likely lands while a step is publishing.
    process = subprocess.Popen(
        [sys.executable, "-m", "sim_bridge.sim_node", "--ros-args", *FAST_TWO_ROBOTS],
        cwd=REPO,
        env={**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"},
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        started = process.stderr.readline()  # the start-up log line
        assert "robot(s)" in started, started
        process.send_signal(signal_number)
        _, rest = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 0, rest
    assert "Traceback" not in rest


def test_step_service_advances_one_step(start, executor, spin):
    sim, probe = start(mode="lockstep")
    client = probe.node.create_client(Trigger, "/seeknet_sim/step")
    assert spin(executor, client.service_is_ready)
    future = client.call_async(Trigger.Request())
    assert spin(executor, lambda: future.done() and len(probe.odom[0]) >= 1)
    assert future.result().success and sim.world.step_count == 1
    assert _stamp(probe.odom[0][-1]) == pytest.approx(0.1)
    assert probe.odom[0][-1].twist.twist.linear.x == 0.0  # no command yet: standing still


def test_step_service_is_refused_in_realtime(start, executor, spin):
    _, probe = start(real_time_factor=1.0)
    client = probe.node.create_client(Trigger, "/seeknet_sim/step")
    assert spin(executor, client.service_is_ready)
    future = client.call_async(Trigger.Request())
    assert spin(executor, future.done)
    assert not future.result().success and "lockstep" in future.result().message


def test_map_is_latched_in_each_robots_odom_frame(start, executor, spin, ros_context):
    from nav_msgs.msg import OccupancyGrid
    from rclpy.qos import DurabilityPolicy

    from seeknet_ros.conversions import occupancy_to_grid

    sim, probe = start(robots=2, scenario=5, seed=3)
    # Subscribed after the node published: transient-local durability still delivers it.
    latched = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    maps: list[list[OccupancyGrid]] = [[], []]
    for i in range(2):
        probe.node.create_subscription(OccupancyGrid, f"robot_{i}/map", maps[i].append, latched)
    assert spin(executor, lambda: all(maps), timeout=10.0)
    for i, received in enumerate(maps):
        msg = received[-1]
        assert msg.header.frame_id == f"robot_{i}/odom"
        grid, origin = occupancy_to_grid(msg)
        occupied = grid.heights > 0
        assert 0.05 < occupied.mean() < 0.5  # walls and obstacles, not the free floor
        # A wall point of the office (x = 6, y = 2.5: the wall between the two rooms), given
        # in the map frame, must land on an occupied cell of the robot's odom-frame grid.
        start_pose = sim._origins[i]
        wall = relative_pose(start_pose, np.array([6.0, 2.5, 0.0]))[:2]
        c, s = math.cos(origin[2]), math.sin(origin[2])
        dx, dy = wall[0] - origin[0], wall[1] - origin[1]
        row, col = grid.cell(np.array([c * dx + s * dy, -s * dx + c * dy]))
        assert occupied[row - 1 : row + 2, col - 1 : col + 2].any()  # the wall is 1 cell wide
        # The robot's own start is free.
        dx, dy = -origin[0], -origin[1]
        cell = grid.cell(np.array([c * dx + s * dy, -s * dx + c * dy]))
        assert not occupied[cell[0], cell[1]]
