"""The demo graph as real processes over DDS on loopback (simulator, segmentation, tracking,
policy, recorder), started once for the module through the launcher.

In order: the graph comes up and cmd_vel flows; malformed images and scans are dropped with a
log line while the graph keeps running; killing the segmentation node makes the policy stop the
robot within 0.5 s and drive again once the launcher has respawned it; the recorder's bag holds
every tracks message a subscriber of this test saw while both ran.

The nodes run their default parameters; where a default checkpoint has not been trained yet, the
node gets a small untrained network instead: what is tested here is the system's behaviour, not
the models' quality.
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

from seeknet_ros.demo import (
    demo_description,
    missing_checkpoints,
    scenario_goals,
    send_goals,
    uninstalled_nodes,
)
from seeknet_ros.spinning import BackgroundNode

UNINSTALLED = uninstalled_nodes()
pytestmark = [
    pytest.mark.skipif(bool(UNINSTALLED), reason=f"nodes not installed: {UNINSTALLED}"),
    pytest.mark.slow,
]
SCENARIO, SEED = 1, 0
STOP_WITHIN = 0.5  # sim seconds from the last tracks input to the stop (issue 6)


class Probe(BackgroundNode):
    """Test-side node: sends the goal, injects bad input, records what it sees."""

    def __init__(self, goal) -> None:
        from geometry_msgs.msg import Twist
        from rclpy.qos import qos_profile_sensor_data
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Image, LaserScan, PointCloud2

        super().__init__("graph_test_probe")
        self.lock = threading.Lock()
        self.clock = 0.0
        self.commands: list[tuple[float, float, float, float]] = []  # wall, sim, v, w
        self.tracks: list[tuple[float, float, int]] = []  # wall, sim, stamp ns
        self.goal_senders = send_goals(self.node, [goal])
        self.image_pub = self.node.create_publisher(
            Image, "/robot_0/camera/image_raw", qos_profile_sensor_data
        )
        self.scan_pub = self.node.create_publisher(
            LaserScan, "/robot_0/scan", qos_profile_sensor_data
        )
        self.node.create_subscription(Clock, "/clock", self._on_clock, 10)
        self.node.create_subscription(Twist, "/robot_0/cmd_vel", self._on_cmd, 100)
        self.node.create_subscription(PointCloud2, "/robot_0/seeknet/tracks", self._on_tracks, 100)
        self.start()

    def _on_clock(self, msg) -> None:
        with self.lock:
            self.clock = msg.clock.sec + msg.clock.nanosec * 1e-9

    def _on_cmd(self, msg) -> None:
        with self.lock:
            self.commands.append((time.monotonic(), self.clock, msg.linear.x, msg.angular.z))

    def _on_tracks(self, msg) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self.lock:
            self.tracks.append((time.monotonic(), self.clock, stamp))

    def commands_since(self, wall: float) -> list[tuple[float, float, float, float]]:
        with self.lock:
            return [c for c in self.commands if c[0] >= wall]


def _tiny_checkpoint(path):
    """An untrained small segmenter, for when the trained default is not there yet."""
    import numpy as np
    import torch

    from seeknet_core.perception.inference import save_checkpoint
    from seeknet_core.perception.model import Box2PixNet, NetworkConfig

    torch.manual_seed(0)
    priors = np.array([[6, 14], [12, 30], [20, 50]] * 7, np.float32)
    net = Box2PixNet(NetworkConfig(width_multiplier=0.25, decoder_channels=8), priors)
    save_checkpoint(path, net.eval(), {
        "network": {"width_multiplier": 0.25, "decoder_channels": 8, "num_priors": 21,
                    "offset_scale": 32.0},
        "input_size": [256, 192], "priors": priors.tolist(), "training": {}, "metrics": {},
    })  # fmt: skip
    return path


def _untrained_policy(path):
    """An untrained policy of the training size: it needs tracks, so the kill test applies."""
    from seeknet_core.policy.network import build_policy, save_policy
    from seeknet_core.policy.train import TRAINING_POLICY

    save_policy(build_policy(TRAINING_POLICY), TRAINING_POLICY, path, {"note": "untrained"})
    return path


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    from seeknet_ros.launch import Launcher, remove_stale_shm

    bag = tmp_path_factory.mktemp("graph") / "bag"
    # The robot must keep driving through every test, also one that reaches its goal first.
    params: dict[str, dict] = {"seeknet_policy": {"arrival_radius": 0.0}}
    missing = missing_checkpoints()
    if "seeknet_segmentation" in missing:
        params["seeknet_segmentation"] = {
            "checkpoint": str(_tiny_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny.pt"))
        }
    if "seeknet_policy" in missing:
        params["seeknet_policy"]["checkpoint"] = str(
            _untrained_policy(tmp_path_factory.mktemp("policy") / "p.pt")
        )
    description, base_dir = demo_description(1, SCENARIO, SEED, bag, [], params)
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


def _driving(probe: Probe) -> bool:
    """A moving command arrived in the last 0.3 s."""
    return any(map(_moving, probe.commands_since(time.monotonic() - 0.3)))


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
    """Bad scans, each with a word its log line must contain (None: valid, not dropped)."""
    from sensor_msgs.msg import LaserScan

    def scan(ranges, n_expected):
        msg = LaserScan(angle_min=-math.pi / 2, angle_max=math.pi / 2, range_min=0.05)
        msg.range_max = 6.0
        msg.angle_increment = math.pi / (n_expected - 1)
        msg.ranges = ranges
        return msg

    return {
        "NaN ranges": (scan([math.nan] * 512, 512), "nan|non-finite"),
        # +inf is a valid range in REP 117 ("no return"; the simulator's dropout publishes it):
        # it must not be dropped; the graph just keeps running (checked after the loop).
        "inf ranges": (scan([math.inf] * 512, 512), None),
        "wrong number of ranges": (scan([1.0] * 17, 512), "17|ranges|beams"),
    }


@pytest.mark.timeout(120)
def test_malformed_messages_are_dropped_and_the_graph_keeps_running(graph):
    launcher, probe, log = graph["launcher"], graph["probe"], graph["log"]
    assert launcher.wait_until(lambda: len(probe.commands_since(0.0)) >= 10, 120.0)
    for what, (msg, word) in {**_bad_images(), **_bad_scans()}.items():
        before = len(log.getvalue())
        if word is None:
            for _ in range(3):
                probe.scan_pub.publish(msg)
                launcher.wait_until(lambda: False, 0.3)
            continue
        publisher = probe.scan_pub if "ranges" in what else probe.image_pub
        msg.header.stamp.sec = int(probe.clock) + 1
        # A drop, or (the policy's reaction to a non-finite scan) zero velocity and an error.
        pattern = re.compile(
            rf"^\[robot_0/\w+\] (?!.*stale)(?=.*(drop|malformed|zero velocity))(?=.*({word}))",
            re.M | re.I,
        )

        def logged(before=before, pattern=pattern) -> bool:
            return bool(pattern.search(log.getvalue()[before:]))

        # Nodes keep only the newest input (the simulator's next message replaces ours) and
        # throttle repeated warnings (5 s): send bursts (50 Hz for 0.4 s, so that ours is the
        # newest most of the time) for up to 7 s, each while the graph is healthy (the robot
        # driving: a policy with stale inputs does not look at a scan).
        for _ in range(7):
            assert launcher.wait_until(lambda: _driving(probe), 30.0), "the robot stopped"
            for _ in range(20):
                publisher.publish(msg)
                time.sleep(0.02)
            if launcher.wait_until(logged, 0.6):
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
    kill_wall = time.monotonic()
    starts = segmentation.starts
    os.kill(segmentation.pid, signal.SIGKILL)
    assert launcher.wait_until(lambda: segmentation.starts > starts, 15.0), "no respawn"
    respawned = time.monotonic()
    commands = [c for c in probe.commands_since(kill_wall) if c[0] < respawned]
    moving = [i for i, c in enumerate(commands) if _moving(c)]
    stop = moving[-1] + 1 if moving else 0
    assert stop < len(commands), "the robot still moved when the segmentation node came back"
    with probe.lock:
        last_input = max(sim for wall, sim, _ in probe.tracks if wall <= commands[stop][0])
    delay = commands[stop][1] - last_input
    print(f"robot stopped {delay:.2f} s (sim) after the last tracks input")
    # The policy's 0.3 s stale-input rule, one 10 Hz watchdog period and a 20 Hz /clock step
    # fit in the limit.
    assert delay <= STOP_WITHIN, f"stopped {delay:.2f} s (sim) after its last tracks input"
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

    def in_window() -> set[int]:
        with probe.lock:
            return {stamp for wall, _, stamp in probe.tracks if wall >= window_start}

    assert launcher.wait_until(lambda: len(in_window()) >= 20, 60.0), "tracks stopped flowing"
    # What the probe got until 0.3 s before the stop has reached the recorder's callback too.
    window_end = time.monotonic() - 0.3
    with probe.lock:
        seen = {s for wall, _, s in probe.tracks if window_start <= wall <= window_end}
    launcher.stop()  # the recorder stops first (last entry), closing its bag
    graph["stopped"] = True
    with Bag(graph["bag"]) as bag:
        recorded = set()
        for message in bag.messages(["/robot_0/seeknet/tracks"]):
            msg = deserialize_message(message.data, PointCloud2)
            recorded.add(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
    assert seen <= recorded, f"{len(seen - recorded)} of {len(seen)} tracks messages missing"
