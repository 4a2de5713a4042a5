"""The demo graph as real processes over DDS on loopback (simulator, segmentation, tracking,
policy, recorder), started once for the module through the launcher.

In order: the graph comes up and cmd_vel flows; malformed images and scans are dropped with a
log line while the graph keeps running; killing the segmentation node makes the policy stop the
robot within 0.5 s and drive again once the launcher has respawned it; the recorder's bag holds
every tracks message a subscriber of this test saw while both ran.
"""

from __future__ import annotations

import io
import math
import os
import re
import signal
import threading
import time

import pytest

from seeknet_ros.demo import demo_description, missing_nodes, scenario_goals

MISSING = missing_nodes()
pytestmark = [
    pytest.mark.skipif(bool(MISSING), reason=f"nodes not installed yet: {MISSING}"),
    pytest.mark.slow,
]
SCENARIO, SEED = 1, 0
STOP_WITHIN = 0.5  # sim seconds: the policy's stale-input limit (issue 5)


class Probe:
    """Test-side node: sends the goal, injects bad input, records what it sees."""

    def __init__(self, goal: tuple[float, float]) -> None:
        import rclpy
        from geometry_msgs.msg import PoseStamped, Twist
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Image, LaserScan, PointCloud2

        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node("graph_test_probe", context=self.context)
        self.lock = threading.Lock()
        self.clock = 0.0
        self.commands: list[tuple[float, float, float, float]] = []  # wall, sim, v, w
        self.tracks: list[tuple[float, int]] = []  # wall, stamp ns
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.goal_pub = self.node.create_publisher(PoseStamped, "/robot_0/goal_pose", latched)
        goal_msg = PoseStamped()
        goal_msg.header.frame_id = "map"
        goal_msg.pose.position.x, goal_msg.pose.position.y = goal
        goal_msg.pose.orientation.w = 1.0
        self.goal_pub.publish(goal_msg)
        self.image_pub = self.node.create_publisher(
            Image, "/robot_0/camera/image_raw", qos_profile_sensor_data
        )
        self.scan_pub = self.node.create_publisher(
            LaserScan, "/robot_0/scan", qos_profile_sensor_data
        )
        self.node.create_subscription(Clock, "/clock", self._on_clock, 10)
        self.node.create_subscription(Twist, "/robot_0/cmd_vel", self._on_cmd, 100)
        self.node.create_subscription(PointCloud2, "/robot_0/seeknet/tracks", self._on_tracks, 100)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:
            pass

    def _on_clock(self, msg) -> None:
        with self.lock:
            self.clock = msg.clock.sec + msg.clock.nanosec * 1e-9

    def _on_cmd(self, msg) -> None:
        with self.lock:
            self.commands.append((time.monotonic(), self.clock, msg.linear.x, msg.angular.z))

    def _on_tracks(self, msg) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self.lock:
            self.tracks.append((time.monotonic(), stamp))

    def commands_since(self, wall: float) -> list[tuple[float, float, float, float]]:
        with self.lock:
            return [c for c in self.commands if c[0] >= wall]

    def close(self) -> None:
        import rclpy

        rclpy.try_shutdown(context=self.context)
        self.thread.join(timeout=2.0)
        self.node.destroy_node()


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    from seeknet_ros.launch import Launcher, remove_stale_shm

    bag = tmp_path_factory.mktemp("graph") / "bag"
    description, base_dir = demo_description(1, SCENARIO, SEED, bag, [])
    log = io.StringIO()
    probe = Probe(scenario_goals(SCENARIO, SEED, 1)[0])
    launcher = Launcher(description, base_dir, stream=log)
    launcher.start()
    state = {"launcher": launcher, "probe": probe, "log": log, "bag": bag, "stopped": False}
    try:
        yield state
    finally:
        probe.close()
        if not state["stopped"]:
            launcher.stop()
        # Port segments that the children shared with this test's probe were still in use
        # when the launcher stopped; with the probe gone they can go too.
        remove_stale_shm(set().union(*(p.shm_names for p in launcher.processes)))


def _moving(command) -> bool:
    return abs(command[2]) > 1e-6 or abs(command[3]) > 1e-6


@pytest.mark.timeout(150)
def test_graph_comes_up_and_cmd_vel_flows(graph):
    launcher, probe = graph["launcher"], graph["probe"]
    up = launcher.wait_until(lambda: len(probe.commands_since(0.0)) >= 10, timeout=120.0)
    assert up, graph["log"].getvalue()[-3000:]
    assert launcher.wait_until(lambda: any(map(_moving, probe.commands_since(0.0))), 20.0), (
        "the policy publishes cmd_vel but never moves the robot"
    )
    start = time.monotonic()
    launcher.wait_until(lambda: False, 2.0)
    assert len(probe.commands_since(start)) >= 5  # at least 2.5 Hz while running
    assert all(p.alive() for p in launcher.processes)


def _bad_images():
    """Malformed images, each with a word its drop log line must contain."""
    from sensor_msgs.msg import Image

    wrong_step = Image(height=4, width=6, encoding="rgb8", step=7, data=bytes(4 * 7))
    wrong_encoding = Image(height=4, width=6, encoding="32FC1", step=24, data=bytes(96))
    empty = Image(height=0, width=0, encoding="rgb8", step=0, data=b"")
    return {
        "wrong step": (wrong_step, "step"),
        "wrong encoding": (wrong_encoding, "encoding"),
        "empty image": (empty, "empty|0x0|zero|no pixels|size"),
    }


def _bad_scans():
    """Malformed scans, each with a word its drop log line must contain."""
    from sensor_msgs.msg import LaserScan

    def scan(ranges, n_expected):
        msg = LaserScan(angle_min=-math.pi / 2, angle_max=math.pi / 2, range_min=0.05)
        msg.range_max = 6.0
        msg.angle_increment = math.pi / (n_expected - 1)
        msg.ranges = ranges
        return msg

    return {
        "NaN ranges": (scan([math.nan] * 512, 512), "nan"),
        "inf ranges": (scan([math.inf] * 512, 512), "inf"),
        "wrong number of ranges": (scan([1.0] * 17, 512), "17|ranges|beams"),
    }


@pytest.mark.timeout(120)
def test_malformed_messages_are_dropped_and_the_graph_keeps_running(graph):
    launcher, probe, log = graph["launcher"], graph["probe"], graph["log"]
    assert launcher.wait_until(lambda: len(probe.commands_since(0.0)) >= 10, 120.0)
    for what, (msg, word) in {**_bad_images(), **_bad_scans()}.items():
        before = len(log.getvalue())
        publisher = probe.scan_pub if "ranges" in what else probe.image_pub
        msg.header.stamp.sec = int(probe.clock) + 1
        pattern = re.compile(
            rf"^\[robot_0/\w+\] (?!.*stale).*(drop|malformed).*({word})", re.M | re.I
        )

        def logged(before=before, pattern=pattern) -> bool:
            return bool(pattern.search(log.getvalue()[before:]))

        # A node that keeps only the newest frame may skip one message, and nodes throttle
        # repeated warnings (5 s): send one a second for up to 7 s.
        for _ in range(7):
            publisher.publish(msg)
            if launcher.wait_until(logged, 1.0):
                break
        assert logged(), f"no drop log line for {what}:\n{log.getvalue()[before:][-2000:]}"
    start = time.monotonic()
    assert launcher.wait_until(lambda: len(probe.commands_since(start)) >= 5, 10.0)
    assert all(p.alive() for p in launcher.processes), log.getvalue()[-3000:]


@pytest.mark.timeout(150)
def test_killing_segmentation_stops_the_robot_and_restart_resumes(graph):
    launcher, probe, log = graph["launcher"], graph["probe"], graph["log"]
    segmentation = launcher.process("robot_0/segmentation")
    assert launcher.wait_until(lambda: any(map(_moving, probe.commands_since(0.0))), 120.0)
    recent = time.monotonic() - 1.0
    assert launcher.wait_until(lambda: any(map(_moving, probe.commands_since(recent))), 10.0), (
        "the robot is not moving before the kill: nothing to stop"
    )
    with probe.lock:
        kill_sim = probe.clock
    kill_wall = time.monotonic()
    starts = segmentation.starts
    os.kill(segmentation.pid, signal.SIGKILL)

    def stopped_at() -> float | None:
        for command in probe.commands_since(kill_wall):
            if not _moving(command):
                return command[1]
        return None

    assert launcher.wait_until(lambda: stopped_at() is not None, 10.0), "robot never stopped"
    delay = stopped_at() - kill_sim
    # One extra control period (0.1 s) for the check to run after the limit passes.
    assert delay <= STOP_WITHIN + 0.1, f"stopped {delay:.2f} s (sim) after the kill"
    assert launcher.wait_until(lambda: segmentation.starts > starts, 15.0), "no respawn"
    respawned = time.monotonic()
    zero_until_respawn = [c for c in probe.commands_since(kill_wall) if c[0] < respawned]
    first_zero = next(i for i, c in enumerate(zero_until_respawn) if not _moving(c))
    assert not any(map(_moving, zero_until_respawn[first_zero:]))
    assert launcher.wait_until(lambda: any(map(_moving, probe.commands_since(respawned))), 90.0), (
        "the robot did not drive again after the segmentation node came back"
    )
    assert "respawning robot_0/segmentation" in log.getvalue()


@pytest.mark.timeout(90)
def test_bag_holds_every_tracks_message_the_subscriber_saw(graph):
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import PointCloud2

    from seeknet_ros.bag import Bag

    launcher, probe, log = graph["launcher"], graph["probe"], graph["log"]
    assert launcher.wait_until(lambda: "recording /robot_0/seeknet/tracks" in log.getvalue(), 60)
    window_start = time.monotonic() + 1.0  # the recorder's subscription has matched by then
    launcher.wait_until(lambda: False, 4.0)
    window_end = time.monotonic()
    launcher.stop()  # the recorder stops first (last entry), closing its bag
    graph["stopped"] = True
    with probe.lock:
        seen = {s for wall, s in probe.tracks if window_start <= wall <= window_end}
    assert len(seen) >= 5
    with Bag(graph["bag"]) as bag:
        recorded = set()
        for message in bag.messages(["/robot_0/seeknet/tracks"]):
            msg = deserialize_message(message.data, PointCloud2)
            recorded.add(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
    assert seen <= recorded, f"{len(seen - recorded)} of {len(seen)} tracks messages missing"
