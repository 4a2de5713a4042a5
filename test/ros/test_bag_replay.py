"""Replay in-process: every message in order, original spacing scaled by the rate, /clock."""

from __future__ import annotations

import math
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import serialize_message
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime as T
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from seeknet_core.config import ConfigError
from seeknet_core.errors import UserError
from seeknet_ros.bag import Bag
from seeknet_ros.record import SplitBagWriter
from seeknet_ros.replay import ReplayConfig, Replayer, publisher_qos, replay

BEST_EFFORT = Qos(
    QosHistory.KEEP_LAST,
    5,
    QosReliability.BEST_EFFORT,
    QosDurability.VOLATILE,
    T(0, 0),
    T(0, 0),
    QosLiveliness.AUTOMATIC,
    T(0, 0),
    False,
)
START_NS = 1_700_000_000 * 10**9
STEP_NS = 20_000_000  # 20 ms between messages


def _write(path, n=15):
    writer = SplitBagWriter(path, 0, 0)
    writer.add_topic("/replay_test/chatter", "std_msgs/msg/String", [])
    writer.add_topic("/replay_test/sensor", "std_msgs/msg/String", [BEST_EFFORT])
    for i in range(n):
        writer.write(
            "/replay_test/chatter", START_NS + i * STEP_NS, serialize_message(String(data=str(i)))
        )
        writer.write(
            "/replay_test/sensor",
            START_NS + i * STEP_NS + 1,
            serialize_message(String(data=f"s{i}")),
        )
    writer.close()


def test_publisher_qos_follows_the_bag(tmp_path):
    _write(tmp_path / "b", 2)
    with Bag(tmp_path / "b") as bag:
        topics = bag.topics
    assert publisher_qos(topics["/replay_test/sensor"]).reliability.name == "BEST_EFFORT"
    assert publisher_qos(topics["/replay_test/chatter"]).reliability.name == "RELIABLE"


def test_replays_in_order_with_timing_and_clock(tmp_path, ros_context, executor, spin):
    _write(tmp_path / "b")
    player = Node("replay_test_player", context=ros_context)
    listener = Node("replay_test_listener", context=ros_context)
    got: list[str] = []
    clocks: list[int] = []
    listener.create_subscription(String, "/replay_test/chatter", lambda m: got.append(m.data), 50)
    sensor: list[str] = []
    listener.create_subscription(
        String, "/replay_test/sensor", lambda m: sensor.append(m.data), qos_profile_sensor_data
    )
    listener.create_subscription(
        Clock, "/clock", lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), 50
    )
    rate = 2.0
    replayer = Replayer(player, tmp_path / "b", ReplayConfig(rate=rate, clock_hz=100.0, delay=1.0))
    executor.add_node(listener)
    result = {}

    def play() -> None:
        started = time.monotonic()
        result["stats"] = replayer.run()
        result["seconds"] = time.monotonic() - started

    thread = threading.Thread(target=play)
    thread.start()
    try:
        assert spin(executor, lambda: len(got) == 15, timeout=15.0)
    finally:
        thread.join(timeout=10.0)
        player.destroy_node()
    assert got == [str(i) for i in range(15)]
    assert len(sensor) >= 10  # best-effort on loopback: nearly all arrive
    # Each message waits for its due time: the 1 s delay plus 14 steps of 20 ms at rate 2.
    assert result["seconds"] >= 1.0 + 14 * STEP_NS * 1e-9 / rate
    assert result["stats"].messages == 30
    assert clocks and clocks == sorted(clocks)
    assert START_NS <= clocks[0] and clocks[-1] <= START_NS + 15 * STEP_NS


def test_a_loop_stopped_by_ctrl_c_reports_what_it_published(tmp_path, executor, spin, cli_process):
    _write(tmp_path / "b")
    listener = Node("replay_test_loop_listener", context=executor.context)
    got: list[str] = []
    listener.create_subscription(String, "/replay_test/chatter", lambda m: got.append(m.data), 50)
    executor.add_node(listener)
    process = cli_process("replay", str(tmp_path / "b"), "--loop", "--delay", "0",
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    assert spin(executor, lambda: len(got) > 15, timeout=30.0)  # into its second pass
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=30)
    summary = re.search(r"published (\d+) messages and 0 clock ticks in (\d+) pass", out)
    assert summary, out + err
    assert int(summary[1]) >= 30 and int(summary[2]) >= 1


def test_unknown_topic_is_an_error(tmp_path, ros_context):
    _write(tmp_path / "b", 2)
    node = Node("replay_test_errors", context=ros_context)
    try:
        with pytest.raises(UserError, match="no topic /nope"):
            Replayer(node, tmp_path / "b", ReplayConfig(topics=("/nope",)))
    finally:
        node.destroy_node()


def test_looping_a_bag_without_messages_is_an_error_not_a_busy_loop(tmp_path, ros_context):
    _write(tmp_path / "empty", 0)
    node = Node("replay_test_empty", context=ros_context)
    try:
        with pytest.raises(UserError, match="no messages on the topics to replay"):
            Replayer(node, tmp_path / "empty", ReplayConfig(loop=True))
        assert Replayer(node, tmp_path / "empty", ReplayConfig(delay=0.0)).run().messages == 0
    finally:
        node.destroy_node()


def test_ros_arguments_rcl_does_not_know_are_a_user_error(tmp_path):
    _write(tmp_path / "b", 1)
    with pytest.raises(UserError, match="not understood by rcl"):
        replay(tmp_path / "b", ReplayConfig(delay=0.0), ["--bogus"])
    assert not rclpy.ok()  # nothing left initialised


@pytest.mark.parametrize("value", [math.inf, math.nan])
def test_non_finite_timing_is_a_config_error(value):
    with pytest.raises(ConfigError, match="finite"):
        ReplayConfig(delay=value)
    with pytest.raises(ConfigError, match="finite"):
        ReplayConfig(rate=value)


def test_bag_with_uninstalled_types_is_refused_by_name(ros_context):
    convert_a = (
        Path(__file__).resolve().parents[2].parent / "shared/data/bags/rosbag2_resources/convert_a"
    )
    node = Node("replay_test_types", context=ros_context)
    try:
        with pytest.raises(UserError, match=r"test_msgs/msg/.*not installed"):
            Replayer(node, convert_a, ReplayConfig())
    finally:
        node.destroy_node()
